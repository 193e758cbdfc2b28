//! End-to-end tests of `pamexo identify`.

mod common;

use common::{pamexo, stderr};

#[test]
fn identify_runs_on_the_shipped_map_with_no_other_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["identify"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let res = dir.path().join("pamexo-identification");
    for f in [
        "fit.toml",
        "fit.json",
        "summary.md",
        "fit-sarosi.svg",
        "fit-sarosi.png",
        "residuals-sarosi.png",
        "fit-chou-hannaford.svg",
        "residuals-tondu-lopez.svg",
    ] {
        assert!(res.join(f).is_file(), "missing {f}");
    }
    let png = std::fs::read(res.join("fit-sarosi.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(res.join("residuals-sarosi.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("contraction (%)"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("fit.json")).unwrap()).unwrap();
    let laws = json["laws"].as_array().unwrap();
    assert_eq!(laws.len(), 3);
    for key in [
        "rmse",
        "max_error",
        "r",
        "r2",
        "aic",
        "points",
        "starts_at_best",
    ] {
        assert!(laws.iter().all(|l| !l[key].is_null()), "{key}");
    }
    let sarosi = &laws[0];
    assert_eq!(sarosi["law"], "sarosi");
    assert!(sarosi["r2"].as_f64().unwrap() >= 0.999);
    assert_eq!(sarosi["coefficients"].as_array().unwrap().len(), 6);
    assert!(sarosi["coefficients"][0]["ci95"].is_array());
    // stdout is the Markdown summary
    let md = String::from_utf8(out.stdout).unwrap();
    assert!(md.contains("| sarosi |") && md.contains("Lowest AIC: sarosi"));
    // a second run refuses to write into the non-empty directory
    let again = pamexo(&["identify"], dir.path());
    assert_eq!(again.status.code(), Some(2));
    assert!(stderr(&again).contains("pass --force"));
}

#[test]
fn fit_toml_pastes_into_a_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["identify", "--law", "sarosi", "--out", "fit"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let fit = std::fs::read_to_string(dir.path().join("fit/fit.toml")).unwrap();
    let block: String = fit
        .lines()
        .skip_while(|l| !l.starts_with("[muscle.sarosi]"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(block.contains("a = "), "{fit}");
    let preset =
        String::from_utf8(pamexo(&["preset", "show", "wrist-paper"], dir.path()).stdout).unwrap();
    let start = preset.find("[muscle.sarosi]").unwrap();
    let end = preset[start..].find("\n[valves]").unwrap() + start;
    let scenario = format!("{}{}\n{}", &preset[..start], block, &preset[end..]);
    std::fs::write(dir.path().join("s.toml"), scenario).unwrap();
    let run = pamexo(&["simulate", "s.toml", "--out", "t.csv"], dir.path());
    assert!(run.status.success(), "{}", stderr(&run));
}

/// (file name, CSV text, expected fragments of the error)
const BAD: &[(&str, &str, &[&str])] = &[
    ("missing.csv", "pressure_kpa,force_n\n100,5\n", &["missing.csv:1", "missing a contraction"]),
    ("unknown.csv", "pressure_kpa,contraction,force_N\n100,0.1,5\n", &["unknown.csv:1", "missing the force_n column"]),
    ("metres.csv", "# nominal_length_m = 0.25\npressure_bar,length_mm,force_n\n2,0.2,10\n", &["metres.csv:3", "length_mm", "is the unit of the column right"]),
    ("cell.csv", "pressure_kpa,contraction,force_n\n100,0.1,5\n200,abc,5\n", &["cell.csv:3", "contraction", "\"abc\" is not a number"]),
    ("nan.csv", "pressure_kpa,contraction,force_n\n100,0.1,NaN\n", &["nan.csv:2", "force_n", "not finite"]),
    ("inf.csv", "pressure_kpa,contraction,force_n\ninf,0.1,3\n", &["inf.csv:2", "pressure_kpa", "not finite"]),
    ("negative.csv", "pressure_kpa,contraction,force_n\n100,0.1,-3\n", &["negative.csv:2", "force_n", "negative"]),
    ("range.csv", "pressure_kpa,contraction_percent,force_n\n100,120,3\n", &["range.csv:2", "contraction_percent", "outside [0, 1)"]),
    ("few.csv", "pressure_kpa,contraction,force_n\n100,0,3\n200,0.1,4\n300,0.2,5\n400,0.05,9\n", &["few.csv", "sarosi", "4 points", "for 6 coefficients"]),
    ("flat.csv", "pressure_kpa,contraction,force_n\n100,0.1,3\n200,0.1,4\n300,0.2,5\n", &["flat.csv", "2 contraction level(s)"]),
    ("single.csv", "pressure_kpa,contraction,force_n\n300,0,100\n300,0.05,60\n300,0.1,30\n300,0.15,10\n300,0.02,80\n300,0.07,50\n300,0.12,20\n", &["single.csv", "not identifiable", "single pressure level (300 kPa)", "a and b"]),
];

#[test]
fn bad_data_fail_with_the_line_and_column_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text, expect) in BAD {
        std::fs::write(dir.path().join(name), text).unwrap();
        let out = pamexo(
            &["identify", name, "--law", "sarosi", "--out", "res"],
            dir.path(),
        );
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        for e in *expect {
            assert!(err.contains(e), "{name}: expected {e:?} in {err}");
        }
        assert!(
            !dir.path().join("res").exists(),
            "{name}: no output directory"
        );
    }
    let leftovers = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".pamexo-"))
        .count();
    assert_eq!(leftovers, 0);
}

#[test]
fn bad_arguments_exit_with_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["identify", "--law", "hooke"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--law \"hooke\""));
    let out = pamexo(&["identify", "--starts", "0"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    let out = pamexo(&["identify", "no-such.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("no-such.csv: cannot read"));
}
