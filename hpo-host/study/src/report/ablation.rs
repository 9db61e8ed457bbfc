//! Leave-one-input-out ablation: how much of the explained variance each input carries.
//!
//! For the linear model, the loss is `R²(all inputs) − R²(all but input j)` (in-sample R² of
//! the least-squares fit; it equals input `j`'s type III sum of squares over the total). For
//! the Gaussian process it is `LOO R²(all) − LOO R²(all but j)`, each GP refitted with its own
//! hyperparameters on the remaining inputs (the GP's in-sample R² is near 1 by construction,
//! so its closed-form leave-one-out R² is the honest measure).

use super::anova::{AnovaError, ols_r_squared};
use crate::gp::{GaussianProcess, GpConfig};

/// One input's ablation.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AblationRow {
    /// The input removed.
    pub input: String,
    /// Linear model: R² lost when the input is removed.
    pub linear_r2_loss: f64,
    /// GP: LOO R² lost when the input is removed (`None` if a fit failed).
    pub gp_loo_r2_loss: Option<f64>,
}

/// The ablation of every input.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Ablation {
    /// Observations used.
    pub observations: usize,
    /// R² of the linear model on all inputs.
    pub linear_r2: f64,
    /// LOO R² of the GP on all inputs (`None` if the fit failed).
    pub gp_loo_r2: Option<f64>,
    /// One row per input, in input order.
    pub rows: Vec<AblationRow>,
}

impl Ablation {
    /// Input indices by decreasing linear-model loss.
    pub fn linear_ranking(&self) -> Vec<usize> {
        rank(self.rows.iter().map(|r| r.linear_r2_loss).collect())
    }

    /// Input indices by decreasing GP loss (failed fits last).
    pub fn gp_ranking(&self) -> Vec<usize> {
        rank(self.rows.iter().map(|r| r.gp_loo_r2_loss.unwrap_or(f64::NEG_INFINITY)).collect())
    }
}

fn rank(v: Vec<f64>) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[b].total_cmp(&v[a]).then(a.cmp(&b)));
    idx
}

fn gp_loo(x: &[Vec<f64>], y: &[f64], config: &GpConfig) -> Option<f64> {
    match GaussianProcess::fit(x, y, config, None) {
        Ok(gp) => Some(gp.loo_r2()),
        Err(e) => {
            log::warn!("ablation GP fit on {} inputs failed: {e}", x.first().map_or(0, |r| r.len()));
            None
        }
    }
}

/// Ablates every input of `rows` (observation-major, inputs on the unit cube) for response `y`.
/// `gp` = `None` skips the GP part (its six refits cost seconds at hundreds of points).
pub fn ablation(names: &[String], rows: &[Vec<f64>], y: &[f64], gp: Option<&GpConfig>) -> Result<Ablation, AnovaError> {
    let p = names.len();
    let columns: Vec<Vec<f64>> = (0..p).map(|j| rows.iter().map(|r| r[j]).collect()).collect();
    let linear_r2 = ols_r_squared(&columns, y, names)?;
    let gp_full = gp.and_then(|c| gp_loo(rows, y, c));
    let mut out = Vec::with_capacity(p);
    for j in 0..p {
        let keep: Vec<usize> = (0..p).filter(|&k| k != j).collect();
        let cols: Vec<Vec<f64>> = keep.iter().map(|&k| columns[k].clone()).collect();
        let kept_names: Vec<String> = keep.iter().map(|&k| names[k].clone()).collect();
        let reduced = ols_r_squared(&cols, y, &kept_names)?;
        let gp_loss = match (gp, gp_full) {
            (Some(c), Some(full)) if !keep.is_empty() => {
                let x: Vec<Vec<f64>> = rows.iter().map(|r| keep.iter().map(|&k| r[k]).collect()).collect();
                gp_loo(&x, y, c).map(|r| full - r)
            }
            _ => None,
        };
        out.push(AblationRow { input: names[j].clone(), linear_r2_loss: linear_r2 - reduced, gp_loo_r2_loss: gp_loss });
    }
    Ok(Ablation { observations: y.len(), linear_r2, gp_loo_r2: gp_full, rows: out })
}
