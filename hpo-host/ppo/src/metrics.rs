//! Per-update metrics: a CSV appended row by row (a killed run keeps what it measured) and
//! the learning curve as SVG.

use std::path::Path;

use plotters::prelude::*;

use crate::trainer::UpdateMetrics;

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
