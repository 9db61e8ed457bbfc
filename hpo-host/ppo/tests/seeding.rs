//! Trainings on parallel threads of one process: each starts from its own seed's weights and
//! ends where it ends when it runs alone. burn draws initial weights from one generator per
//! process, so without `seeding::seeded_draw` two runs that seed and draw at once interleave
//! their draws.

mod common;

use egodrive_ppo::{TrainConfig, train};

fn run(seed: u64) -> Vec<u8> {
    let cfg = TrainConfig { seed, ..common::tiny_run(1) };
    train(&cfg, |_| {}).expect("trains").final_policy
}

#[test]
fn trainings_on_parallel_threads_give_their_seeds_policies() {
    let alone: Vec<Vec<u8>> = [1, 2].map(run).to_vec();
    assert_ne!(alone[0], alone[1], "two seeds, two policies");
    for _ in 0..3 {
        // Four at once, two of each seed, so that draws of the same and of another seed overlap.
        let together: Vec<(u64, Vec<u8>)> = std::thread::scope(|s| {
            let runs: Vec<_> = [1u64, 2, 1, 2].map(|seed| s.spawn(move || (seed, run(seed)))).into_iter().collect();
            runs.into_iter().map(|h| h.join().expect("joins")).collect()
        });
        for (seed, policy) in together {
            assert!(policy == alone[seed as usize - 1], "seed {seed} on a parallel thread drew other weights");
        }
    }
}
