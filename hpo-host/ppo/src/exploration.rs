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
//!
//! Optionally the draws are also correlated across the six knots of one plan, lateral
//! offsets among themselves and speeds among themselves (a squared-exponential kernel of
//! `length` knots, each marginal still standard normal). Independent draws per knot make a
//! zig-zag plan that the cage's limit repair throws away almost entirely; a smooth draw is a
//! plan the repair keeps more of, so the exploring action is the one executed.

use egodrive_shared::dims::{ACTION_DIM, KNOTS};
use rand::Rng;
use rand_distr::StandardNormal;

/// Every agent's current noise.
#[derive(Debug, Clone)]
pub struct ExplorationNoise {
    rho: f32,
    draws: Vec<[f32; ACTION_DIM]>,
    fresh: Vec<bool>,
    /// Lower-triangular factor of the knots' correlation; `None`: independent knots.
    across_knots: Option<[[f32; KNOTS]; KNOTS]>,
    mixed: Vec<[f32; ACTION_DIM]>,
}

impl ExplorationNoise {
    /// Noise for `agents` agents with decision-to-decision correlation `rho` ∈ [0, 1).
    pub fn new(agents: usize, rho: f32) -> Self {
        Self {
            rho,
            draws: vec![[0.0; ACTION_DIM]; agents],
            fresh: vec![true; agents],
            across_knots: None,
            mixed: vec![[0.0; ACTION_DIM]; agents],
        }
    }

    /// The same noise, correlated across knots with correlation exp(−(j−k)²/(2·length²))
    /// between knots j and k (`length` in knots; 0 keeps them independent).
    pub fn with_knot_correlation(mut self, length: f32) -> Self {
        self.across_knots = (length > 0.0).then(|| cholesky_unit(length));
        self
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
        let Some(factor) = &self.across_knots else { return &self.draws };
        for (w, z) in self.draws.iter().zip(self.mixed.iter_mut()) {
            // Lateral offsets are the even outputs, speeds the odd ones.
            for parity in 0..2 {
                for (j, row) in factor.iter().enumerate() {
                    z[2 * j + parity] = row.iter().enumerate().map(|(k, l)| l * w[2 * k + parity]).sum();
                }
            }
        }
        &self.mixed
    }

    /// Agent `agent`'s episode ended: its next draw is independent of the last.
    pub fn restart(&mut self, agent: usize) {
        if let Some(f) = self.fresh.get_mut(agent) {
            *f = true;
        }
    }
}

/// Every agent's uniform draw that picks a plan (`ppo.plan_choice = "sampled"`): Φ(z_t) of an
/// AR(1) standard-normal z_t per agent, as [`ExplorationNoise`] correlates its draws, so that
/// every draw is uniform on [0, 1) and the runtime's choice has its softmax probability, while
/// a held draw keeps the choice until the scores move across it.
#[derive(Debug, Clone)]
pub struct ChoiceDraws {
    rho: f32,
    z: Vec<f32>,
    fresh: Vec<bool>,
    uniform: Vec<f32>,
}

impl ChoiceDraws {
    /// Draws for `agents` agents with decision-to-decision correlation `rho` ∈ [0, 1).
    pub fn new(agents: usize, rho: f32) -> Self {
        Self { rho, z: vec![0.0; agents], fresh: vec![true; agents], uniform: vec![0.0; agents] }
    }

    /// The next decision's draw for every agent (agent order), each in [0, 1).
    pub fn next<R: Rng>(&mut self, rng: &mut R) -> &[f32] {
        for ((z, fresh), u) in self.z.iter_mut().zip(&mut self.fresh).zip(&mut self.uniform) {
            let keep = if *fresh { 0.0 } else { self.rho };
            let eta: f32 = rng.sample(StandardNormal);
            *z = keep * *z + (1.0 - keep * keep).sqrt() * eta;
            *fresh = false;
            // Φ(z); the largest f32 below 1 where Φ rounds to 1.
            let phi = 0.5 * libm::erfc(-f64::from(*z) / core::f64::consts::SQRT_2);
            *u = (phi as f32).min(1.0 - f32::EPSILON / 2.0);
        }
        &self.uniform
    }

    /// Agent `agent`'s episode ended: its next draw is independent of the last.
    pub fn restart(&mut self, agent: usize) {
        if let Some(f) = self.fresh.get_mut(agent) {
            *f = true;
        }
    }
}

/// The Cholesky factor of the squared-exponential correlation over the knots, its rows
/// scaled to unit length so that every mixed draw is exactly standard normal (the jitter
/// that keeps the factorisation stable would otherwise add to the variance).
fn cholesky_unit(length: f32) -> [[f32; KNOTS]; KNOTS] {
    let mut c = [[0.0f64; KNOTS]; KNOTS];
    for (j, row) in c.iter_mut().enumerate() {
        for (k, v) in row.iter_mut().enumerate() {
            let d = j as f64 - k as f64;
            *v = (-d * d / (2.0 * (length as f64).powi(2))).exp() + if j == k { 1e-6 } else { 0.0 };
        }
    }
    let mut l = [[0.0f64; KNOTS]; KNOTS];
    for j in 0..KNOTS {
        for k in 0..=j {
            let dot: f64 = (0..k).map(|m| l[j][m] * l[k][m]).sum();
            l[j][k] = if j == k { (c[j][j] - dot).max(1e-12).sqrt() } else { (c[j][k] - dot) / l[k][k] };
        }
    }
    l.map(|row| {
        let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
        row.map(|v| (v / norm) as f32)
    })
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

    #[test]
    fn knot_correlated_noise_is_standard_normal_and_smooth() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let mut noise = ExplorationNoise::new(1, 0.0).with_knot_correlation(2.0);
        let n = 40_000;
        let draws: Vec<[f32; ACTION_DIM]> = (0..n).map(|_| noise.next(&mut rng)[0]).collect();
        let moment = |f: &dyn Fn(&[f32; ACTION_DIM]) -> f64| draws.iter().map(f).sum::<f64>() / n as f64;
        for dim in 0..ACTION_DIM {
            let var = moment(&|z| (z[dim] as f64).powi(2));
            assert!((var - 1.0).abs() < 0.04, "dimension {dim}: variance {var}");
        }
        for parity in 0..2 {
            for k in 0..KNOTS - 1 {
                let (a, b) = (2 * k + parity, 2 * (k + 1) + parity);
                let corr = moment(&|z| z[a] as f64 * z[b] as f64);
                let want = (-1.0f64 / 8.0).exp();
                assert!((corr - want).abs() < 0.03, "knots {k},{}: correlation {corr}, want {want}", k + 1);
            }
        }
        // Lateral offsets and speeds stay independent of each other.
        let cross = moment(&|z| z[0] as f64 * z[1] as f64);
        assert!(cross.abs() < 0.03, "lateral-speed correlation {cross}");
    }

    #[test]
    fn choice_draws_are_uniform_and_held() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut draws = ChoiceDraws::new(1, 0.97);
        let us: Vec<f32> = (0..60_000).map(|_| draws.next(&mut rng)[0]).collect();
        assert!(us.iter().all(|u| (0.0..1.0).contains(u)));
        // Uniform: each tenth of [0, 1) holds a tenth of the draws.
        for d in 0..10 {
            let share = us.iter().filter(|u| (**u * 10.0) as usize == d).count() as f64 / us.len() as f64;
            assert!((share - 0.1).abs() < 0.02, "decile {d}: {share}");
        }
        // Held: consecutive draws fall in the same half far more often than chance.
        let same = us.windows(2).filter(|w| (w[0] < 0.5) == (w[1] < 0.5)).count() as f64 / us.len() as f64;
        assert!(same > 0.9, "same half {same}");
        draws.restart(0);
        draws.restart(3); // out of range: ignored
    }

    #[test]
    fn knot_length_zero_is_the_independent_stream() {
        let (mut a, mut b) = (ChaCha8Rng::seed_from_u64(4), ChaCha8Rng::seed_from_u64(4));
        let mut plain = ExplorationNoise::new(3, 0.9);
        let mut zero = ExplorationNoise::new(3, 0.9).with_knot_correlation(0.0);
        for _ in 0..10 {
            assert_eq!(plain.next(&mut a), zero.next(&mut b));
        }
    }
}
