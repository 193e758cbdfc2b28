//! The figures' pages in a real headless Chromium: `simulate --plot`, `plot` (CSV, Parquet,
//! `--compare`, a cut trace), `plan --out` (feasible and infeasible), a session's
//! `report.html`, a sweep's report and the reproduction's open without a console message,
//! every figure is drawn, every image loads, and the moving wrist's frame at the start differs
//! from its frame later (screenshots compared). Every figure passes the legend check.
//!
//! Chromium is found as `PAMEXO_CHROMIUM`, else `chromium`, `chromium-browser` or
//! `google-chrome` on the PATH (`.ci/run` installs Debian's `chromium`). Without one the tests
//! fail, unless `PAMEXO_SKIP_BROWSER=1` says to skip them (and they say so).

mod common;
use common::{pamexo, stderr};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The browser, or None when the tests are told to skip it.
fn chromium() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("PAMEXO_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            if dir.join(name).is_file() {
                return Some(dir.join(name));
            }
        }
    }
    assert!(
        std::env::var("PAMEXO_SKIP_BROWSER").is_ok_and(|v| v == "1"),
        "no Chromium: install Debian's `chromium` (apt-get install chromium), set PAMEXO_CHROMIUM, or PAMEXO_SKIP_BROWSER=1 to skip these tests"
    );
    eprintln!("SKIPPED: no Chromium and PAMEXO_SKIP_BROWSER=1");
    None
}

/// Runs headless Chromium on `page#hash` with `extra` arguments; returns stdout and stderr.
fn browse(browser: &Path, page: &Path, hash: &str, extra: &[&str]) -> (String, String) {
    let profile = tempfile::tempdir().unwrap();
    let url = format!("file://{}#{hash}", page.canonicalize().unwrap().display());
    let out = Command::new("timeout")
        .arg("120")
        .arg(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=5000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(&url)
        .output()
        .expect("run chromium");
    assert!(out.status.success(), "chromium on {url}: {}", stderr(&out));
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Opens `page` and checks it: ready, no error and no console message, every image loaded, at
/// least `figures` figures drawn. Returns the DOM as the page left it.
fn open(browser: &Path, page: &Path, hash: &str, figures: usize) -> String {
    let (dom, log) = browse(browser, page, hash, &["--dump-dom"]);
    let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(
        console.is_empty(),
        "{}: console: {console:?}",
        page.display()
    );
    assert!(
        dom.contains("data-ready=\"1\""),
        "{}: the script did not finish: {log}",
        page.display()
    );
    assert!(!dom.contains("data-errors"), "{}: {dom}", page.display());
    assert!(
        dom.contains("data-images=\"ok\""),
        "{}: an image did not load",
        page.display()
    );
    let drawn = dom.matches("<figure class=\"fig\"").count();
    assert!(drawn >= figures, "{}: {drawn} figures", page.display());
    // every figure holds its drawing
    assert_eq!(dom.matches("<div class=\"plot\"><svg").count(), drawn);
    dom
}

/// Opens a page without a script (a sweep's report, the reproduction's) and checks it: no
/// console message, at least `figures` drawings inline, every image loaded.
fn open_static(browser: &Path, page: &Path, figures: usize) {
    let (dom, log) = browse(browser, page, "", &["--dump-dom"]);
    let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(
        console.is_empty(),
        "{}: console: {console:?}",
        page.display()
    );
    let drawn = dom.matches("<svg").count();
    assert!(drawn >= figures, "{}: {drawn} drawings", page.display());
    assert!(
        !dom.contains("<img"),
        "{}: an image outside the page",
        page.display()
    );
}

/// The `d` of the hand of DOF `dof` in a DOM.
fn hand(dom: &str, dof: &str) -> String {
    let at = dom.find(&format!("id=\"hand-{dof}\"")).expect("a hand");
    let tag = &dom[dom[..at].rfind('<').unwrap()..];
    let d = tag.find(" d=\"").expect("its outline") + 4;
    tag[d..].split('"').next().unwrap().to_string()
}

/// The pixels of a screenshot of the wrist's views alone at `hash`.
fn wrist_pixels(browser: &Path, page: &Path, at: &str, dir: &Path) -> Vec<u8> {
    let shot = dir.join(format!("wrist-{}.png", at.replace(['=', '.'], "_")));
    browse(
        browser,
        page,
        &format!("{at}&only=wrist"),
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=1000,420",
        ],
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    buf
}

/// The shipped grid sweep over the wrist's stiffness and damping.
fn sweep_file() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/sweeps/wrist-stiffness-grid.toml")
        .display()
        .to_string()
}

/// Every decoration a session or a plan adds: the legends stay clear with all of them.
fn full_decor() -> pamexo_report::trace::Decor {
    use pamexo_report::trace::{Band, Decor, Trajectory};
    Decor {
        ranges: vec![("fe".into(), -60.0, 52.0), ("ru".into(), -15.0, 22.0)],
        torque_limit: Some(4.0),
        pressure_limit: Some(6.0),
        supply: Some(6.0),
        planned: vec![Trajectory {
            label: "planned (the planner's simulation of each repetition)".into(),
            dof: "fe".into(),
            points: vec![(0.0, 0.0), (1.0, -9.0), (2.0, -9.0)],
            color: 4,
        }],
        targets: vec![Band {
            label: "requested -5.0 ± 1.0 deg".into(),
            range: (-6.0, -4.0),
            rgb: (214, 39, 40),
        }],
        events: vec![(0.5, "a fault".into()), (0.503, "a trip".into())],
        breaches: vec![(1.0, 1.2, "torque beyond 4".into())],
    }
}

/// Checks the legend of every figure of the trace at `path` (compared with `other`), bare
/// and with every decoration.
fn legends_clear(path: &Path, other: Option<&Path>) {
    let read = |p: &Path| {
        let (names, columns) = pamexo_sweep::read::read_trace(p).unwrap();
        pamexo_report::trace::Trace {
            label: p.display().to_string(),
            names,
            columns,
        }
    };
    let (a, b) = (read(path), other.map(read));
    for decor in [Default::default(), full_decor()] {
        let figs = pamexo_report::trace::trace_figures(&a, b.as_ref(), &decor).unwrap();
        for f in figs {
            f.check_legend_clear(&f.to_svg().unwrap()).unwrap();
        }
    }
}

#[test]
fn every_page_opens_in_chromium_and_the_wrist_moves() {
    let Some(browser) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = |args: &[&str]| {
        let o = pamexo(args, d);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    };
    run(&["simulate", "wrist-paper", "--out", "a.csv", "--plot", "sim"]);
    run(&[
        "simulate",
        "wrist-paper",
        "--set",
        "valves.discharge_effective_area_mm2=0.5",
        "--out",
        "b.parquet",
    ]);
    run(&["plot", "b.parquet", "--compare", "a.csv", "--out", "cmp"]);
    // the first second of the run: the trace ends with the wrist flexed
    let text = std::fs::read_to_string(d.join("a.csv")).unwrap();
    let cut: Vec<&str> = text.lines().take_while(|l| !l.starts_with("1.0")).collect();
    std::fs::write(d.join("cut.csv"), cut.join("\n") + "\n").unwrap();
    run(&["plot", "cut.csv", "--out", "cut"]);
    run(&["plan", "--out", "plans.json"]);
    std::fs::write(
        d.join("far.toml"),
        "[request]\ndirection = \"flexion\"\nangle_deg = 40.0\ntolerance_deg = 1.0\n",
    )
    .unwrap();
    let far = pamexo(&["plan", "--target", "far.toml", "--out", "far.json"], d);
    assert!(
        !far.status.success() && !d.join("far.json").exists(),
        "{}",
        stderr(&far)
    );
    let session = pamexo(&["session", "example", "--out", "s"], d);
    assert!(d.join("s/report.html").is_file(), "{}", stderr(&session));

    let sim = open(&browser, &d.join("sim/index.html"), "t=0", 5);
    open(&browser, &d.join("cmp/index.html"), "t=1", 7);
    let report = open(&browser, &d.join("s/report.html"), "t=end", 5);
    assert!(
        report.contains("detected") && report.contains("ms after the fault"),
        "the fault's detection latency"
    );
    let plans = open(&browser, &d.join("plans.html"), "t=1", 5);
    assert!(plans.contains("requested -5.0 ± 1.0 deg") && plans.contains("plan 2:"));
    let far = open(&browser, &d.join("far.html"), "t=1", 5);
    assert!(far.contains("Infeasible") && far.contains("reachable 0 to -"));
    let cut_start = open(&browser, &d.join("cut/index.html"), "t=0", 5);
    let cut_end = open(&browser, &d.join("cut/index.html"), "t=end", 5);
    assert_ne!(
        hand(&cut_start, "fe"),
        hand(&cut_end, "fe"),
        "the hand turns"
    );
    assert_eq!(hand(&sim, "fe"), hand(&cut_start, "fe"), "the same start");
    let first = wrist_pixels(&browser, &d.join("cut/index.html"), "t=0", d);
    let last = wrist_pixels(&browser, &d.join("cut/index.html"), "t=end", d);
    assert_eq!(first.len(), last.len());
    let changed = first.iter().zip(&last).filter(|(a, b)| a != b).count();
    assert!(
        changed > 2000,
        "the wrist's frames at the start and the end differ in {changed} bytes"
    );

    // the sweep's report and the reproduction's
    run(&["sweep", &sweep_file(), "--out", "sw.csv", "--report", "sw"]);
    open_static(&browser, &d.join("sw/index.html"), 4 * (2 + 2));
    run(&["reproduce", "--out", "rep", "--no-evidence"]);
    open_static(&browser, &d.join("rep/report.html"), 20);

    legends_clear(&d.join("a.csv"), None);
    legends_clear(&d.join("b.parquet"), Some(&d.join("a.csv")));
    legends_clear(&d.join("s/trace.csv"), None);
}
