//! Generalised advantage estimation over one trajectory segment (ML-Agents semantics).
//!
//! Experience is cut into segments at `time_horizon` steps or at the end of an episode. The
//! value after the segment's last step bootstraps the tail: V(next observation) when the
//! segment was cut by the horizon or the episode timed out (truncated), and 0 when the
//! episode terminated (collision, off-road, stall).

/// How a segment ended, which decides its bootstrap value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SegmentEnd {
    /// Cut at the time horizon: bootstrap with V of the next observation.
    HorizonCut(f32),
    /// The episode hit its step limit: bootstrap with V of the final observation.
    TimeOut(f32),
    /// The episode ended in a terminal state: nothing follows.
    Terminal,
}

impl SegmentEnd {
    /// The value that follows the last step.
    pub fn bootstrap(self) -> f32 {
        match self {
            SegmentEnd::HorizonCut(v) | SegmentEnd::TimeOut(v) => v,
            SegmentEnd::Terminal => 0.0,
        }
    }
}

/// Advantages and value targets of one segment.
///
/// δ_t = r_t + γ·V_{t+1} − V_t with V_T = bootstrap, A_t = δ_t + γλ·A_{t+1}, and the value
/// target R_t = A_t + V_t (λ-return).
pub fn gae(rewards: &[f32], values: &[f32], end: SegmentEnd, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    debug_assert_eq!(rewards.len(), values.len());
    let n = rewards.len().min(values.len());
    let mut adv = vec![0.0f32; n];
    let mut next_value = end.bootstrap();
    let mut running = 0.0f32;
    for t in (0..n).rev() {
        let delta = rewards[t] + gamma * next_value - values[t];
        running = delta + gamma * lambda * running;
        adv[t] = running;
        next_value = values[t];
    }
    let returns = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn terminal_segment_does_not_bootstrap() {
        // γ = 0.9, λ = 0.5; V = [1, 2], r = [1, 1], terminal.
        // δ1 = 1 + 0 − 2 = −1;  δ0 = 1 + 0.9·2 − 1 = 1.8;  A1 = −1;  A0 = 1.8 + 0.45·(−1) = 1.35
        let (a, r) = gae(&[1.0, 1.0], &[1.0, 2.0], SegmentEnd::Terminal, 0.9, 0.5);
        close(&a, &[1.35, -1.0]);
        close(&r, &[2.35, 1.0]);
    }

    #[test]
    fn time_out_bootstraps_with_the_final_value() {
        // Same, but V(final) = 3: δ1 = 1 + 2.7 − 2 = 1.7;  A0 = 1.8 + 0.45·1.7 = 2.565
        let (a, _) = gae(&[1.0, 1.0], &[1.0, 2.0], SegmentEnd::TimeOut(3.0), 0.9, 0.5);
        close(&a, &[2.565, 1.7]);
    }

    #[test]
    fn horizon_cut_bootstraps_like_a_time_out() {
        let (a, _) = gae(&[1.0, 1.0], &[1.0, 2.0], SegmentEnd::HorizonCut(3.0), 0.9, 0.5);
        let (b, _) = gae(&[1.0, 1.0], &[1.0, 2.0], SegmentEnd::TimeOut(3.0), 0.9, 0.5);
        close(&a, &b);
    }

    #[test]
    fn lambda_one_gives_discounted_returns() {
        // λ = 1: R_t is the discounted return with bootstrap.
        let (_, r) = gae(&[1.0, 2.0, 3.0], &[0.5, -0.5, 7.0], SegmentEnd::TimeOut(10.0), 0.5, 1.0);
        close(&r, &[1.0 + 0.5 * 2.0 + 0.25 * 3.0 + 0.125 * 10.0, 2.0 + 0.5 * 3.0 + 0.25 * 10.0, 3.0 + 0.5 * 10.0]);
    }
}
