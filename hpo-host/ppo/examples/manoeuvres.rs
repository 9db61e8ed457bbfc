//! A policy of one plan widened into three for the runtime's plan swap (issue #4, the lap
//! target; docs/lap-target.md, "PPO's plan with manoeuvres grafted on").
//!
//! Why: PPO trains networks of one plan, and `Runtime::step` can drive around an obstacle
//! only where the network offers other plans. This asks whether PPO's plan is enough if the
//! runtime is offered lane changes built from it: plan 0 is the policy's own head, plans 1
//! and 2 the same head with its lateral knots shifted by a lane change to the left and to the
//! right (`model::LANE_CHANGE`, times `SCALE`, default 1), and the scores' weights are 0 with biases
//! 1, 0, 0, so the runtime always prefers the policy's own plan and turns to a change only
//! where the cage would stop that plan for an obstacle.
//!
//! ```sh
//! cargo run --release -p egodrive-ppo --example manoeuvres -- runs/quick/final.policy runs/grafted.policy
//! cargo run --release -p egodrive-hpo -- eval --policy runs/grafted.policy --config runs/quick/config.toml --seeds 20 --max-episode-steps 2000
//! ```

use egodrive_ppo::model::LANE_CHANGE;
use egodrive_shared::TensorKind::{ActorMeanBias, ActorMeanWeight};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata, encode};
use egodrive_shared::{NetworkShape, WeightFile};

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, out] = &args[..] else { return Err("manoeuvres IN OUT".into()) };
    let bytes = AlignedBytes::from_slice(&std::fs::read(input)?);
    let file = WeightFile::parse(bytes.as_bytes()).map_err(|e| format!("{e:?}"))?;
    if file.shape().plans != 1 {
        return Err(format!("{input}: a network of {} plans; this widens one plan", file.shape().plans).into());
    }
    let shape = NetworkShape { plans: 3, ..*file.shape() };
    // The trajectory config of every preset: an output of ±1 is ±12 m.
    let lateral_range = egodrive_shared::TrajectoryConfig::default().lateral_range;
    let scale: f32 = std::env::var("SCALE").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let widened = |t: &[f32], bias: bool| -> Vec<f32> {
        // Row by row: the mean head's weight is [inputs, outputs], its bias one row.
        t.chunks(ACTION_DIM)
            .flat_map(|row| {
                let mut v = Vec::with_capacity(3 * (ACTION_DIM + 1));
                for k in 0..3 {
                    for (i, w) in row.iter().enumerate() {
                        // Outputs alternate lateral offset and speed, knot by knot.
                        let shift = if bias && k > 0 && i % 2 == 0 {
                            let y = scale * LANE_CHANGE[i / 2] / lateral_range;
                            if k == 1 { y } else { -y }
                        } else {
                            0.0
                        };
                        v.push(w + shift);
                    }
                }
                v.extend(if bias { [1.0, 0.0, 0.0] } else { [0.0; 3] });
                v
            })
            .collect()
    };
    let (weight, bias) = (widened(file.tensor(ActorMeanWeight), false), widened(file.tensor(ActorMeanBias), true));
    let header = file.header();
    let meta = PolicyMetadata {
        run_id: "manoeuvres".into(),
        seed: header.seed,
        update: header.update,
        hyperparameters: vec![],
        settings: header.settings,
    };
    std::fs::write(
        out,
        encode(&shape, &meta, |kind| match kind {
            ActorMeanWeight => &weight,
            ActorMeanBias => &bias,
            other => file.tensor(other),
        })?,
    )?;
    Ok(())
}
