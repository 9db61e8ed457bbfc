//! Seeded randomness: SplitMix64 streams derived from (seed, purpose, agent, step).
//!
//! Every random draw in the simulator comes from a [`SplitMix`] built by [`stream`], so a
//! run is reproducible from its seed alone and one stage's draws never shift another's.

/// SplitMix64: a tiny integer PRNG whose stream is the same on every target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix(u64);

impl SplitMix {
    /// A generator starting from `state`.
    pub const fn new(state: u64) -> Self {
        Self(state)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.0)
    }

    /// Uniform in [0, 1) with 24 random bits (exactly representable in f32).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [`lo`, `hi`).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in [0, `n`) (0 when `n` is 0).
    pub fn below(&mut self, n: u32) -> u32 {
        if n == 0 { 0 } else { (((self.next_u64() >> 32) * n as u64) >> 32) as u32 }
    }

    /// Uniform in [−1, 1).
    pub fn signed_unit(&mut self) -> f32 {
        2.0 * self.unit() - 1.0
    }

    /// Standard normal (Box–Muller on two draws; the same on every target).
    pub fn normal(&mut self) -> f32 {
        let u1 = (self.unit() as f64 + 0.5 / (1u64 << 24) as f64).min(1.0);
        let u2 = self.unit() as f64;
        ((-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()) as f32
    }
}

/// SplitMix64's finaliser: a bijective 64-bit mix.
pub const fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What a stream of draws is for; part of its seed, so stages never share draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Agent start poses.
    Start = 1,
    /// Obstacle kinds, lanes, positions and speeds.
    Spawn = 2,
    /// Perception noise of one frame.
    Noise = 3,
    /// Actions of the uniform-random driver.
    RandomDriver = 4,
    /// Errors of the front camera's lane model.
    LaneModel = 5,
}

/// The generator for (`seed`, `purpose`, `agent`, `step`).
pub fn stream(seed: u64, purpose: Purpose, agent: u32, step: u64) -> SplitMix {
    let a = mix(seed ^ mix(purpose as u64));
    let b = mix(a ^ (agent as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93));
    SplitMix::new(mix(b ^ step.wrapping_mul(0xA076_1D64_78BD_642F)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_every_coordinate_and_repeat_exactly() {
        let base = stream(7, Purpose::Noise, 1, 2).next_u64();
        assert_eq!(base, stream(7, Purpose::Noise, 1, 2).next_u64());
        assert_ne!(base, stream(8, Purpose::Noise, 1, 2).next_u64());
        assert_ne!(base, stream(7, Purpose::Spawn, 1, 2).next_u64());
        assert_ne!(base, stream(7, Purpose::Noise, 2, 2).next_u64());
        assert_ne!(base, stream(7, Purpose::Noise, 1, 3).next_u64());
    }

    #[test]
    fn unit_draws_stay_in_range_and_fill_it() {
        let mut rng = SplitMix::new(3);
        let draws: Vec<f32> = (0..10_000).map(|_| rng.unit()).collect();
        assert!(draws.iter().all(|u| (0.0..1.0).contains(u)));
        let mean = draws.iter().sum::<f32>() / draws.len() as f32;
        assert!((mean - 0.5).abs() < 0.02, "mean {mean}");
        assert!((0..1000).all(|_| rng.below(3) < 3));
    }
}
