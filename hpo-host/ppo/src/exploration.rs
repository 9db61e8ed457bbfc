//! The exploration noise the trainer feeds the runtime's sampled mode: one standard-normal
//! draw per action dimension, agent and decision, optionally correlated in time.
//!
//! Each agent's draws follow z_t = ρ·z_{t−1} + √(1−ρ²)·η_t (η_t independent standard normal),
//! restarted from a fresh draw when its episode ends. Every z_t is standard normal, so the
//! runtime's log-prob of the action is the policy's as before; with ρ > 0 a perturbation
//! lasts about 1/(1−ρ) decisions, the idea of Ornstein–Uhlenbeck and gSDE exploration. A
//! trajectory replanned at 10 Hz needs that: one decision's lateral offset is replaced by the
//! next one's before the car has moved sideways. ρ = 0 gives ML-Agents' independent draws,
//! bit for bit the same stream.

use egodrive_shared::dims::ACTION_DIM;
use rand::Rng;
use rand_distr::StandardNormal;

/// Every agent's current noise.
#[derive(Debug, Clone)]
pub struct ExplorationNoise {
    rho: f32,
    draws: Vec<[f32; ACTION_DIM]>,
    fresh: Vec<bool>,
}

impl ExplorationNoise {
    /// Noise for `agents` agents with decision-to-decision correlation `rho` ∈ [0, 1).
    pub fn new(agents: usize, rho: f32) -> Self {
        Self { rho, draws: vec![[0.0; ACTION_DIM]; agents], fresh: vec![true; agents] }
    }

    /// The next decision's draws for every agent (agent order, then dimension order).
    pub fn next<R: Rng>(&mut self, rng: &mut R) -> &[[f32; ACTION_DIM]] {
        for (z, fresh) in self.draws.iter_mut().zip(&mut self.fresh) {
            let keep = if *fresh { 0.0 } else { self.rho };
            let scale = (1.0 - keep * keep).sqrt();
            for zk in z.iter_mut() {
                let eta: f32 = rng.sample(StandardNormal);
                *zk = keep * *zk + scale * eta;
            }
            *fresh = false;
        }
        &self.draws
    }

    /// Agent `agent`'s episode ended: its next draw is independent of the last.
    pub fn restart(&mut self, agent: usize) {
        if let Some(f) = self.fresh.get_mut(agent) {
            *f = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn independent_noise_is_the_plain_normal_stream() {
        let (mut a, mut b) = (ChaCha8Rng::seed_from_u64(3), ChaCha8Rng::seed_from_u64(3));
        let mut noise = ExplorationNoise::new(2, 0.0);
        for _ in 0..5 {
            let z = noise.next(&mut a).to_vec();
            let plain: Vec<[f32; ACTION_DIM]> =
                (0..2).map(|_| core::array::from_fn(|_| b.sample(StandardNormal))).collect();
            assert_eq!(z, plain);
        }
    }

    #[test]
    fn correlated_noise_stays_standard_normal_with_the_asked_correlation() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let rho = 0.9;
        let mut noise = ExplorationNoise::new(1, rho);
        let xs: Vec<f64> = (0..60_000).map(|_| noise.next(&mut rng)[0][0] as f64).collect();
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let lag1 = xs.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / (n - 1.0) / var;
        assert!(mean.abs() < 0.06, "mean {mean}");
        assert!((var - 1.0).abs() < 0.06, "variance {var}");
        assert!((lag1 - rho as f64).abs() < 0.01, "lag-1 correlation {lag1}");
    }

    #[test]
    fn a_new_episode_forgets_the_last_draw() {
        // With ρ close to 1 consecutive draws nearly repeat; after a restart they do not.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut noise = ExplorationNoise::new(2, 0.999);
        let first = noise.next(&mut rng).to_vec();
        noise.restart(1);
        let second = noise.next(&mut rng).to_vec();
        let moved =
            |a: &[f32; ACTION_DIM], b: &[f32; ACTION_DIM]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>();
        assert!(moved(&first[0], &second[0]) < 0.1 * ACTION_DIM as f32 * 0.5);
        assert!(moved(&first[1], &second[1]) > 2.0, "agent 1 restarted");
        noise.restart(7); // out of range: ignored
    }
}
