//! Per-update metrics: a CSV appended row by row (a killed run keeps what it measured) and
//! the learning curve as SVG.

use std::path::Path;

use plotters::prelude::*;

/// One row of the per-update metrics.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)] // each field is the metric its name says; units in the CSV header
pub struct UpdateMetrics {
    pub update: usize,
    pub env_steps: u64,
    pub episodes: usize,
    pub mean_return: f32,
    pub std_return: f32,
    pub max_return: f32,
    pub mean_length: f32,
    pub policy_loss: f32,
    pub value_loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clip_fraction: f32,
    pub learning_rate: f64,
    pub beta: f64,
    pub epsilon: f64,
    pub reject_rate: f32,
    pub intervention_rate: f32,
    pub steps_per_second: f32,
    /// The imitation term (before its weight) averaged over the update's minibatches; 0 when
    /// imitation is off.
    #[serde(default)]
    pub imitation_loss: f32,
    /// The imitation term's weight in this update.
    #[serde(default)]
    pub imitation_weight: f32,
    /// The objective after this update: the mean return of the most recent
    /// `ppo.objective_episodes` episodes ([`recent_return`]); NaN in rows written before it was.
    #[serde(default = "not_measured")]
    pub objective: f32,
    /// Explained variance of the critic's values (when acting) for the update's λ-returns.
    #[serde(default = "not_measured")]
    pub explained_variance: f32,
    /// Mean distance along the track of the update's ended episodes, m.
    #[serde(default = "not_measured")]
    pub mean_distance: f32,
    /// Mean full laps of the update's ended episodes.
    #[serde(default = "not_measured")]
    pub mean_laps: f32,
    /// Share of the update's ended episodes that ended in a collision.
    #[serde(default = "not_measured")]
    pub collision_rate: f32,
    /// Share of the update's ended episodes that ended off the road.
    #[serde(default = "not_measured")]
    pub off_road_rate: f32,
    /// Mean and standard deviation of the value targets the critic is normalised by (0 and 1
    /// without `ppo.value_normalization`).
    #[serde(default)]
    pub value_mean: f32,
    /// See `value_mean`.
    #[serde(default)]
    pub value_std: f32,
}

fn not_measured() -> f32 {
    f32::NAN
}

/// The mean return of the most recent episodes in `metrics`: those of the latest updates, back
/// until at least `episodes` are pooled (all of them when fewer ended). NaN when none ended.
///
/// Pooled from each update's mean and episode count, so a resumed run, whose checkpoint holds
/// the metrics, continues the same objective.
pub fn recent_return(metrics: &[UpdateMetrics], episodes: usize) -> f32 {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for m in metrics.iter().rev() {
        if count >= episodes {
            break;
        }
        if m.episodes > 0 && m.mean_return.is_finite() {
            sum += f64::from(m.mean_return) * m.episodes as f64;
            count += m.episodes;
        }
    }
    if count == 0 { f32::NAN } else { (sum / count as f64) as f32 }
}

/// Why metrics could not be written.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// Writing the CSV failed.
    #[error("metrics CSV {path}: {source}")]
    Csv {
        /// The file.
        path: String,
        /// The cause.
        source: csv::Error,
    },
    /// Drawing the SVG failed.
    #[error("learning curve {path}: {reason}")]
    Plot {
        /// The file.
        path: String,
        /// The cause, as plotters reports it.
        reason: String,
    },
}

/// A CSV of [`UpdateMetrics`], one row per update, flushed after each row.
pub struct MetricsLog {
    writer: csv::Writer<std::fs::File>,
    path: String,
}

impl MetricsLog {
    /// Creates (truncates) the CSV at `path`.
    pub fn create(path: &Path) -> Result<Self, MetricsError> {
        let p = path.display().to_string();
        let writer = csv::Writer::from_path(path).map_err(|source| MetricsError::Csv { path: p.clone(), source })?;
        Ok(Self { writer, path: p })
    }

    /// Appends one row.
    pub fn append(&mut self, m: &UpdateMetrics) -> Result<(), MetricsError> {
        let err = |source| MetricsError::Csv { path: self.path.clone(), source };
        self.writer.serialize(m).map_err(err)?;
        self.writer.flush().map_err(|e| MetricsError::Csv { path: self.path.clone(), source: e.into() })
    }
}

/// Draws mean episode return (± std) against environment steps, and the objective (the mean
/// return of the most recent episodes, which picks `best.policy`).
pub fn learning_curve_svg(metrics: &[UpdateMetrics], title: &str, path: &Path) -> Result<(), MetricsError> {
    let perr = |e: String| MetricsError::Plot { path: path.display().to_string(), reason: e };
    let pts: Vec<(f64, f64, f64)> = metrics
        .iter()
        .filter(|m| m.mean_return.is_finite())
        .map(|m| (m.env_steps as f64, m.mean_return as f64, m.std_return as f64))
        .collect();
    let x_max = pts.iter().map(|p| p.0).fold(1.0, f64::max);
    let (lo, hi) = pts.iter().fold((0.0f64, 1.0f64), |(lo, hi), p| (lo.min(p.1 - p.2), hi.max(p.1 + p.2)));
    let root = SVGBackend::new(path, (800, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| perr(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, lo..hi)
        .map_err(|e| perr(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("mean episode return")
        .draw()
        .map_err(|e| perr(e.to_string()))?;
    let band: Vec<(f64, f64)> =
        pts.iter().map(|p| (p.0, p.1 + p.2)).chain(pts.iter().rev().map(|p| (p.0, p.1 - p.2))).collect();
    chart.draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.15)))).map_err(|e| perr(e.to_string()))?;
    chart
        .draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), BLUE.stroke_width(2)))
        .map_err(|e| perr(e.to_string()))?
        .label("mean return of the update's episodes (± std)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLUE.stroke_width(2)));
    let objective: Vec<(f64, f64)> =
        metrics.iter().filter(|m| m.objective.is_finite()).map(|m| (m.env_steps as f64, m.objective as f64)).collect();
    if !objective.is_empty() {
        chart
            .draw_series(LineSeries::new(objective, RED.stroke_width(2)))
            .map_err(|e| perr(e.to_string()))?
            .label("objective: mean return of the latest episodes")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], RED.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| perr(e.to_string()))?;
    root.present().map_err(|e| perr(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of (mean return, episodes), one per update.
    fn rows(updates: &[(f32, usize)]) -> Vec<UpdateMetrics> {
        updates
            .iter()
            .enumerate()
            .map(|(update, &(mean_return, episodes))| UpdateMetrics {
                update,
                mean_return,
                episodes,
                ..Default::default()
            })
            .collect()
    }

    #[test]
    fn the_objective_pools_the_latest_updates_episodes() {
        let m = rows(&[(10.0, 2), (100.0, 1), (f32::NAN, 0), (40.0, 4)]);
        // One episode: the last update's mean, as the paper's per-update objective.
        assert_eq!(recent_return(&m, 1), 40.0);
        // Five: back over the update with no episode to the one of 100: (4·40 + 100) / 5.
        assert_eq!(recent_return(&m, 5), 52.0);
        // More than ended: all of them, (2·10 + 100 + 4·40) / 7.
        assert_eq!(recent_return(&m, 50), 40.0);
        // A fluke update of 6 episodes moves the objective by about a quarter of its excess.
        let fluke = rows(&[(100.0, 10), (100.0, 10), (190.0, 6), (105.0, 10)]);
        let pooled = recent_return(&fluke, 25);
        assert!((pooled - (1050.0 + 1140.0 + 1000.0) / 26.0).abs() < 1e-4, "{pooled}");
        assert!(pooled < 123.0);
        assert!(recent_return(&rows(&[(f32::NAN, 0)]), 50).is_nan());
        assert!(recent_return(&[], 50).is_nan());
    }
}
