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

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (out, inputs) = args.split_first().ok_or("soup OUT IN IN...")?;
    if inputs.is_empty() {
        return Err("soup OUT IN IN...: no input policies".into());
    }
    let files: Vec<Vec<u8>> = inputs.iter().map(std::fs::read).collect::<Result<_, _>>()?;
    let averaged =
        egodrive_ppo::dagger::average_policies(&files).map_err(|e| format!("{e} (in the order {inputs:?})"))?;
    std::fs::write(out, averaged)?;
    println!("{out}: the mean of {} policies", files.len());
    Ok(())
}
