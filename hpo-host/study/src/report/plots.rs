//! The report's plots, each drawn by plotters into an SVG string (no system fonts, no files):
//! optimisation history, reward convergence, % of total SS, ablation and trial durations.
//! Initial-design trials are drawn in blue, EGO trials in orange, throughout.

use crate::storage::Phase;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Colour of the initial-design phase.
pub const INITIAL: RGBColor = RGBColor(31, 119, 180);
/// Colour of the EGO phase.
pub const EGO: RGBColor = RGBColor(230, 120, 20);
const GREY: RGBColor = RGBColor(150, 150, 150);

/// The colour of a phase.
pub fn phase_colour(phase: Phase) -> RGBColor {
    match phase {
        Phase::Initial => INITIAL,
        Phase::Ego => EGO,
    }
}

/// The phase's name as the report writes it.
pub fn phase_label(phase: Phase) -> &'static str {
    match phase {
        Phase::Initial => "initial design",
        Phase::Ego => "EGO",
    }
}

/// Why a plot could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("plot {plot}: {reason}")]
pub struct PlotError {
    /// Which plot.
    pub plot: &'static str,
    /// plotters' message.
    pub reason: String,
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn draw(
    plot: &'static str,
    size: (u32, u32),
    f: impl FnOnce(&Area<'_>) -> Result<(), Box<dyn std::error::Error>>,
) -> Result<String, PlotError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        let res = root
            .fill(&WHITE)
            .map_err(|e| e.to_string())
            .and_then(|_| f(&root).map_err(|e| e.to_string()))
            .and_then(|_| root.present().map_err(|e| e.to_string()));
        res.map_err(|reason| PlotError { plot, reason })?;
    }
    Ok(out)
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 { 0.06 * span } else { 0.5 * lo.abs().max(1.0) };
    (lo - pad, hi + pad)
}

fn empty_note(area: &Area<'_>, caption: &str, note: &str) -> Result<(), Box<dyn std::error::Error>> {
    area.draw(&Text::new(caption.to_string(), (20, 20), ("sans-serif", 20).into_font()))?;
    area.draw(&Text::new(note.to_string(), (20, 60), ("sans-serif", 16).into_font().color(&GREY)))?;
    area.draw(&Rectangle::new([(10, 40), (880, 80)], GREY.stroke_width(1)))?;
    Ok(())
}

/// A placeholder plot: its caption and why there is nothing to draw yet.
pub fn note_svg(plot: &'static str, caption: &str, note: &str) -> Result<String, PlotError> {
    draw(plot, (900, 200), |root| empty_note(root, caption, note))
}

/// One finished trial on the history plot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryPoint {
    /// Trial number.
    pub number: u64,
    /// Phase.
    pub phase: Phase,
    /// Objective value.
    pub value: f64,
    /// Best value up to and including this trial (study direction).
    pub best_so_far: f64,
}

/// The colour of pruned trials (greyed).
pub const PRUNED: RGBColor = RGBColor(150, 150, 150);

/// Each trial's objective (by phase) and the best so far, against the trial number; pruned
/// trials (`pruned`, at the value they reached) as grey rings.
pub fn history_svg(points: &[HistoryPoint], pruned: &[HistoryPoint], objective: &str) -> Result<String, PlotError> {
    draw("history", (900, 460), |root| {
        if points.is_empty() && pruned.is_empty() {
            return empty_note(root, "Optimisation history", "no finished trials yet");
        }
        let x_max = points.iter().chain(pruned).map(|p| p.number).max().unwrap_or(1) as f64 + 0.5;
        let (lo, hi) = points
            .iter()
            .chain(pruned)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.value), h.max(p.value)));
        let (lo, hi) = padded(lo, hi);
        let mut chart = ChartBuilder::on(root)
            .caption("Optimisation history", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.5..x_max, lo..hi)?;
        chart.configure_mesh().x_desc("trial").y_desc(objective).draw()?;
        if !pruned.is_empty() {
            chart
                .draw_series(pruned.iter().map(|p| Circle::new((p.number as f64, p.value), 4, PRUNED.stroke_width(1))))?
                .label("pruned (value reached)")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, PRUNED.stroke_width(1)));
        }
        for phase in [Phase::Initial, Phase::Ego] {
            let c = phase_colour(phase);
            let pts: Vec<&HistoryPoint> = points.iter().filter(|p| p.phase == phase).collect();
            if pts.is_empty() {
                continue;
            }
            chart
                .draw_series(pts.iter().map(|p| Circle::new((p.number as f64, p.value), 4, c.filled())))?
                .label(phase_label(phase))
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
        }
        let mut step: Vec<(f64, f64)> = Vec::with_capacity(2 * points.len());
        for (k, p) in points.iter().enumerate() {
            if k > 0 {
                step.push((p.number as f64, points[k - 1].best_so_far));
            }
            step.push((p.number as f64, p.best_so_far));
        }
        chart
            .draw_series(LineSeries::new(step, BLACK.stroke_width(2)))?
            .label("best so far")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
        Ok(())
    })
}

/// Mean ± std of the learning curves of one phase at one update.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ConvergencePoint {
    /// Update (1-based).
    pub update: usize,
    /// Trials whose curve reaches this update.
    pub trials: usize,
    /// Mean across those trials.
    pub mean: f64,
    /// Sample standard deviation across them (0 for one trial).
    pub std: f64,
}

/// Mean ± std of the learning curves per update, one band and line per phase; each pruned
/// trial's curve (`pruned`) as a thin grey line cut where it stopped.
pub fn convergence_svg(series: &[(Phase, Vec<ConvergencePoint>)], pruned: &[Vec<f64>]) -> Result<String, PlotError> {
    draw("convergence", (900, 460), |root| {
        let all: Vec<&ConvergencePoint> = series.iter().flat_map(|(_, s)| s.iter()).collect();
        if all.is_empty() {
            return empty_note(root, "Reward convergence", "no learning curves yet");
        }
        let x_max = all.iter().map(|p| p.update).max().unwrap_or(1) as f64;
        let (lo, hi) = all
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| (l.min(p.mean - p.std), h.max(p.mean + p.std)));
        let (lo, hi) =
            pruned.iter().flatten().filter(|v| v.is_finite()).fold((lo, hi), |(l, h), &v| (l.min(v), h.max(v)));
        let (lo, hi) = padded(lo, hi);
        let single = x_max <= 1.0;
        let (x0, x1) = if single { (0.5, 1.5) } else { (1.0, x_max) };
        let mut chart = ChartBuilder::on(root)
            .caption("Reward convergence (mean ± std across trials)", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, lo..hi)?;
        chart.configure_mesh().x_desc("update").y_desc("mean episode return").draw()?;
        for (k, c) in pruned.iter().enumerate() {
            let line = c.iter().enumerate().filter(|(_, v)| v.is_finite()).map(|(u, &v)| ((u + 1) as f64, v));
            let s = chart.draw_series(LineSeries::new(line, PRUNED.mix(0.7).stroke_width(1)))?;
            if k == 0 {
                s.label(format!("pruned, cut where stopped (n = {})", pruned.len()))
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PRUNED.stroke_width(1)));
            }
        }
        for (k, (phase, pts)) in series.iter().enumerate() {
            if pts.is_empty() {
                continue;
            }
            let c = phase_colour(*phase);
            if single || pts.len() == 1 {
                // One update: a point with a ±std bar, the phases side by side.
                let dx = if single { 0.1 * (k as f64 - 0.5) } else { 0.0 };
                let p = pts[0];
                let x = p.update as f64 + dx;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x, p.mean - p.std), (x, p.mean + p.std)],
                    c.stroke_width(2),
                )))?;
                chart
                    .draw_series(std::iter::once(Circle::new((x, p.mean), 5, c.filled())))?
                    .label(format!("{} (n = {})", phase_label(*phase), p.trials))
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
                continue;
            }
            let band: Vec<(f64, f64)> = pts
                .iter()
                .map(|p| (p.update as f64, p.mean + p.std))
                .chain(pts.iter().rev().map(|p| (p.update as f64, p.mean - p.std)))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.18))))?;
            let n = pts.first().map_or(0, |p| p.trials);
            chart
                .draw_series(LineSeries::new(pts.iter().map(|p| (p.update as f64, p.mean)), c.stroke_width(2)))?
                .label(format!("{} (n = {n})", phase_label(*phase)))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
        Ok(())
    })
}

/// Vertical bars with names under them, values printed on top; `colours[k]` per bar.
fn bars(
    area: &Area<'_>,
    caption: &str,
    y_desc: &str,
    names: &[String],
    values: &[f64],
    colours: &[RGBColor],
    unit: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let k = names.len().max(1);
    let hi = values.iter().copied().filter(|v| v.is_finite()).fold(0.0f64, f64::max);
    let lo = values.iter().copied().filter(|v| v.is_finite()).fold(0.0f64, f64::min);
    let span = (hi - lo).max(1e-12);
    let (lo, hi) = (if lo < 0.0 { lo - 0.08 * span } else { 0.0 }, hi + 0.12 * span);
    let labels = names.to_vec();
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(60)
        .build_cartesian_2d((0..k as i32).into_segmented(), lo..hi)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(k)
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => labels.get(*i as usize).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .y_desc(y_desc)
        .draw()?;
    chart.draw_series(values.iter().enumerate().map(|(i, &v)| {
        let c = colours.get(i).copied().unwrap_or(INITIAL);
        let v = if v.is_finite() { v } else { 0.0 };
        let mut r =
            Rectangle::new([(SegmentValue::Exact(i as i32), 0.0), (SegmentValue::Exact(i as i32 + 1), v)], c.filled());
        r.set_margin(0, 0, 12, 12);
        r
    }))?;
    chart.draw_series(values.iter().enumerate().filter(|(_, v)| v.is_finite()).map(|(i, &v)| {
        let style = ("sans-serif", 13).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Bottom));
        Text::new(format!("{v:.1}{unit}"), (SegmentValue::CenterOf(i as i32), v.max(0.0) + 0.01 * span), style)
    }))?;
    Ok(())
}

/// Each input's % of the total sum of squares (sequential ANOVA), and the residual's.
pub fn percent_ss_svg(names: &[String], percent: &[f64], residual_percent: f64) -> Result<String, PlotError> {
    draw("percent_ss", (900, 420), |root| {
        let mut n = names.to_vec();
        n.push("Residuals".into());
        let mut v = percent.to_vec();
        v.push(residual_percent);
        let mut colours = vec![INITIAL; names.len()];
        colours.push(GREY);
        bars(root, "Share of the total sum of squares (ANOVA, sequential)", "% of total SS", &n, &v, &colours, " %")?;
        Ok(())
    })
}

/// R² lost per removed input: the linear model (left) and the GP's LOO R² (right), in points of %.
pub fn ablation_svg(names: &[String], linear: &[f64], gp: &[Option<f64>]) -> Result<String, PlotError> {
    draw("ablation", (900, 420), |root| {
        let (left, right) = root.split_horizontally(450);
        let lin: Vec<f64> = linear.iter().map(|v| 100.0 * v).collect();
        bars(&left, "Linear model: R² lost", "R² lost (% points)", names, &lin, &vec![INITIAL; names.len()], "")?;
        if gp.iter().all(|v| v.is_none()) {
            return empty_note(&right, "GP: LOO R² lost", "GP fits not available");
        }
        let g: Vec<f64> = gp.iter().map(|v| v.map_or(f64::NAN, |x| 100.0 * x)).collect();
        bars(&right, "GP: LOO R² lost", "LOO R² lost (% points)", names, &g, &vec![EGO; names.len()], "")?;
        Ok(())
    })
}

/// One trial's wall time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DurationBar {
    /// Trial number.
    pub number: u64,
    /// Phase.
    pub phase: Phase,
    /// Seconds from start to finish.
    pub seconds: f64,
}

/// Every finished trial's wall time, coloured by phase.
pub fn durations_svg(bars: &[DurationBar]) -> Result<String, PlotError> {
    draw("durations", (900, 380), |root| {
        if bars.is_empty() {
            return empty_note(root, "Trial durations", "no timed trials yet");
        }
        let x_max = bars.iter().map(|b| b.number).max().unwrap_or(1) as f64 + 0.5;
        let hi = bars.iter().map(|b| b.seconds).fold(0.0f64, f64::max);
        let hi = if hi > 0.0 { hi * 1.08 } else { 1.0 };
        let mut chart = ChartBuilder::on(root)
            .caption("Trial durations", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.5..x_max, 0.0..hi)?;
        chart.configure_mesh().disable_x_mesh().x_desc("trial").y_desc("seconds").draw()?;
        for phase in [Phase::Initial, Phase::Ego] {
            let c = phase_colour(phase);
            let these: Vec<&DurationBar> = bars.iter().filter(|b| b.phase == phase).collect();
            if these.is_empty() {
                continue;
            }
            chart
                .draw_series(these.iter().map(|b| {
                    let x = b.number as f64;
                    Rectangle::new([(x - 0.4, 0.0), (x + 0.4, b.seconds)], c.filled())
                }))?
                .label(phase_label(phase))
                .legend(move |(x, y)| Rectangle::new([(x + 4, y - 5), (x + 16, y + 5)], c.filled()));
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_plot_draws_into_an_svg_also_without_data() {
        let h = [
            HistoryPoint { number: 1, phase: Phase::Initial, value: 3.0, best_so_far: 3.0 },
            HistoryPoint { number: 2, phase: Phase::Ego, value: 1.0, best_so_far: 1.0 },
        ];
        let c = vec![(Phase::Initial, vec![ConvergencePoint { update: 1, trials: 1, mean: 1.0, std: 0.0 }])];
        let names = vec!["a".to_string(), "b".to_string()];
        for svg in [
            history_svg(&h, &[], "value").expect("draws"),
            history_svg(&h[..1], &h[1..], "value").expect("draws"),
            history_svg(&[], &[], "value").expect("draws"),
            convergence_svg(&c, &[]).expect("draws"),
            convergence_svg(&c, &[vec![0.5, 0.7]]).expect("draws"),
            convergence_svg(&[], &[]).expect("draws"),
            percent_ss_svg(&names, &[60.0, 30.0], 10.0).expect("draws"),
            ablation_svg(&names, &[0.5, 0.1], &[Some(0.4), None]).expect("draws"),
            ablation_svg(&names, &[0.5, 0.1], &[None, None]).expect("draws"),
            durations_svg(&[DurationBar { number: 1, phase: Phase::Initial, seconds: 2.0 }]).expect("draws"),
            durations_svg(&[]).expect("draws"),
        ] {
            assert!(svg.starts_with("<svg") && svg.contains("<text"), "{svg}");
        }
    }
}
