//! The HTML report in a real browser: headless Chromium (Debian's `chromium`, installed by
//! `scripts/setup.sh`; `$EGODRIVE_CHROMIUM` overrides) loads `report.html` from disk, and
//! - with a probe script appended to a copy of the page, reports for every plot its on-page box
//!   and the SVG bounding box of what it drew (`getBBox` needs layout, so a plot the browser
//!   could not render shows up as empty);
//! - takes a screenshot of the whole page, in which every plot's box must hold ink and colour
//!   (the phases' blue and orange, not only black axes and grey text).
//!
//! The screenshot is kept at `$CARGO_TARGET_TMPDIR/report-browser/screenshot.png` to look at.

mod common;

use egodrive_study::report::{Report, ReportOptions};
use egodrive_study::storage::SqliteStore;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn chromium() -> PathBuf {
    std::env::var_os("EGODRIVE_CHROMIUM").map(PathBuf::from).unwrap_or_else(|| "chromium".into())
}

/// Runs Chromium headless on `page` with `extra` flags; returns stdout.
fn run_chromium(page: &Path, profile: &Path, extra: &[String]) -> String {
    let bin = chromium();
    // stdout to a file, not a pipe: the dumped DOM is larger than a pipe's buffer, and a child
    // blocked on a full pipe never exits.
    let stdout_path = profile.with_extension("stdout");
    let stdout_file = std::fs::File::create(&stdout_path).expect("creates");
    let mut child = Command::new(&bin)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--force-device-scale-factor=1"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}", page.display()))
        .arg("--disable-dev-shm-usage")
        .stdout(Stdio::from(stdout_file))
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("cannot start {} ({e}); run scripts/setup.sh or set EGODRIVE_CHROMIUM", bin.display())
        });
    let t = Instant::now();
    loop {
        if child.try_wait().expect("polls").is_some() {
            break;
        }
        if t.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("chromium did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = child.wait().expect("collects");
    assert!(status.success(), "chromium failed: {status}");
    std::fs::read_to_string(&stdout_path).expect("reads chromium's output")
}

const PROBE: &str = r#"<script>
(function () {
  var plots = [];
  document.querySelectorAll("figure.plot").forEach(function (f) {
    var svg = f.querySelector("svg");
    var r = svg.getBoundingClientRect();
    var b = svg.getBBox();
    plots.push({
      id: f.id,
      drawn: svg.querySelectorAll("path,polyline,polygon,rect,circle,line,text").length,
      box: [r.left + window.scrollX, r.top + window.scrollY, r.width, r.height],
      bbox: [b.width, b.height]
    });
  });
  var pre = document.createElement("pre");
  pre.id = "probe";
  pre.textContent = JSON.stringify({ height: document.documentElement.scrollHeight, plots: plots });
  document.body.appendChild(pre);
})();
</script>
</body>"#;

#[derive(serde::Deserialize, Debug)]
struct Probe {
    height: f64,
    plots: Vec<ProbePlot>,
}

#[derive(serde::Deserialize, Debug)]
struct ProbePlot {
    id: String,
    drawn: usize,
    #[serde(rename = "box")]
    rect: [f64; 4],
    bbox: [f64; 2],
}

#[test]
fn every_plot_renders_in_headless_chromium() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("golden.sqlite");
    common::write_study(&db, true);
    let report =
        Report::from_store(&SqliteStore::open(&db).expect("opens"), &ReportOptions::default()).expect("analyses");
    let out = dir.path().join("out");
    report.write(&out).expect("writes");
    let page = out.join("report.html");
    let html = std::fs::read_to_string(&page).expect("reads");
    let plots_in_page = html.matches("<figure class=\"plot\"").count();
    assert_eq!(plots_in_page, 5);

    // 1. The DOM after layout, with the probe's measurements.
    let probe_page = out.join("probe.html");
    std::fs::write(&probe_page, html.replacen("</body>", PROBE, 1)).expect("writes");
    let dom = run_chromium(&probe_page, &dir.path().join("profile-1"), &["--dump-dom".into()]);
    let json = dom
        .split("<pre id=\"probe\">")
        .nth(1)
        .and_then(|s| s.split("</pre>").next())
        .unwrap_or_else(|| panic!("the probe did not run; DOM tail: {}", &dom[dom.len().saturating_sub(500)..]));
    let probe: Probe = serde_json::from_str(&json.replace("&quot;", "\"").replace("&amp;", "&")).expect("probe JSON");
    eprintln!("{probe:?}");
    assert_eq!(probe.plots.len(), plots_in_page);
    for p in &probe.plots {
        assert!(p.drawn >= 20, "{}: only {} drawn elements", p.id, p.drawn);
        assert!(p.bbox[0] > 300.0 && p.bbox[1] > 150.0, "{}: drawn content {:?}", p.id, p.bbox);
        assert!(p.rect[2] > 300.0 && p.rect[3] > 150.0, "{}: on-page box {:?}", p.id, p.rect);
    }

    // 2. A screenshot of the whole page; every plot's box must hold ink and the phases' colours.
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report-browser");
    std::fs::create_dir_all(&keep).expect("creates");
    let shot = keep.join("screenshot.png");
    let _ = std::fs::remove_file(&shot);
    let height = (probe.height.ceil() as u32 + 20).min(30_000);
    run_chromium(
        &page,
        &dir.path().join("profile-2"),
        &[format!("--screenshot={}", shot.display()), format!("--window-size=1200,{height}")],
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).expect("a screenshot")));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("decodes");
    let channels = info.color_type.samples();
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let (w, h) = (info.width as usize, info.height as usize);
    eprintln!("screenshot {w}×{h} at {}", shot.display());
    assert!(w >= 1200 && h as f64 >= probe.height, "the screenshot covers the page");
    let px = |x: usize, y: usize| {
        let i = (y * w + x) * channels;
        (buf[i] as i32, buf[i + 1] as i32, buf[i + 2] as i32)
    };
    let mut page_ink = 0usize;
    for y in (0..h).step_by(4) {
        for x in (0..w).step_by(4) {
            let (r, g, b) = px(x, y);
            page_ink += usize::from(r < 200 || g < 200 || b < 200);
        }
    }
    assert!(page_ink > 5_000, "the page is nearly blank ({page_ink} ink samples)");
    for p in &probe.plots {
        let [x0, y0, pw, ph] = p.rect;
        let (x0, y0) = (x0.max(0.0) as usize, y0.max(0.0) as usize);
        let (x1, y1) = (((x0 as f64 + pw) as usize).min(w), ((y0 as f64 + ph) as usize).min(h));
        let (mut total, mut ink, mut blue, mut orange) = (0usize, 0usize, 0usize, 0usize);
        for y in y0..y1 {
            for x in x0..x1 {
                let (r, g, b) = px(x, y);
                total += 1;
                ink += usize::from(r < 230 || g < 230 || b < 230);
                blue += usize::from(b > r + 60 && b > g + 20);
                orange += usize::from(r > b + 80 && r > g + 30);
            }
        }
        let share = ink as f64 / total.max(1) as f64;
        eprintln!("{}: {total} px, {:.1} % ink, {blue} blue, {orange} orange", p.id, 100.0 * share);
        assert!(share > 0.01, "{}: the plot's box is blank in the screenshot ({share})", p.id);
        assert!(blue > 30, "{}: no data drawn in the initial-design colour", p.id);
        if p.id != "plot-percent_ss" {
            assert!(orange > 30, "{}: no data drawn in the EGO colour", p.id);
        }
    }
}
