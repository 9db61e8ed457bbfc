//! Rendering a [`Report`]: `report.html` (self-contained: CSS and SVG inline, no scripts, no
//! external resources), `report.md` (the same sections, plots as SVG files beside it) and the CSV
//! exports (plain comma-separated with a header row, so `pandas.read_csv(path)` reads them
//! without options).

use super::plots::phase_label;
use super::{Report, StoppedEarly};
use crate::engine::Direction;
use crate::storage::{Phase, TrialRecord, TrialState};
use std::fmt::Write as _;

/// A table rendered both as Markdown and as HTML.
struct Table {
    head: Vec<String>,
    rows: Vec<Vec<Cell>>,
}

/// A cell: its text and, for HTML only, optional extra markup after it.
struct Cell {
    text: String,
    html_extra: String,
}

impl From<String> for Cell {
    fn from(text: String) -> Self {
        Cell { text, html_extra: String::new() }
    }
}

impl From<&str> for Cell {
    fn from(text: &str) -> Self {
        Cell { text: text.to_string(), html_extra: String::new() }
    }
}

impl Table {
    fn new(head: &[&str]) -> Self {
        Table { head: head.iter().map(|s| s.to_string()).collect(), rows: Vec::new() }
    }

    fn row(&mut self, cells: Vec<Cell>) {
        self.rows.push(cells);
    }

    fn markdown(&self) -> String {
        let esc = |s: &str| s.replace('|', "\\|").replace('\n', " ");
        let mut out = format!("| {} |\n", self.head.iter().map(|h| esc(h)).collect::<Vec<_>>().join(" | "));
        out.push_str(&format!("|{}\n", "---|".repeat(self.head.len())));
        for r in &self.rows {
            out.push_str(&format!("| {} |\n", r.iter().map(|c| esc(&c.text)).collect::<Vec<_>>().join(" | ")));
        }
        out
    }

    fn html(&self) -> String {
        let mut out = String::from("<table>\n<thead><tr>");
        for h in &self.head {
            let _ = write!(out, "<th>{}</th>", escape(h));
        }
        out.push_str("</tr></thead>\n<tbody>\n");
        for r in &self.rows {
            out.push_str("<tr>");
            for c in r {
                let _ = write!(out, "<td>{}{}</td>", escape(&c.text), c.html_extra);
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</tbody>\n</table>\n");
        out
    }
}

/// HTML-escapes text.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A number with 6 significant digits, fixed notation where it reads well.
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return if v.is_nan() { "–".into() } else { format!("{v}") };
    }
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    if (-3..6).contains(&e) {
        let s = format!("{v:.*}", (5 - e).max(0) as usize);
        if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
    } else {
        format!("{v:.5e}")
    }
}

/// Seconds as s, min or h.
pub fn secs(s: f64) -> String {
    if !s.is_finite() {
        "–".into()
    } else if s < 120.0 {
        format!("{s:.2} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.2} h", s / 3600.0)
    }
}

/// Unix seconds as an ISO 8601 UTC time stamp (to the second).
pub fn utc(t: f64) -> String {
    let secs = t.floor() as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC", rem / 3600, rem / 60 % 60, rem % 60)
}

fn state(s: TrialState) -> &'static str {
    match s {
        TrialState::Queued => "queued",
        TrialState::Running => "running",
        TrialState::Complete => "complete",
        TrialState::Failed => "failed",
        TrialState::Pruned => "pruned",
    }
}

fn phase_csv(p: Phase) -> &'static str {
    match p {
        Phase::Initial => "initial",
        Phase::Ego => "ego",
    }
}

fn duration(t: &TrialRecord) -> String {
    match (t.state.is_finished(), t.started_at, t.finished_at) {
        (true, Some(s), Some(f)) => secs(f - s),
        _ => String::new(),
    }
}

/// One section: a heading, paragraphs (plain text), then blocks of (markdown, html).
struct Section {
    id: &'static str,
    title: &'static str,
    blocks: Vec<(String, String)>,
}

impl Section {
    fn new(id: &'static str, title: &'static str) -> Self {
        Section { id, title, blocks: Vec::new() }
    }

    fn para(&mut self, text: &str) {
        self.blocks.push((format!("{text}\n"), format!("<p>{}</p>\n", escape(text))));
    }

    fn table(&mut self, t: &Table) {
        self.blocks.push((t.markdown(), t.html()));
    }

    fn pre(&mut self, text: &str) {
        let nl = if text.ends_with('\n') { "" } else { "\n" };
        self.blocks.push((format!("```\n{text}{nl}```\n"), format!("<pre>{}</pre>\n", escape(text))));
    }

    fn plot(&mut self, stem: &str, title: &str, svg: &str) {
        self.blocks.push((
            format!("![{title}]({stem}.svg)\n"),
            format!(
                "<figure class=\"plot\" id=\"plot-{stem}\">\n{svg}\n<figcaption>{}</figcaption>\n</figure>\n",
                escape(title)
            ),
        ));
    }
}

fn svg_of<'a>(r: &'a Report, stem: &str) -> (&'static str, &'a str) {
    r.plots.all().into_iter().find(|p| p.0 == stem).map(|p| (p.1, p.2)).unwrap_or(("", ""))
}

fn sections(r: &Report) -> Vec<Section> {
    let h = &r.header;
    let dir = match h.direction {
        Direction::Minimize => "minimise",
        Direction::Maximize => "maximise",
    };
    let mut out = Vec::new();

    // Summary.
    let mut s = Section::new("summary", "Study");
    let mut t = Table::new(&["", ""]);
    let total = r.spec.budget.total.to_string();
    for (k, v) in [
        ("study", h.name.clone()),
        ("direction", dir.to_string()),
        ("study seed", h.seed.to_string()),
        ("created", utc(h.created_at)),
        ("budget (trials)", total),
        ("complete / failed", format!("{} / {}", r.counts.complete, r.counts.failed)),
        ("running / queued", format!("{} / {}", r.counts.running, r.counts.queued)),
        (
            "best",
            r.best
                .as_ref()
                .map(|b| format!("{} (trial {}, {})", num(b.value), b.number, phase_label(b.phase)))
                .unwrap_or_else(|| "–".into()),
        ),
    ] {
        t.row(vec![k.into(), v.into()]);
    }
    if r.counts.pruned > 0 {
        t.row(vec!["pruned".into(), r.counts.pruned.to_string().into()]);
    }
    s.table(&t);
    if r.counts.running + r.counts.queued > 0 {
        s.para("The study is still running: running and queued trials are listed, but only complete trials enter the fits and tables below.");
    }
    out.push(s);

    // History.
    let mut s = Section::new("history", "Optimisation history");
    s.para("Each complete trial's objective against its number, initial-design trials in blue and EGO trials in orange; the black step line is the best value so far.");
    let (title, svg) = svg_of(r, "history");
    if r.counts.pruned > 0 {
        s.para("Grey rings: pruned trials, at the value they had reached when the pruner stopped them (not a finished run's; not in the best so far).");
    }
    s.plot("history", title, svg);
    out.push(s);

    // Convergence.
    let mut s = Section::new("convergence", "Reward convergence");
    s.para("Mean ± one standard deviation of the learning curves (mean episode return per update) across the complete trials of each phase; n is the number of trials at the first update.");
    let (title, svg) = svg_of(r, "convergence");
    if r.counts.pruned > 0 {
        s.para("Thin grey lines: the intermediate values of pruned trials, each cut at the step where it was stopped; the means and bands are over complete trials.");
    }
    s.plot("convergence", title, svg);
    out.push(s);

    // GP LOO.
    let mut s = Section::new("gp", "Gaussian process: leave-one-out R²");
    let mut t = Table::new(&["fit", "points", "LOO R²"]);
    let mut add = |label: &str, f: Option<super::LooFit>| {
        t.row(vec![
            label.into(),
            f.map(|f| f.points.to_string()).unwrap_or_else(|| "–".into()).into(),
            f.map(|f| format!("{:.4}", f.loo_r2)).unwrap_or_else(|| "–".into()).into(),
        ])
    };
    add("after the initial design (report refit, raw values)", r.loo.after_initial);
    add("after EGO, all trials (report refit, raw values)", r.loo.after_ego);
    add("study's first fit (after its output transform)", r.loo.recorded_first);
    add("study's last fit (after its output transform)", r.loo.recorded_last);
    s.table(&t);
    s.para(&format!(
        "The report's refits use the study's GP settings with seed {} on the unit-cube inputs; the stored fits are those the optimiser proposed from.",
        r.gp_seed
    ));
    out.push(s);

    // Best and top-k.
    let mut s = Section::new("best", "Best hyperparameters");
    match &r.best {
        Some(b) => {
            s.para(&format!(
                "Trial {} ({}), objective {}, seed {}.",
                b.number,
                phase_label(b.phase),
                num(b.value),
                b.seed
            ));
            let mut t = Table::new(&["parameter", "value", "low", "high", "scale", "position in range"]);
            for p in &b.params {
                let pos = (100.0 * p.position).clamp(0.0, 100.0);
                t.row(vec![
                    p.name.clone().into(),
                    num(p.value).into(),
                    num(p.low).into(),
                    num(p.high).into(),
                    p.scale.clone().into(),
                    Cell {
                        text: format!("{pos:.0} %"),
                        html_extra: format!("<span class=\"range\"><span style=\"left:{pos:.1}%\"></span></span>"),
                    },
                ]);
            }
            s.table(&t);
        }
        None => s.para("No complete trial yet."),
    }
    let mut head: Vec<&str> = vec!["rank", "trial", "phase", "value", "seed"];
    head.extend(r.names.iter().map(|n| n.as_str()));
    let mut t = Table::new(&head);
    for (k, n) in r.top.iter().enumerate() {
        let Some(tr) = r.trial(*n) else { continue };
        let mut row: Vec<Cell> = vec![
            (k + 1).to_string().into(),
            tr.number.to_string().into(),
            phase_label(tr.phase).into(),
            tr.value.map(num).unwrap_or_default().into(),
            tr.seed.to_string().into(),
        ];
        row.extend(tr.params.iter().map(|v| Cell::from(num(*v))));
        t.row(row);
    }
    s.para(&format!("Top {} trials:", r.top.len()));
    s.table(&t);
    out.push(s);

    // ANOVA.
    let mut s = Section::new("anova", "ANOVA of the linear model");
    match &r.anova {
        Ok(a) => {
            s.para(&format!(
                "Sequential (type I) sums of squares of lm(value ~ {}) on {} complete trials, inputs on their search scale; as R's anova() prints it:",
                r.names.join(" + "),
                a.observations
            ));
            s.pre(&a.to_r_string());
            let mut t = Table::new(&["term", "Sum Sq", "% of total SS", "Pr(>F)"]);
            for (row, pct) in a.terms.iter().zip(a.percent_ss()) {
                t.row(vec![
                    row.term.clone().into(),
                    num(row.sum_sq).into(),
                    format!("{pct:.2}").into(),
                    format!("{:.3e}", row.p_value).into(),
                ]);
            }
            t.row(vec![
                "Residuals".into(),
                num(a.residual_sum_sq).into(),
                format!("{:.2}", a.residual_percent_ss()).into(),
                "".into(),
            ]);
            s.table(&t);
            s.para(&format!("R² of the linear model: {:.4}.", a.r_squared()));
        }
        Err(e) => s.para(&format!("No ANOVA yet: {e}.")),
    }
    if r.counts.pruned > 0 {
        s.para(&format!(
            "The ANOVA and the ablation use complete trials only: the {} pruned trials stopped before their end, so their values are not comparable.",
            r.counts.pruned
        ));
    }
    let (title, svg) = svg_of(r, "percent_ss");
    s.plot("percent_ss", title, svg);
    out.push(s);

    // Ablation.
    let mut s = Section::new("ablation", "Leave-one-out ablation");
    match &r.ablation {
        Ok(a) => {
            s.para(&format!(
                "R² lost when one input is removed and the model refitted: the linear model's in-sample R² (all inputs: {:.4}) and the GP's leave-one-out R² (all inputs: {}), on {} complete trials.",
                a.linear_r2,
                a.gp_loo_r2.map(|v| format!("{v:.4}")).unwrap_or_else(|| "not fitted".into()),
                a.observations
            ));
            let mut t = Table::new(&["input removed", "linear R² lost", "GP LOO R² lost"]);
            for row in &a.rows {
                t.row(vec![
                    row.input.clone().into(),
                    format!("{:.4}", row.linear_r2_loss).into(),
                    row.gp_loo_r2_loss.map(|v| format!("{v:.4}")).unwrap_or_else(|| "–".into()).into(),
                ]);
            }
            s.table(&t);
        }
        Err(e) => s.para(&format!("No ablation yet: {e}.")),
    }
    let (title, svg) = svg_of(r, "ablation");
    s.plot("ablation", title, svg);
    out.push(s);

    // Time.
    let mut s = Section::new("time", "Time analysis");
    let mut t = Table::new(&[
        "phase",
        "trials",
        "trial time",
        "mean",
        "median",
        "longest",
        "wall span",
        "workers",
        "parallel efficiency",
    ]);
    for p in &r.time.phases {
        t.row(vec![
            p.phase.map(phase_label).unwrap_or("all").into(),
            p.trials.to_string().into(),
            secs(p.total_s).into(),
            secs(p.mean_s).into(),
            secs(p.median_s).into(),
            secs(p.max_s).into(),
            secs(p.span_s).into(),
            p.workers.map(|w| w.to_string()).unwrap_or_else(|| "–".into()).into(),
            p.efficiency.map(|e| format!("{:.1} %", 100.0 * e)).unwrap_or_else(|| "–".into()).into(),
        ]);
    }
    s.table(&t);
    s.para("Parallel efficiency = Σ trial time / (wall span × worker slots): the share of the slots' time spent in trials.");
    s.para(&format!("GP fits and proposals: {} asks, {} in total.", r.time.asks, secs(r.time.propose_s)));
    s.para(&match &r.time.stopped_early {
        StoppedEarly::Known { stopped, complete, max_updates } => format!(
            "Stopped early (learning curve shorter than the trainer's {max_updates} updates): {stopped} of {complete} complete trials ({:.1} %).",
            if *complete > 0 { 100.0 * *stopped as f64 / *complete as f64 } else { 0.0 }
        ),
        StoppedEarly::Unknown(why) => format!("Share stopped early: {why}."),
    });
    if !r.time.compute.is_empty() {
        s.para("Compute per phase (updates: the step a pruned trial reached; for the others the last step they reported, else their curve length):");
        let mut t = Table::new(&["phase", "trials", "state", "updates", "trial time"]);
        for c in &r.time.compute {
            t.row(vec![
                c.phase.map(phase_label).unwrap_or("all").into(),
                c.trials.to_string().into(),
                c.state.into(),
                c.updates.to_string().into(),
                secs(c.trial_s).into(),
            ]);
        }
        s.table(&t);
    }
    let (title, svg) = svg_of(r, "durations");
    s.plot("durations", title, svg);
    out.push(s);

    // Configuration and seeds.
    let mut s = Section::new("config", "Configuration and seeds");
    s.para(&format!(
        "Study seed {}; the report's GP refit seed {}; each trial's seed is in the table below and in trials.csv. The study file as stored:",
        h.seed, r.gp_seed
    ));
    s.pre(&h.config_toml);
    let mut t = Table::new(&["parameter", "kind", "low", "high", "scale"]);
    for p in h.space.parameters() {
        t.row(vec![
            p.name.clone().into(),
            format!("{:?}", p.kind).to_lowercase().into(),
            num(p.low).into(),
            num(p.high).into(),
            format!("{:?}", p.scale).to_lowercase().into(),
        ]);
    }
    s.table(&t);
    out.push(s);

    // All trials.
    let mut s = Section::new("trials", "All trials");
    let mut head: Vec<&str> = vec!["trial", "phase", "state", "value", "seed", "attempts", "duration"];
    head.extend(r.names.iter().map(|n| n.as_str()));
    head.push("error");
    let mut t = Table::new(&head);
    for tr in &r.trials {
        let mut row: Vec<Cell> = vec![
            tr.number.to_string().into(),
            phase_label(tr.phase).into(),
            state(tr.state).into(),
            tr.value.map(num).unwrap_or_default().into(),
            tr.seed.to_string().into(),
            tr.attempts.to_string().into(),
            duration(tr).into(),
        ];
        row.extend(tr.params.iter().map(|v| Cell::from(num(*v))));
        row.push(tr.error.clone().unwrap_or_default().into());
        t.row(row);
    }
    s.table(&t);
    s.para("CSV exports beside this report: trials.csv, curves.csv (trial, phase, update, value), convergence.csv, anova.csv, ablation.csv.");
    out.push(s);
    out
}

const CSS: &str = "body{font-family:sans-serif;max-width:1100px;margin:1.5em auto;padding:0 1em;color:#222}\
h1{border-bottom:2px solid #1f77b4}h2{margin-top:1.6em;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}td,th{border:1px solid #ccc;padding:.2em .5em;text-align:right}\
td:first-child,th:first-child{text-align:left}pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.85em}\
figure.plot{margin:.8em 0}figure.plot svg{max-width:100%;height:auto;display:block}figcaption{color:#666;font-size:.85em}\
.range{display:inline-block;position:relative;width:80px;height:8px;margin-left:.5em;background:#e4e4e4;vertical-align:middle}\
.range span{position:absolute;top:-2px;width:4px;height:12px;margin-left:-2px;background:#e67814}";

/// The self-contained HTML report.
pub fn html(r: &Report) -> String {
    let title = format!("Study report: {}", r.header.name);
    let mut out = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<h1>{}</h1>\n",
        escape(&title),
        escape(&title)
    );
    let secs = sections(r);
    out.push_str("<nav><ol>");
    for s in &secs {
        let _ = write!(out, "<li><a href=\"#{}\">{}</a></li>", s.id, escape(s.title));
    }
    out.push_str("</ol></nav>\n");
    for s in secs {
        let _ = writeln!(out, "<section id=\"{}\">\n<h2>{}</h2>", s.id, escape(s.title));
        for (_, h) in &s.blocks {
            out.push_str(h);
        }
        out.push_str("</section>\n");
    }
    out.push_str("</body>\n</html>\n");
    out
}

/// The Markdown report (plots referenced as the SVG files written beside it).
pub fn markdown(r: &Report) -> String {
    let mut out = format!("# Study report: {}\n", r.header.name);
    for s in sections(r) {
        let _ = write!(out, "\n## {}\n", s.title);
        for (m, _) in &s.blocks {
            out.push('\n');
            out.push_str(m);
        }
    }
    out
}

/// `trial,phase,update,value`: every learning curve in long format (update 1-based).
pub fn curves_csv(r: &Report) -> String {
    let mut out = String::from("trial,phase,update,value\n");
    for t in &r.trials {
        for (k, v) in t.curve.iter().enumerate() {
            let _ = writeln!(out, "{},{},{},{}", t.number, phase_csv(t.phase), k + 1, v);
        }
    }
    out
}

/// `phase,update,trials,mean,std`: the reward-convergence plot's data.
pub fn convergence_csv(r: &Report) -> String {
    let mut out = String::from("phase,update,trials,mean,std\n");
    for (phase, pts) in &r.convergence {
        for p in pts {
            let _ = writeln!(out, "{},{},{},{},{}", phase_csv(*phase), p.update, p.trials, p.mean, p.std);
        }
    }
    out
}

/// `term,df,sum_sq,mean_sq,f_value,p_value,percent_ss` at full precision (residual row last,
/// with empty F and p); only the header while there is no ANOVA.
pub fn anova_csv(r: &Report) -> String {
    let mut out = String::from("term,df,sum_sq,mean_sq,f_value,p_value,percent_ss\n");
    if let Ok(a) = &r.anova {
        for (t, pct) in a.terms.iter().zip(a.percent_ss()) {
            let _ = writeln!(
                out,
                "{},{},{:e},{:e},{:e},{:e},{:e}",
                t.term, t.df, t.sum_sq, t.mean_sq, t.f_value, t.p_value, pct
            );
        }
        let _ = writeln!(
            out,
            "Residuals,{},{:e},{:e},,,{:e}",
            a.residual_df,
            a.residual_sum_sq,
            a.residual_mean_sq,
            a.residual_percent_ss()
        );
    }
    out
}

/// `input,linear_r2_loss,gp_loo_r2_loss` (empty where the GP was not fitted).
pub fn ablation_csv(r: &Report) -> String {
    let mut out = String::from("input,linear_r2_loss,gp_loo_r2_loss\n");
    if let Ok(a) = &r.ablation {
        for row in &a.rows {
            let gp = row.gp_loo_r2_loss.map(|v| format!("{v:e}")).unwrap_or_default();
            let _ = writeln!(out, "{},{:e},{gp}", row.input, row.linear_r2_loss);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn helpers_format_as_documented() {
        assert_eq!(utc(0.0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc(1_765_540_000.0), "2025-12-12 11:46:40 UTC");
        assert_eq!(num(0.00123456), "0.00123456");
        assert_eq!(num(1234.5), "1234.5");
        assert_eq!(num(2.5e-7), "2.50000e-7");
        assert_eq!(escape("<a & 'b'>"), "&lt;a &amp; &#39;b&#39;&gt;");
        assert_eq!(secs(90.0), "90.00 s");
        assert_eq!(secs(600.0), "10.0 min");
    }
}
