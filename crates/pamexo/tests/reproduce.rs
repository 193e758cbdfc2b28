//! End-to-end tests of `pamexo reproduce` and `pamexo calibrate`.

mod common;

use common::pamexo;

#[test]
fn reproduce_from_a_clean_directory_writes_a_consistent_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["reproduce"], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rep = dir.path().join("pamexo-reproduction");
    for f in ["report.md", "report.html", "results.json"] {
        assert!(rep.join(f).is_file(), "missing {f}");
    }
    // every figure as valid SVG and PNG, with its CSV
    let figures: Vec<String> = std::fs::read_dir(&rep)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".svg"))
        .collect();
    for fig in [
        "fig16", "fig17a", "fig17b", "fig17c", "fig18", "fig19", "fig20", "fig21", "fig22",
        "fig23", "fig24a", "fig25b", "fig26c", "fig27",
    ] {
        assert!(figures.contains(&format!("{fig}.svg")), "missing {fig}");
    }
    for svg in &figures {
        let stem = svg.trim_end_matches(".svg");
        let text = std::fs::read_to_string(rep.join(svg)).unwrap();
        assert!(
            text.starts_with("<svg") && text.trim_end().ends_with("</svg>"),
            "{svg}"
        );
        let png = std::fs::read(rep.join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
        // IHDR: 960 x 640
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 960);
        let csv = std::fs::read_to_string(rep.join(format!("{stem}.csv"))).unwrap();
        let header = csv.lines().find(|l| !l.starts_with('#')).unwrap();
        let cols: Vec<&str> = header.split(',').collect();
        assert!(
            cols.len() == 3 && cols[0] == "series" && cols[1] != "x" && cols[2] != "y",
            "{stem}.csv: {header}"
        );
        assert!(csv.lines().count() > 4, "{stem}.csv");
    }
    // results.json agrees with report.md, row by row
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("results.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    let values = json["values"].as_array().unwrap();
    assert_eq!(values.len(), 41);
    let md_rows: Vec<Vec<String>> = md
        .lines()
        .filter(|l| l.starts_with("| mode") || l.starts_with("| control"))
        .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
        .filter(|c: &Vec<String>| c.len() == 11)
        .collect();
    assert_eq!(md_rows.len(), values.len());
    for (v, row) in values.iter().zip(&md_rows) {
        for key in ["id", "index", "paper", "pamexo", "unit", "pass"] {
            assert!(!v[key].is_null(), "{key}");
        }
        assert_eq!(row[1], v["id"].as_str().unwrap());
        assert_eq!(row[2], v["index"].to_string());
        assert_eq!(row[5], format!("{:.3}", v["pamexo"].as_f64().unwrap()));
        assert_eq!(row[4], format!("{:.3}", v["paper"].as_f64().unwrap()));
        assert_eq!(row[9] == "yes", v["pass"].as_bool().unwrap());
    }
    let within = values
        .iter()
        .filter(|v| v["pass"].as_bool().unwrap())
        .count();
    assert!(md.contains(&format!("{within} of 41 reported values within tolerance")));
    assert_eq!(json["within"].as_u64().unwrap() as usize, within);
    let html = std::fs::read_to_string(rep.join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains(&format!("{within} of 41")));
    // a table of contents with every figure, each linked to its data; inputs with units
    assert!(html.contains("<nav><h2>Contents</h2>"));
    for f in figures.iter().filter(|f| f.ends_with(".svg")) {
        let stem = f.trim_end_matches(".svg");
        assert!(html.contains(&format!("href=\"#fig-{stem}\"")), "{stem}");
        assert!(html.contains(&format!("href=\"{stem}.csv\"")), "{stem}");
    }
    assert!(html.contains("t_a = 1.5 s") && html.contains("f = 5 Hz"));
    for id in ["values", "trends", "settings", "figures"] {
        assert!(html.contains(&format!("id=\"{id}\"")), "{id}");
    }
    // the missed rows carry their evidence: the argument, the profiles and the search's front
    assert!(md.contains("## What the global search shows") && md.contains("Pareto front"));
    assert!(figures.contains(&"search-front.svg".to_string()));
    assert!(figures.iter().any(|f| f.starts_with("evidence-")));
    assert!(md.contains("Argument:") && md.contains("Computed (figure evidence-"));
    // a second run refuses the non-empty directory
    assert_eq!(pamexo(&["reproduce"], dir.path()).status.code(), Some(2));
}

#[test]
fn calibrate_rejects_bad_input_with_exit_code_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (
            &["calibrate", "--param", "joints.fe.nothing:0:1"],
            "joints.fe.nothing",
        ),
        (
            &["calibrate", "--param", "joints.fe.inertia_kg_m2:1:0"],
            "must be below",
        ),
        (
            &["calibrate", "--param", "joints.fe.inertia_kg_m2:NaN:1"],
            "not a finite number",
        ),
        (
            &["calibrate", "--param", "joints.fe.inertia_kg_m2:0:inf"],
            "not a finite number",
        ),
        (
            &["calibrate", "--param", "muscle.force_scale:5:6"],
            "outside the bounds",
        ),
        (&["calibrate", "--targets", "nan.toml"], "not finite"),
        (&["calibrate", "--targets", "inf.toml"], "not finite"),
    ];
    let paper = include_str!("../../../data/paper-results.toml");
    std::fs::write(
        dir.path().join("nan.toml"),
        paper.replacen("values = [3.62]", "values = [nan]", 1),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("inf.toml"),
        paper.replacen("values = [3.62]", "values = [inf]", 1),
    )
    .unwrap();
    for (args, needle) in cases {
        let out = pamexo(args, dir.path());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(
            !dir.path().join("calibrated.toml").exists(),
            "{args:?} wrote output"
        );
    }
}

#[test]
fn reproduce_rejects_a_bad_reproduction_file_with_its_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let base = pamexo_scenario::presets::base();
    let bad = base.replacen(
        "[reproduction.mode2_5hz]\n",
        "[reproduction.mode2_5hz]\ncolour = 1\n",
        1,
    );
    std::fs::write(dir.path().join("bad.toml"), bad).unwrap();
    let out = pamexo(&["reproduce", "--scenario", "bad.toml"], dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("reproduction.mode2_5hz") && err.contains("colour"),
        "{err}"
    );
    assert!(!dir.path().join("pamexo-reproduction").exists());
    // a plain scenario without [reproduction] names what is missing
    let cut = base.find("[reproduction]").unwrap();
    let end = base.find("# ---- schedule ----").unwrap();
    std::fs::write(
        dir.path().join("plain.toml"),
        format!("{}{}", &base[..cut], &base[end..]),
    )
    .unwrap();
    let out = pamexo(&["reproduce", "--scenario", "plain.toml"], dir.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("[reproduction]"), "{err}");
}

#[test]
fn reproduce_rejects_a_search_file_that_is_not_a_calibration_report() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.json"), "{\"cost\": 1}").unwrap();
    let out = pamexo(
        &["reproduce", "--search", "s.json", "--no-evidence"],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("s.json") && err.contains("search"), "{err}");
    assert!(!dir.path().join("pamexo-reproduction").exists());
}

#[test]
fn calibrate_from_the_shipped_file_and_reproduce_its_output() {
    // a short search (the full one is the benchmark's): it must write a reproduction file that
    // `pamexo reproduce --scenario` reads, with the count the calibration reports
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(
        &[
            "calibrate",
            "--from-file",
            "--samples",
            "2",
            "--generations",
            "0",
            "--polish",
            "1",
            "--max-iterations",
            "1",
            "--out",
            "r.toml",
        ],
        dir.path(),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let within: usize = text
        .lines()
        .find(|l| l.contains(" rows within tolerance"))
        .and_then(|l| l.split_whitespace().next()?.parse().ok())
        .expect("the calibration reports its count");
    let out = pamexo(
        &["reproduce", "--scenario", "r.toml", "--no-evidence"],
        dir.path(),
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        said.starts_with(&format!("{within} of 41 values")),
        "{said} vs {within}"
    );
}

/// The reduced budget that `scripts/check-calibration.sh --quick` runs (the same arguments:
/// the files name the command that wrote them).
const QUICK: [&str; 13] = [
    "calibrate",
    "--samples",
    "6",
    "--generations",
    "2",
    "--polish",
    "1",
    "--max-iterations",
    "2",
    "--out",
    "quick.toml",
    "--report",
    "quick.json",
];

#[test]
fn the_reduced_budget_calibration_is_the_checked_in_one() {
    // a change that moves the calibration fails here until the shipped files are regenerated
    // (scripts/check-calibration.sh --write, and --quick --write for these), in the same commit
    let dir = tempfile::tempdir().unwrap();
    let mut threads = Vec::new();
    for n in ["1", "2"] {
        let sub = dir.path().join(n);
        std::fs::create_dir(&sub).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_pamexo"))
            .args(QUICK)
            .env("RAYON_NUM_THREADS", n)
            .current_dir(&sub)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        threads.push(sub);
    }
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    for (file, shipped) in [
        ("quick.toml", "calibration-quick.toml"),
        ("quick.json", "calibration-quick.json"),
    ] {
        let want = std::fs::read_to_string(data.join(shipped)).unwrap();
        for sub in &threads {
            let got = std::fs::read_to_string(sub.join(file)).unwrap();
            assert!(
                got == want,
                "{} differs from tests/data/{shipped}: regenerate with scripts/check-calibration.sh --quick --write\n{}",
                sub.join(file).display(),
                first_difference(&want, &got)
            );
        }
    }
}

fn first_difference(a: &str, b: &str) -> String {
    a.lines()
        .zip(b.lines())
        .enumerate()
        .find(|(_, (x, y))| x != y)
        .map_or("(one is a prefix of the other)".into(), |(i, (x, y))| {
            format!("line {}:\n- {x}\n+ {y}", i + 1)
        })
}
