//! Weight averaging ("model soup", Wortsman et al. 2022; SWA, Izmailov et al. 2018) of
//! policies of one lineage, for issue #4.
//!
//! Why: DAgger's refits each start from the previous iteration's weights, so its iterations lie
//! close together in weight space, yet their closed-loop pass rates swing by 20 points from
//! one iteration to the next. An average of such neighbours is often better than any one of
//! them; this writes the element-wise mean of every tensor to a new weight file.
//!
//! ```sh
//! cargo run --release -p egodrive-ppo --example soup -- runs/soup.policy runs/clone84-ego4/iter{2,3,4,5,6}.policy
//! ```

use egodrive_shared::weights::{AlignedBytes, PolicyMetadata, encode};
use egodrive_shared::{TensorKind, WeightFile};

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (out, inputs) = args.split_first().ok_or("soup OUT IN IN...")?;
    if inputs.is_empty() {
        return Err("soup OUT IN IN...: no input policies".into());
    }
    let bytes: Vec<AlignedBytes> =
        inputs.iter().map(|p| std::fs::read(p).map(|b| AlignedBytes::from_slice(&b))).collect::<Result<_, _>>()?;
    let files: Vec<WeightFile> = bytes
        .iter()
        .zip(inputs)
        .map(|(b, p)| WeightFile::parse(b.as_bytes()).map_err(|e| format!("{p}: {e:?}")))
        .collect::<Result<_, _>>()?;
    let shape = *files[0].shape();
    if let Some(i) = files.iter().position(|f| *f.shape() != shape) {
        return Err(format!("{} has another network shape than {}", inputs[i], inputs[0]).into());
    }
    let means: Vec<(TensorKind, Vec<f32>)> = shape
        .tensors()
        .into_iter()
        .map(|spec| {
            let mut sum = vec![0.0f64; spec.len()];
            for f in &files {
                for (s, v) in sum.iter_mut().zip(f.tensor(spec.kind)) {
                    *s += f64::from(*v);
                }
            }
            (spec.kind, sum.iter().map(|s| (s / files.len() as f64) as f32).collect())
        })
        .collect();
    let header = files[0].header();
    let metadata = PolicyMetadata {
        run_id: "soup".into(),
        seed: header.seed,
        update: header.update,
        hyperparameters: header.hyperparameters.iter().map(|h| (h.name.to_string(), h.value)).collect(),
    };
    let encoded = encode(&shape, &metadata, |kind| {
        means.iter().find(|(k, _)| *k == kind).map(|(_, v)| v.as_slice()).unwrap_or(&[])
    })?;
    std::fs::write(out, encoded)?;
    println!("{out}: the mean of {} policies", files.len());
    Ok(())
}
