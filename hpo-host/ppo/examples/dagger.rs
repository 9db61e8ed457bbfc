//! Imitation diagnostics for issue #4: DAgger from the short-sighted scripted baseline.
//!
//! Why: PPO's quick policies stop behind the first obstacle in their lane. This asks whether
//! the network can learn lane changes from the image at all, given an expert that labels every
//! state the learner reaches (DAgger: Ross et al. 2011), and where it fails.
//!
//! ```sh
//! # 3 DAgger iterations of 30,000 labelled decisions, expert sight 25 m, cruise 8 m/s, 4 epochs
//! # (passes over the data: twice that at iteration 0):
//! cargo run --release -p egodrive-ppo --example dagger -- 3 30000 25 8 4 runs/dagger
//! # Fits long enough to learn where lane changes begin (100 passes, then 50; about 35 minutes):
//! MIMALLOC_PURGE_DELAY=-1 cargo run --release -p egodrive-ppo --example dagger -- 2 30000 25 8 50 runs/dagger-long
//! # The same with the paper network (84×84, 256 units), or the quick heads on 84×84:
//! NET=paper cargo run --release -p egodrive-ppo --example dagger -- 1 30000 25 8 4 runs/dagger-paper
//! # One episode of agent 0 driven by a policy, every 10th decision: expert's and policy's knots,
//! # what the cage did, and what is around the car:
//! cargo run --release -p egodrive-ppo --example dagger -- diag runs/dagger/iter2.policy
//! ```
//!
//! Iteration 0 is behaviour cloning (the expert drives); iteration i lets the expert drive each
//! decision with probability 0.5^i and the policy (the runtime, deterministic, through its cage)
//! otherwise, labels every decision with the expert's action (the one its plan was expanded from:
//! `imitation::Expert`; until 2026-12-17 it was read back off the plan, a projection up to
//! 0.027 off), aggregates and refits. The expert
//! is `BaselineDriver` with a limited sight (it knows obstacles only that far ahead, as the
//! camera resolves them). Decisions standing still with a standing label are kept at 5 %: they
//! would otherwise fill the data. The simulator is the quick preset's with 2×2 obstacle
//! sub-sampling and 2,000-decision episodes; the cage has the training limits. Overrides:
//! `STOP_MARGIN=m` (the cage's stop margin), `NOISE_RATE=r` (the camera's perception noise),
//! `OVERSAMPLE=k` (every lane-change decision k times per epoch), `NET=paper|84` (network),
//! `EXPERT=yardstick` (the expert's tuning, see `short_sighted`), `CRUISE=v` (diag's expert),
//! `EGO=n` (the network also takes the first n ego inputs: 1 is the car's speed),
//! `LR_DECAY=g` (the refits' learning rate shrinks by g per iteration), `RESUME=DIR:k` (go on
//! from iteration k of a run written to DIR), `SNAPSHOTS=p` (also write the weights after each
//! pass from pass p on, for weight averaging), `FRESH=1` (refit each iteration from the initial
//! weights instead of the last fit's), `PLANS=3` (a network of three plans, keep, change up,
//! change down: each label fits its manoeuvre's knots, and the scores learn the manoeuvre;
//! `RESUME` from a network of one plan starts every plan as its knots, every score at 0).
//! After each fit it prints the lateral knots' squared error on the training data itself,
//! split by what the expert's plan does (keep the lane, begin a lane change, continue one),
//! beside that of a plan with no lateral offset; for the decisions that begin a change, how
//! often the fit's last lateral knot points the expert's way and how far it goes (its share of
//! the label's); the same on a third as many labelled decisions that no fit trains on (the
//! expert driving, episodes of other seeds); then an evaluation on 6 held-out seeds.

use burn::optim::AdamConfig;
use burn::prelude::*;
use egodrive_ppo::config::{Preset, TrainConfig};
use egodrive_ppo::eval::{evaluate_policy, held_out_seeds};
use egodrive_ppo::imitation::{Demonstrations, Expert, ImitationConfig, clone_pass};
use egodrive_ppo::input::{ego_input, network_input};
use egodrive_ppo::model::ActorCritic;
use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::network::NetworkShape;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use egodrive_shared::{Command, Trajectory};
use egodrive_sim::drivers::{BaselineConfig, answer};
use egodrive_sim::{VecEnv, World};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type Error = Box<dyn std::error::Error>;

/// The binary's allocator (see the dev-dependency's note).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// What agent `i`'s expert plan does: keep the lane, begin a lane change (the plan ends in
/// another lane and the car is still within 0.5 m of its lane's centre) or continue one; and
/// the plan it belongs to in a network of three (0 keeps the lane, 1 ends in a lane of higher
/// index, 2 in one of lower index).
fn manoeuvre(world: &World, i: usize, plan: &Trajectory) -> (Manoeuvre, u8) {
    let (track, me) = (world.track(), &world.agents()[i]);
    let which = egodrive_ppo::dagger::plan_of(world, i, plan);
    if which == 0 {
        (Manoeuvre::Keeping, which)
    } else if (me.frenet.d - track.lane_offset(track.nearest_lane(me.frenet.d))).abs() < 0.5 {
        (Manoeuvre::Beginning, which)
    } else {
        (Manoeuvre::Changing, which)
    }
}

/// What the expert's plan does with the lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Manoeuvre {
    Keeping,
    Beginning,
    Changing,
}

fn config() -> TrainConfig {
    let mut cfg = TrainConfig::preset(Preset::QuickPpo);
    match std::env::var("NET").as_deref() {
        Ok("paper") => cfg.network = NetworkShape::PAPER,
        Ok("84") => cfg.network.downsample = 1,
        _ => {}
    }
    if let Some(e) = std::env::var("EGO").ok().and_then(|s| s.parse().ok()) {
        cfg.network.ego_inputs = e;
    }
    if let Some(p) = std::env::var("PLANS").ok().and_then(|s| s.parse().ok()) {
        cfg.network.plans = p;
    }
    cfg.sim.obstacle_supersampling = 2;
    cfg.sim.max_episode_steps = 2000;
    if let Some(m) = std::env::var("STOP_MARGIN").ok().and_then(|s| s.parse().ok()) {
        cfg.limits.stop_margin = m;
    }
    if let Some(r) = std::env::var("NOISE_RATE").ok().and_then(|s| s.parse().ok()) {
        cfg.sim.noise_rate = r;
    }
    cfg
}

/// The expert: the baseline with a limited sight. By default only its sight and cruise speed
/// change (it keeps its 15 m stop gap and 0.6 m/s² planning deceleration); `EXPERT=yardstick`
/// tunes it as the sight-limited yardstick ([`BaselineConfig::sight_limited`]: a 5 m gap,
/// braking as hard as its sight needs), the tuning whose lap rates the README tabulates.
fn short_sighted(sight: f32, cruise: f32) -> BaselineConfig {
    let yardstick = std::env::var("EXPERT").as_deref() == Ok("yardstick");
    ImitationConfig { sight, cruise_speed: cruise, yardstick, ..ImitationConfig::default() }.expert()
}

fn export(model: &ActorCritic, cfg: &TrainConfig, it: usize) -> Result<Vec<u8>, Error> {
    let meta = PolicyMetadata {
        run_id: "dagger".into(),
        seed: cfg.seed,
        update: it as u32,
        hyperparameters: vec![],
        settings: Some(cfg.runtime_settings()),
    };
    Ok(model.valid().to_weight_file(&cfg.network, &meta).map_err(|e| format!("{e:?}"))?)
}

/// The aggregated data set: network inputs, expert labels, and what the expert's plan does.
#[derive(Default)]
struct Dataset {
    images: Vec<u8>,
    ego: Vec<f32>,
    labels: Vec<f32>,
    manoeuvres: Vec<Manoeuvre>,
    /// The plan each label belongs to ([`manoeuvre`]).
    plans: Vec<u8>,
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("diag") {
        let path = args.get(2).ok_or("diag POLICY [sight]")?;
        return diag(path, args.get(3).and_then(|s| s.parse().ok()).unwrap_or(25.0));
    }
    let arg = |i: usize, d: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (iterations, samples) = (arg(1, 3.0) as usize, arg(2, 30000.0) as usize);
    let (sight, cruise, epochs) = (arg(3, 25.0) as f32, arg(4, 8.0) as f32, arg(5, 4.0) as usize);
    let out = args.get(6).cloned().unwrap_or_else(|| "runs/dagger".into());
    std::fs::create_dir_all(&out)?;

    let cfg = config();
    let side = cfg.network.input_side();
    let px = 3 * side * side;
    let device = Device::flex().autodiff();
    let mut model = ActorCritic::init(&cfg.network, cfg.seed, &device);
    let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
    // `FRESH=1` refits each iteration from these initial weights, with a new optimiser and
    // iteration 0's passes and learning rate, on all the data so far (DAgger as Ross et al.
    // state it); the latest fit still drives the next collection.
    let fresh = std::env::var("FRESH").is_ok_and(|v| v == "1");
    let initial = model.clone();
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    let expert = short_sighted(sight, cruise);
    let mut data = Dataset::default();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let eval_seeds = held_out_seeds(6);
    // Labelled decisions no fit trains on (the expert drives, episodes of other seeds, its own
    // random stream so the training data stay as they were): does a fit that begins lane
    // changes on its training images also begin them on new ones?
    let mut unseen = Dataset::default();
    {
        let weights = AlignedBytes::from_slice(&export(&model, &cfg, 0)?);
        let mut runtime = Runtime::new(&weights, rt_cfg).map_err(|e| format!("{e:?}"))?;
        let mut own = ChaCha8Rng::seed_from_u64(9);
        collect(&cfg, expert, &mut runtime, 1.0, 9000, samples.div_ceil(3), &mut own, &mut unseen)?;
    }

    // `RESUME=DIR:k` goes on from iteration k of an earlier run written to DIR: it relabels
    // iterations 0..k's decisions with the policies that run saved (the same seeds and expert
    // shares; the random stream, shared with the fits' shuffles, differs), starts the fit from
    // DIR/iter{k-1}.policy with a fresh optimiser, and goes on from iteration k.
    let resume = std::env::var("RESUME").ok().map(|r| -> Result<(String, usize), Error> {
        let (dir, k) = r.rsplit_once(':').ok_or("RESUME=DIR:k")?;
        Ok((dir.to_string(), k.parse::<usize>()?.max(1)))
    });
    let resume = resume.transpose()?;
    let first = resume.as_ref().map_or(0, |(_, k)| *k);
    if let Some((dir, k)) = &resume {
        for it in 0..*k {
            let weights = if it == 0 {
                AlignedBytes::from_slice(&export(&model, &cfg, 0)?)
            } else {
                AlignedBytes::from_slice(&std::fs::read(format!("{dir}/iter{}.policy", it - 1))?)
            };
            let mut runtime = Runtime::new(&weights, rt_cfg).map_err(|e| format!("{e:?}"))?;
            let beta = 0.5f64.powi(it as i32);
            collect(&cfg, expert, &mut runtime, beta, 1000 + it as u64, samples, &mut rng, &mut data)?;
            println!("iter {it} relabelled with {dir}'s policies: data {}", data.manoeuvres.len());
        }
        let bytes = AlignedBytes::from_slice(&std::fs::read(format!("{dir}/iter{}.policy", k - 1))?);
        let file = egodrive_shared::WeightFile::parse(&bytes).map_err(|e| format!("{e:?}"))?;
        let one_plan = egodrive_shared::NetworkShape { plans: 1, ..cfg.network };
        model = if file.shape() == &cfg.network {
            ActorCritic::from_weight_file(&file, &device)
        } else if file.shape() == &one_plan {
            // A network of one plan goes on as several: each plan starts as its knots, every
            // score at 0 (so the first plan, keeping the lane, drives until the fit says more).
            let widened = AlignedBytes::from_slice(&widen(&file, &cfg.network)?);
            let file = egodrive_shared::WeightFile::parse(&widened).map_err(|e| format!("{e:?}"))?;
            ActorCritic::from_weight_file(&file, &device)
        } else {
            return Err(
                format!("{dir}/iter{}.policy: its network differs from this run's (NET, EGO, PLANS)", k - 1).into()
            );
        };
    }

    for it in first..=iterations {
        let beta = 0.5f64.powi(it as i32);
        let t0 = std::time::Instant::now();
        let weights = AlignedBytes::from_slice(&export(&model, &cfg, it)?);
        let mut runtime = Runtime::new(&weights, rt_cfg).map_err(|e| format!("{e:?}"))?;
        let (collected, ended, terminated) =
            collect(&cfg, expert, &mut runtime, beta, 1000 + it as u64, samples, &mut rng, &mut data)?;
        let total = data.manoeuvres.len();
        let visible = |m: Manoeuvre| {
            let n = side * side;
            let idx: Vec<usize> = (0..total).filter(|&j| data.manoeuvres[j] == m).collect();
            let with = idx
                .iter()
                .filter(|&&j| {
                    let img = &data.images[j * px..(j + 1) * px];
                    (0..n).any(|p| {
                        egodrive_shared::Class::from_color([img[p], img[n + p], img[2 * n + p]])
                            .is_some_and(|c| c.is_obstacle())
                    })
                })
                .count();
            100.0 * with as f32 / idx.len().max(1) as f32
        };
        println!(
            "iter {it}: expert share {beta:.2}, {collected} decisions in {:.1}s ({ended} episodes ended, {terminated} terminated), data {total}",
            t0.elapsed().as_secs_f32()
        );
        println!(
            "  decisions with an obstacle pixel in the network input: keeping {:.0} %, beginning {:.0} %, continuing {:.0} %",
            visible(Manoeuvre::Keeping),
            visible(Manoeuvre::Beginning),
            visible(Manoeuvre::Changing)
        );

        let t1 = std::time::Instant::now();
        // `LR_DECAY=g` scales the refits' learning rate by g at each iteration after the first
        // (5e-4 · g^(i-1)): later iterations then move the fit less, so the data of one
        // iteration cannot undo what the previous ones taught.
        let decay: f64 = std::env::var("LR_DECAY").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0);
        let (passes, lr) =
            if it == 0 || fresh { (2 * epochs, 1e-3) } else { (epochs, 5e-4 * decay.powi(it as i32 - 1)) };
        if fresh && it > 0 {
            model = initial.clone();
            optim = AdamConfig::new().with_epsilon(1e-5).init();
        }
        // `OVERSAMPLE=k` repeats every lane-change decision k times in each epoch.
        let repeat = std::env::var("OVERSAMPLE").ok().and_then(|s| s.parse().ok()).unwrap_or(1usize).max(1);
        let mut order: Vec<usize> = (0..total)
            .flat_map(|j| std::iter::repeat_n(j, if data.manoeuvres[j] == Manoeuvre::Keeping { 1 } else { repeat }))
            .collect();
        let plans: &[u8] = if cfg.network.plans > 1 { &data.plans } else { &[] };
        let demos = Demonstrations { images: &data.images, ego: &data.ego, labels: &data.labels, plans, side };
        // `SNAPSHOTS=p` writes the weights after every pass from pass p on, as
        // `iter{it}-pass{e}.policy`: the points along one fit's path that stochastic weight
        // averaging (Izmailov et al. 2018; the `soup` example) averages.
        let snapshots: Option<usize> = std::env::var("SNAPSHOTS").ok().and_then(|s| s.parse().ok());
        for e in 0..passes {
            order.shuffle(&mut rng);
            let (fitted, mse) = clone_pass(model, &mut optim, &demos, &order, lr, &device);
            model = fitted;
            if snapshots.is_some_and(|p| e >= p) {
                std::fs::write(format!("{out}/iter{it}-pass{e}.policy"), export(&model, &cfg, it + 1)?)?;
            }
            if e < 2 || e + 1 == passes || (e + 1) % 10 == 0 {
                println!("  epoch {e}: mse {mse:.5} ({:.1}s)", t1.elapsed().as_secs_f32());
            }
        }
        let [keeping, beginning, changing] = lateral_errors(Some(&model), &data, side)?;
        let [zero_k, zero_b, zero_c] = lateral_errors(None, &data, side)?;
        let count = |m: Manoeuvre| data.manoeuvres.iter().filter(|x| **x == m).count();
        println!(
            "  fit {:.1}s; lateral mse on the training data: keeping {keeping:.5}, beginning a change {beginning:.5} ({}), changing {changing:.5} ({}), of {total}",
            t1.elapsed().as_secs_f32(),
            count(Manoeuvre::Beginning),
            count(Manoeuvre::Changing)
        );
        println!("  (a policy that plans no lateral offset at all: {zero_k:.5}, {zero_b:.5}, {zero_c:.5})");
        show_beginnings(&model, &data, side, "training data")?;
        let [keeping, beginning, changing] = lateral_errors(Some(&model), &unseen, side)?;
        let [zero_k, zero_b, zero_c] = lateral_errors(None, &unseen, side)?;
        println!(
            "  on {} unseen decisions (other seeds, the expert driving): keeping {keeping:.5}, beginning {beginning:.5}, changing {changing:.5} (no offset: {zero_k:.5}, {zero_b:.5}, {zero_c:.5})",
            unseen.manoeuvres.len()
        );
        show_beginnings(&model, &unseen, side, "unseen decisions")?;
        let weights = export(&model, &cfg, it + 1)?;
        std::fs::write(format!("{out}/iter{it}.policy"), &weights)?;
        let ev = evaluate_policy(&weights, &cfg, &eval_seeds)?;
        println!(
            "  held-out, 6 seeds x 5 agents, 2000 decisions: return {:.1}, laps {:.0} %, collisions {:.0} %, off-road {:.0} %, distance {:.0} m",
            ev.mean_return,
            100.0 * ev.lap_completion_rate,
            100.0 * ev.collision_rate,
            100.0 * ev.off_road_rate,
            ev.mean_distance
        );
    }
    Ok(())
}

/// `file`'s weights as a network of `shape`'s plans: every plan's mean head a copy of the
/// file's, and every score's weights 0.
fn widen(file: &egodrive_shared::WeightFile<'_>, shape: &NetworkShape) -> Result<Vec<u8>, Error> {
    use egodrive_shared::TensorKind::{ActorMeanBias, ActorMeanWeight};
    let plans = shape.plans as usize;
    let width = file.tensor(ActorMeanBias).len().max(1);
    let widened = |t: &[f32], width: usize| -> Vec<f32> {
        t.chunks(width)
            .flat_map(|row| {
                let knots = row.iter().copied().cycle().take(plans * width);
                knots.chain(std::iter::repeat_n(0.0, plans))
            })
            .collect()
    };
    let (weight, bias) = (widened(file.tensor(ActorMeanWeight), width), widened(file.tensor(ActorMeanBias), width));
    let header = file.header();
    let meta = PolicyMetadata {
        run_id: header.run_id.to_string(),
        seed: header.seed,
        update: header.update,
        hyperparameters: vec![],
        settings: header.settings,
    };
    Ok(egodrive_shared::weights::encode(shape, &meta, |kind| match kind {
        ActorMeanWeight => &weight,
        ActorMeanBias => &bias,
        other => file.tensor(other),
    })?)
}

/// Labels `samples` decisions into `data` from episodes seeded `seed`: the expert drives each
/// decision with probability `beta`, `runtime` (deterministic, through its cage) otherwise.
/// Returns the decisions kept, the episodes ended and those terminated.
#[allow(clippy::too_many_arguments)]
fn collect(
    cfg: &TrainConfig,
    expert: BaselineConfig,
    runtime: &mut Runtime,
    beta: f64,
    seed: u64,
    samples: usize,
    rng: &mut ChaCha8Rng,
    data: &mut Dataset,
) -> Result<(usize, usize, usize), Error> {
    let d = cfg.network.downsample as usize;
    let mut env = VecEnv::new(cfg.sim.clone())?;
    env.reset(seed);
    let mut teacher = Expert::new(expert, cfg.sim.trajectory);
    let mut commands = vec![Command::default(); env.len()];
    let (mut collected, mut ended, mut terminated) = (0, 0, 0);
    while collected < samples {
        for (i, cmd) in commands.iter_mut().enumerate() {
            let obs = env.observations()[i].clone();
            let (plan, label) = teacher.decide(env.world(), i);
            let standing = obs.ego.speed < 0.3 && label.iter().skip(1).step_by(2).all(|v| *v < -0.95);
            if !standing || rng.random_bool(0.05) {
                let (m, which) = manoeuvre(env.world(), i, &plan);
                data.manoeuvres.push(m);
                data.plans.push(which);
                data.images.extend(network_input(&obs, d));
                data.ego.extend(ego_input(&obs, cfg.network.ego_inputs as usize));
                data.labels.extend(label);
                collected += 1;
            }
            if rng.random_bool(beta) {
                *cmd = answer(&obs, plan);
            } else {
                runtime.step(&obs, Mode::Deterministic, obs.header.timestamp_ns, cmd);
            }
        }
        for s in env.step(&commands)? {
            ended += usize::from(s.done());
            terminated += usize::from(s.terminated);
        }
    }
    Ok((collected, ended, terminated))
}

/// Mean squared error of the lateral knots on (up to about 4,000 of, evenly spread) the
/// decisions of each manoeuvre in `data`; with no model, of a zero prediction.
fn lateral_errors(model: Option<&ActorCritic>, data: &Dataset, side: usize) -> Result<[f64; 3], Error> {
    let (valid, dev, px) = (model.map(|m| m.valid()), Device::flex(), 3 * side * side);
    let e = model.map_or(0, ActorCritic::ego_inputs);
    let mut out = [0.0; 3];
    for (slot, m) in [Manoeuvre::Keeping, Manoeuvre::Beginning, Manoeuvre::Changing].into_iter().enumerate() {
        let all: Vec<usize> = (0..data.manoeuvres.len()).filter(|&j| data.manoeuvres[j] == m).collect();
        let idx: Vec<usize> = all.iter().copied().step_by(all.len().div_ceil(4000).max(1)).collect();
        let (mut sum, mut n) = (0.0f64, 0usize);
        for chunk in idx.chunks(256) {
            let pix: Vec<f32> = chunk
                .iter()
                .flat_map(|&j| data.images[j * px..(j + 1) * px].iter().map(|v| *v as f32 / 255.0))
                .collect();
            let ego: Vec<f32> = chunk.iter().flat_map(|&j| data.ego[j * e..(j + 1) * e].iter().copied()).collect();
            let mean = match &valid {
                Some(v) => {
                    v.forward_pixels(&pix, &ego, chunk.len(), side, &dev).mean.into_data().try_to_vec::<f32>()?
                }
                None => vec![0.0; chunk.len() * ACTION_DIM],
            };
            for (r, &j) in chunk.iter().enumerate() {
                for k in (0..ACTION_DIM).step_by(2) {
                    sum += f64::from((mean[r * ACTION_DIM + k] - data.labels[j * ACTION_DIM + k]).powi(2));
                    n += 1;
                }
            }
        }
        out[slot] = sum / n.max(1) as f64;
    }
    Ok(out)
}

/// The last lateral knot of the expert's label and of the fit on the decisions of `data` that
/// begin a lane change: how often the fit points the right way, and how far it goes (share of the label).
fn show_beginnings(model: &ActorCritic, data: &Dataset, side: usize, what: &str) -> Result<(), Error> {
    let (valid, dev, px) = (model.valid(), Device::flex(), 3 * side * side);
    let e = model.ego_inputs();
    let idx: Vec<usize> = (0..data.manoeuvres.len()).filter(|&j| data.manoeuvres[j] == Manoeuvre::Beginning).collect();
    let (mut right_way, mut share, mut left) = (0usize, 0.0f64, 0usize);
    let mut hist = [0usize; 6];
    for chunk in idx.chunks(256) {
        let pix: Vec<f32> =
            chunk.iter().flat_map(|&j| data.images[j * px..(j + 1) * px].iter().map(|v| *v as f32 / 255.0)).collect();
        let ego: Vec<f32> = chunk.iter().flat_map(|&j| data.ego[j * e..(j + 1) * e].iter().copied()).collect();
        let mean = valid.forward_pixels(&pix, &ego, chunk.len(), side, &dev).mean.into_data().try_to_vec::<f32>()?;
        for (r, &j) in chunk.iter().enumerate() {
            let label = data.labels[j * ACTION_DIM + ACTION_DIM - 2];
            let fit = mean[r * ACTION_DIM + ACTION_DIM - 2];
            left += usize::from(label > 0.0);
            right_way += usize::from(label * fit > 0.0);
            let q = f64::from(fit / label);
            share += q;
            hist[((q * 5.0).floor().clamp(0.0, 5.0)) as usize] += 1;
        }
    }
    let n = idx.len().max(1) as f64;
    println!(
        "  beginnings in the {what}: {:.0} % to the left; fit's last lateral knot points the right way in {:.0} %, mean share of the label {:.2}; shares <0.2 .. >=1 by 0.2: {hist:?}",
        100.0 * left as f64 / n,
        100.0 * right_way as f64 / n,
        share / n
    );
    Ok(())
}

/// One episode of agent 0 under `path`'s policy, every 10th decision.
fn diag(path: &str, sight: f32) -> Result<(), Error> {
    let cfg = config();
    let weights = AlignedBytes::from_slice(&std::fs::read(path)?);
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    let mut runtime = Runtime::new(&weights, rt_cfg).map_err(|e| format!("{e:?}"))?;
    let mut env = VecEnv::new(cfg.sim.clone())?;
    env.reset(424242);
    let cruise = std::env::var("CRUISE").ok().and_then(|s| s.parse().ok()).unwrap_or(8.0);
    let mut teacher = Expert::new(short_sighted(sight, cruise), cfg.sim.trajectory);
    let mut commands = vec![Command::default(); env.len()];
    let lateral = |a: &[f32; ACTION_DIM]| a.iter().step_by(2).map(|v| format!("{v:+.2}")).collect::<Vec<_>>().join(" ");
    let speed = |a: &[f32; ACTION_DIM]| {
        a.iter()
            .skip(1)
            .step_by(2)
            .map(|v| format!("{:.1}", (v + 1.0) * 0.5 * cfg.sim.trajectory.speed_range))
            .collect::<Vec<_>>()
            .join(" ")
    };
    for step in 0..cfg.sim.max_episode_steps {
        for (i, cmd) in commands.iter_mut().enumerate() {
            let obs = env.observations()[i].clone();
            let label = teacher.label(env.world(), i);
            let status = runtime.step(&obs, Mode::Deterministic, obs.header.timestamp_ns, cmd);
            if i == 0 && step % 10 == 0 {
                let a = &env.agents()[0];
                println!(
                    "t{step:4} s {:7.1} d {:+.2} v {:4.1} | expert lat {} v {} | policy lat {} v {} | {status:?} blend {:.2} stop {:.1}",
                    a.frenet.s,
                    a.frenet.d,
                    a.vehicle.speed,
                    lateral(&label),
                    speed(&label),
                    lateral(&cmd.policy.mean),
                    speed(&cmd.policy.mean),
                    cmd.safety.blend,
                    cmd.safety.stop_distance
                );
            }
        }
        if step % 100 == 0 {
            let w = env.world();
            let me = &w.agents()[0];
            for o in w.obstacles().iter().filter(|o| o.active) {
                let x = w.track().delta_s(me.frenet.s, o.at.s);
                if x > -30.0 && x < 60.0 {
                    println!("      {:?} at {x:+.1} m, d {:+.2}, {:.1} m/s", o.kind, o.at.d, o.current_speed);
                }
            }
        }
        if env.step(&commands)?.first().is_some_and(|s| s.done()) {
            println!("agent 0's episode ended at decision {step} (terminated: {})", env.last_steps()[0].terminated);
        }
    }
    Ok(())
}
