//! Linear decay over the run (ML-Agents `linear` schedules): learning rate → ~0,
//! β → 1e-5, ε 0.2 → 0.1.

/// A value decaying linearly from `start` to `end` over `steps`, then holding `end`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearSchedule {
    /// Value at step 0.
    pub start: f64,
    /// Value from `steps` on.
    pub end: f64,
    /// Length of the decay.
    pub steps: u64,
}

impl LinearSchedule {
    /// The value at `step`.
    pub fn at(&self, step: u64) -> f64 {
        if self.steps == 0 || step >= self.steps {
            return self.end;
        }
        let frac = step as f64 / self.steps as f64;
        self.start + (self.end - self.start) * frac
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decays_linearly_then_holds() {
        let s = LinearSchedule { start: 0.2, end: 0.1, steps: 100 };
        assert_eq!(s.at(0), 0.2);
        assert!((s.at(50) - 0.15).abs() < 1e-12);
        assert_eq!(s.at(100), 0.1);
        assert_eq!(s.at(1000), 0.1);
    }
}
