//! The search space: named parameters with bounds and a scale, mapped to and from the unit cube
//! the surrogate works in.
//!
//! A [`SearchSpaceSpec`] is what a study file holds (the raw, unchecked stage); [`SearchSpaceSpec::check`]
//! turns it into a [`SearchSpace`], which the design, the surrogate and the engine accept.
//!
//! # Scales
//! Each parameter is first mapped by its [`Scale`] (identity, `log10`, `logit`), then the scaled
//! interval is mapped linearly onto `[0, 1]`. This is the paper's scaling: `logit` for the
//! discount factor, `log10` for the learning rate and the entropy coefficient.
//!
//! # Integers
//! An integer parameter `v ∈ {low, …, high}` owns the scaled interval `[s(v − ½), s(v + ½)]`,
//! and the unit interval covers `[s(low − ½), s(high + ½)]`. A unit coordinate is decoded by
//! rounding `s⁻¹` to the nearest integer, and [`SearchSpace::snap`] moves it to the coordinate of
//! that integer, `s(v)` mapped into the cube. So every integer gets an equal share of the cube
//! (for a linear scale), a Latin hypercube stratifies integers as well as floats, and the GP is
//! always given the coordinate of the value actually run, never the continuous proposal.

use serde::{Deserialize, Serialize};

/// How a parameter is transformed before it is mapped linearly onto the unit interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// No transform.
    Linear,
    /// `log10(v)`; needs `low > 0` (for integers, `low ≥ 1`).
    Log10,
    /// `ln(v / (1 − v))`; needs `0 < low < high < 1`; floats only.
    Logit,
}

impl Scale {
    /// The forward transform.
    pub fn forward(self, v: f64) -> f64 {
        match self {
            Scale::Linear => v,
            Scale::Log10 => v.log10(),
            Scale::Logit => (v / (1.0 - v)).ln(),
        }
    }

    /// The inverse transform.
    pub fn inverse(self, s: f64) -> f64 {
        match self {
            Scale::Linear => s,
            Scale::Log10 => 10f64.powf(s),
            Scale::Logit => 1.0 / (1.0 + (-s).exp()),
        }
    }
}

/// Whether a parameter takes real or integer values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParameterKind {
    /// Any real value in `[low, high]`.
    Float,
    /// Integer values `low, low + 1, …, high`.
    Int,
}

/// One parameter as written in a study file (unchecked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterSpec {
    /// Name, used in storage, environment variables and reports: `[A-Za-z_][A-Za-z0-9_]*`.
    pub name: String,
    /// `float` or `int`.
    #[serde(rename = "type")]
    pub kind: ParameterKind,
    /// Lower bound (inclusive).
    pub low: f64,
    /// Upper bound (inclusive).
    pub high: f64,
    /// Scale; default `linear`.
    #[serde(default = "default_scale")]
    pub scale: Scale,
}

fn default_scale() -> Scale {
    Scale::Linear
}

/// The search space as written in a study file: `[[space.parameter]]` tables (unchecked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchSpaceSpec {
    /// The parameters in order; this order is the order of the unit-cube coordinates.
    #[serde(rename = "parameter")]
    pub parameters: Vec<ParameterSpec>,
}

/// Why a [`SearchSpaceSpec`] was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpaceError {
    /// The space has no parameters.
    #[error("the search space has no parameters")]
    Empty,
    /// A name is empty or has characters other than ASCII letters, digits and `_`.
    #[error("parameter {index}: name {name:?} must match [A-Za-z_][A-Za-z0-9_]*")]
    BadName {
        /// Position in the list.
        index: usize,
        /// The name given.
        name: String,
    },
    /// Two parameters have the same name.
    #[error("parameter name {name:?} is used twice")]
    DuplicateName {
        /// The repeated name.
        name: String,
    },
    /// A bound is NaN or infinite.
    #[error("parameter {name:?}: bounds must be finite, got low = {low}, high = {high}")]
    NonFiniteBound {
        /// Parameter name.
        name: String,
        /// Lower bound given.
        low: f64,
        /// Upper bound given.
        high: f64,
    },
    /// `low` is not below `high`.
    #[error("parameter {name:?}: low ({low}) must be below high ({high})")]
    EmptyRange {
        /// Parameter name.
        name: String,
        /// Lower bound given.
        low: f64,
        /// Upper bound given.
        high: f64,
    },
    /// An integer parameter has a non-integer bound.
    #[error("integer parameter {name:?}: bounds must be whole numbers, got low = {low}, high = {high}")]
    FractionalIntBound {
        /// Parameter name.
        name: String,
        /// Lower bound given.
        low: f64,
        /// Upper bound given.
        high: f64,
    },
    /// The scale is undefined somewhere on the range (log of a non-positive value, logit outside (0, 1)).
    #[error("parameter {name:?}: scale {scale:?} is undefined on [{low}, {high}] ({why})")]
    ScaleDomain {
        /// Parameter name.
        name: String,
        /// The scale.
        scale: Scale,
        /// Lower bound given.
        low: f64,
        /// Upper bound given.
        high: f64,
        /// What the scale needs.
        why: &'static str,
    },
}

/// A checked parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// Name (validated).
    pub name: String,
    /// Float or integer.
    pub kind: ParameterKind,
    /// Lower bound.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
    /// Scale.
    pub scale: Scale,
    /// Scaled value mapped to unit coordinate 0.
    scaled_low: f64,
    /// Scaled value mapped to unit coordinate 1.
    scaled_high: f64,
}

impl Parameter {
    /// Decodes a unit coordinate into a parameter value (integers rounded; `u` is clamped to `[0, 1]`).
    pub fn from_unit(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        let v = self.scale.inverse(self.scaled_low + u * (self.scaled_high - self.scaled_low));
        match self.kind {
            ParameterKind::Float => v.clamp(self.low, self.high),
            ParameterKind::Int => v.round().clamp(self.low, self.high),
        }
    }

    /// Encodes a value of this parameter as a unit coordinate.
    pub fn to_unit(&self, v: f64) -> f64 {
        ((self.scale.forward(v) - self.scaled_low) / (self.scaled_high - self.scaled_low)).clamp(0.0, 1.0)
    }

    /// Whether `v` is an admissible value (finite, in range, whole for integers).
    pub fn admits(&self, v: f64) -> bool {
        v.is_finite() && v >= self.low && v <= self.high && (self.kind == ParameterKind::Float || v.fract() == 0.0)
    }
}

impl ParameterSpec {
    fn check(&self, index: usize) -> Result<Parameter, SpaceError> {
        let name_ok = !self.name.is_empty()
            && self.name.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !name_ok {
            return Err(SpaceError::BadName { index, name: self.name.clone() });
        }
        let (name, low, high) = (self.name.clone(), self.low, self.high);
        if !low.is_finite() || !high.is_finite() {
            return Err(SpaceError::NonFiniteBound { name, low, high });
        }
        if !(low < high) {
            return Err(SpaceError::EmptyRange { name, low, high });
        }
        let is_int = self.kind == ParameterKind::Int;
        if is_int && (low.fract() != 0.0 || high.fract() != 0.0) {
            return Err(SpaceError::FractionalIntBound { name, low, high });
        }
        // Integers own half a unit either side of their bounds.
        let (edge_low, edge_high) = if is_int { (low - 0.5, high + 0.5) } else { (low, high) };
        let scale = self.scale;
        match scale {
            Scale::Linear => {}
            Scale::Log10 => {
                if !(edge_low > 0.0) {
                    let why = if is_int { "log10 of an integer needs low >= 1" } else { "log10 needs low > 0" };
                    return Err(SpaceError::ScaleDomain { name, scale, low, high, why });
                }
            }
            Scale::Logit => {
                if is_int {
                    let why = "logit is for floats in (0, 1)";
                    return Err(SpaceError::ScaleDomain { name, scale, low, high, why });
                }
                if !(low > 0.0 && high < 1.0) {
                    let why = "logit needs 0 < low < high < 1";
                    return Err(SpaceError::ScaleDomain { name, scale, low, high, why });
                }
            }
        }
        Ok(Parameter {
            name,
            kind: self.kind,
            low,
            high,
            scale,
            scaled_low: scale.forward(edge_low),
            scaled_high: scale.forward(edge_high),
        })
    }
}

impl SearchSpaceSpec {
    /// The paper's six PPO hyperparameters (its Table 1) with the paper's scaling.
    pub fn paper() -> Self {
        let p = |name: &str, kind, low, high, scale| ParameterSpec { name: name.into(), kind, low, high, scale };
        use ParameterKind::{Float, Int};
        SearchSpaceSpec {
            parameters: vec![
                p("batch_size", Int, 512.0, 2560.0, Scale::Linear),
                p("time_horizon", Int, 64.0, 600.0, Scale::Linear),
                p("discount", Float, 0.90, 0.99, Scale::Logit),
                p("learning_rate", Float, 1e-5, 1e-3, Scale::Log10),
                p("num_epoch", Int, 3.0, 10.0, Scale::Linear),
                p("beta", Float, 1e-4, 1e-2, Scale::Log10),
            ],
        }
    }

    /// The unit box `[0, 1]^d` as floats named `x1…xd` (the synthetic functions' space).
    pub fn unit_box(d: usize) -> Self {
        SearchSpaceSpec {
            parameters: (1..=d)
                .map(|i| ParameterSpec {
                    name: format!("x{i}"),
                    kind: ParameterKind::Float,
                    low: 0.0,
                    high: 1.0,
                    scale: Scale::Linear,
                })
                .collect(),
        }
    }

    /// Validates every parameter and returns the checked space.
    pub fn check(&self) -> Result<SearchSpace, SpaceError> {
        if self.parameters.is_empty() {
            return Err(SpaceError::Empty);
        }
        let mut params = Vec::with_capacity(self.parameters.len());
        for (i, spec) in self.parameters.iter().enumerate() {
            if self.parameters[..i].iter().any(|p| p.name == spec.name) {
                return Err(SpaceError::DuplicateName { name: spec.name.clone() });
            }
            params.push(spec.check(i)?);
        }
        Ok(SearchSpace { params })
    }
}

/// Why a parameter assignment does not fit a space.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssignmentError {
    /// The number of values differs from the number of parameters.
    #[error("expected {expected} values, got {got}")]
    WrongLength {
        /// Parameters in the space.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A value is out of range, non-finite or fractional for an integer.
    #[error("parameter {name:?}: value {value} is not admissible")]
    Inadmissible {
        /// Parameter name.
        name: String,
        /// The value.
        value: f64,
    },
}

/// A checked search space (build it with [`SearchSpaceSpec::check`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchSpace {
    params: Vec<Parameter>,
}

impl SearchSpace {
    /// Number of parameters (the unit cube's dimension).
    pub fn dim(&self) -> usize {
        self.params.len()
    }

    /// The parameters in coordinate order.
    pub fn parameters(&self) -> &[Parameter] {
        &self.params
    }

    /// Decodes a unit-cube point into parameter values.
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        self.params.iter().zip(u).map(|(p, &x)| p.from_unit(x)).collect()
    }

    /// Encodes parameter values as a unit-cube point, checking each value.
    pub fn to_unit(&self, values: &[f64]) -> Result<Vec<f64>, AssignmentError> {
        if values.len() != self.params.len() {
            return Err(AssignmentError::WrongLength { expected: self.params.len(), got: values.len() });
        }
        self.params
            .iter()
            .zip(values)
            .map(|(p, &v)| {
                if p.admits(v) {
                    Ok(p.to_unit(v))
                } else {
                    Err(AssignmentError::Inadmissible { name: p.name.clone(), value: v })
                }
            })
            .collect()
    }

    /// Moves a unit point to the coordinates of the values it decodes to (integers rounded).
    pub fn snap(&self, u: &[f64]) -> Vec<f64> {
        self.params.iter().zip(u).map(|(p, &x)| p.to_unit(p.from_unit(x))).collect()
    }

    /// Whether every parameter is an integer (so the space is finite).
    pub fn is_discrete(&self) -> bool {
        self.params.iter().all(|p| p.kind == ParameterKind::Int)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_space_checks_and_round_trips() {
        let space = SearchSpaceSpec::paper().check().expect("paper space is valid");
        assert_eq!(space.dim(), 6);
        let values = [2029.0, 511.0, 0.97, 3e-4, 3.0, 0.01];
        let u = space.to_unit(&values).expect("admissible");
        let back = space.from_unit(&u);
        for (a, b) in values.iter().zip(&back) {
            assert!((a - b).abs() <= 1e-9 * a.abs(), "{a} vs {b}");
        }
    }

    #[test]
    fn integers_get_equal_shares_and_snap_to_their_value() {
        let spec =
            ParameterSpec { name: "e".into(), kind: ParameterKind::Int, low: 3.0, high: 10.0, scale: Scale::Linear };
        let p = spec.check(0).expect("valid");
        let mut counts = [0usize; 8];
        for i in 0..8000 {
            let u = (i as f64 + 0.5) / 8000.0;
            counts[(p.from_unit(u) - 3.0) as usize] += 1;
        }
        assert!(counts.iter().all(|&c| c == 1000), "{counts:?}");
        let space = SearchSpaceSpec { parameters: vec![spec] }.check().expect("valid");
        let snapped = space.snap(&[0.51]);
        assert_eq!(space.from_unit(&snapped), vec![7.0]);
        assert!((snapped[0] - 4.5 / 8.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_each_bad_spec_with_its_own_error() {
        let ok =
            ParameterSpec { name: "a".into(), kind: ParameterKind::Float, low: 0.1, high: 0.5, scale: Scale::Linear };
        let with = |f: &dyn Fn(&mut ParameterSpec)| {
            let mut p = ok.clone();
            f(&mut p);
            SearchSpaceSpec { parameters: vec![p] }.check()
        };
        assert!(matches!(SearchSpaceSpec { parameters: vec![] }.check(), Err(SpaceError::Empty)));
        assert!(matches!(with(&|p| p.name = "1x".into()), Err(SpaceError::BadName { .. })));
        assert!(matches!(with(&|p| p.low = f64::NAN), Err(SpaceError::NonFiniteBound { .. })));
        assert!(matches!(with(&|p| p.high = 0.1), Err(SpaceError::EmptyRange { .. })));
        assert!(matches!(
            with(&|p| {
                p.kind = ParameterKind::Int;
                p.high = 2.5
            }),
            Err(SpaceError::FractionalIntBound { .. })
        ));
        assert!(matches!(
            with(&|p| {
                p.scale = Scale::Log10;
                p.low = 0.0
            }),
            Err(SpaceError::ScaleDomain { .. })
        ));
        assert!(matches!(
            with(&|p| {
                p.scale = Scale::Logit;
                p.high = 1.0
            }),
            Err(SpaceError::ScaleDomain { .. })
        ));
        let dup = SearchSpaceSpec { parameters: vec![ok.clone(), ok.clone()] }.check();
        assert!(matches!(dup, Err(SpaceError::DuplicateName { .. })));
    }
}
