//! The crate's error types.

use thiserror::Error;

/// Which rule a configuration value breaks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// The value is NaN or infinite.
    NotFinite,
    /// The value must be greater than zero.
    NotPositive,
    /// The value must not be negative.
    Negative,
    /// The value must lie in [`lo`, `hi`].
    OutOfRange {
        /// Lowest allowed value.
        lo: f64,
        /// Highest allowed value.
        hi: f64,
    },
    /// The value must be a whole multiple of another key.
    NotMultipleOf {
        /// The other key.
        of: &'static str,
    },
    /// The lane count must be odd (the middle lane carries the reference line) and at most 7.
    NotOddLaneCount,
}

impl core::fmt::Display for Rule {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Rule::NotFinite => write!(f, "must be finite"),
            Rule::NotPositive => write!(f, "must be > 0"),
            Rule::Negative => write!(f, "must be ≥ 0"),
            Rule::OutOfRange { lo, hi } => write!(f, "must lie in [{lo}, {hi}]"),
            Rule::NotMultipleOf { of } => write!(f, "must be a whole multiple of `{of}`"),
            Rule::NotOddLaneCount => write!(f, "must be an odd lane count of at most 7"),
        }
    }
}

/// A configuration value that cannot be simulated.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error("config key `{key}` = {value}: {rule}")]
pub struct ConfigError {
    /// The dotted key, e.g. `controller.max_jerk`.
    pub key: &'static str,
    /// The offending value.
    pub value: f64,
    /// The rule it breaks.
    pub rule: Rule,
}

/// Why the simulator refused a call.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum SimError {
    /// The configuration failed [`crate::SimConfig::validate`].
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// `step` got a different number of commands than there are agents.
    #[error("step got {got} commands for {agents} agents")]
    CommandCount {
        /// Commands passed.
        got: usize,
        /// Agents in the environment.
        agents: usize,
    },
}
