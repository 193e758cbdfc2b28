//! End-to-end tests of the `pamexo` program.

use std::path::{Path, PathBuf};
mod common;

use common::{pamexo, stderr};

fn preset(name: &str, dir: &Path) -> String {
    let out = pamexo(&["preset", "show", name], dir);
    assert!(out.status.success());
    String::from_utf8(out.stdout).unwrap()
}

/// Writes the wrist-paper preset with `old` replaced by `new` to `file` in `dir`. An `old`
/// ending in " = " stands for the whole first line that starts with that key.
fn edited(dir: &Path, file: &str, old: &str, new: &str) -> PathBuf {
    let text = preset("wrist-paper", dir);
    let old = if old.ends_with(" = ") {
        text.lines()
            .find(|l| l.starts_with(old))
            .unwrap_or_else(|| panic!("preset lacks a line {old:?}"))
            .to_string()
    } else {
        old.to_string()
    };
    assert!(text.contains(&old), "preset lacks {old:?}");
    let path = dir.join(file);
    let edited = if old == "[schedule]" {
        // the whole schedule block is replaced
        format!("{}{new}\n", &text[..text.find("[schedule]").unwrap()])
    } else {
        text.replacen(&old, new, 1)
    };
    std::fs::write(&path, edited).unwrap();
    path
}

#[test]
fn simulate_a_preset_writes_a_trace_with_units_and_a_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::simulate_paper(dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let csv = std::fs::read_to_string(dir.path().join("t.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "time_s",
        "theta_fe_deg",
        "omega_fe_deg_per_s",
        "torque_fe_n_m",
        "force_difference_fe_n",
        "theta_ru_deg",
        "p_fe_ext_bar_abs",
        "force_fe_flex_n",
        "contraction_ru_uln_percent",
        "volume_ru_rad_ml",
        "mdot_fe_ext_g_per_s",
        "valve_fe_ext_state",
    ] {
        assert!(header.contains(&col), "missing column {col}");
    }
    let rows: Vec<&str> = lines.collect();
    // mode 1: discharge 1.5 s, hold, charge 1.5 s, settle 1 s; every 1 ms
    let preset = pamexo_scenario::parse(pamexo_scenario::presets::base(), "p").unwrap();
    let expected = (preset.simulation.end_time * 1e3 + 1e-9).floor() as usize + 1;
    assert_eq!(rows.len(), expected, "0..end every 1 ms");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("s.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"], "wrist-paper");
    assert_eq!(summary["rows"], expected);
    assert!(summary["integrator"]["accepted_steps"].as_u64().unwrap() > 10);
    let cols = summary["columns"].as_array().unwrap();
    assert_eq!(cols.len(), header.len() - 1);
    let theta = cols.iter().find(|c| c["name"] == "theta_fe_deg").unwrap();
    assert!(
        theta["min"].as_f64().unwrap() < -1.0,
        "the wrist moves towards flexion"
    );
    let p = cols
        .iter()
        .find(|c| c["name"] == "p_fe_ext_bar_abs")
        .unwrap();
    let p_min = p["min"].as_f64().unwrap();
    assert!(
        // (a vented muscle may end a pascal below atmosphere: the solver's tolerance)
        (0.9999..1.3).contains(&p_min),
        "the active muscle vents towards 1 bar abs: {p_min}"
    );
}

#[test]
fn every_preset_shown_runs_as_saved_and_gives_the_same_trace() {
    let dir = tempfile::tempdir().unwrap();
    let list = pamexo(&["presets"], dir.path());
    assert!(list.status.success());
    let names: Vec<String> = String::from_utf8(list.stdout)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().next().unwrap().to_string())
        .collect();
    assert!(names.len() >= 8 && names[0] == "wrist-paper");
    for name in &names {
        let file = dir.path().join(format!("{name}.toml"));
        std::fs::write(&file, preset(name, dir.path())).unwrap();
        let a = pamexo(
            &["simulate", name, "--out", &format!("{name}-a.csv")],
            dir.path(),
        );
        let b = pamexo(
            &[
                "simulate",
                file.to_str().unwrap(),
                "--out",
                &format!("{name}-b.csv"),
            ],
            dir.path(),
        );
        assert!(
            a.status.success() && b.status.success(),
            "{name}: {} {}",
            stderr(&a),
            stderr(&b)
        );
        let ta = std::fs::read(dir.path().join(format!("{name}-a.csv"))).unwrap();
        let tb = std::fs::read(dir.path().join(format!("{name}-b.csv"))).unwrap();
        assert!(ta == tb, "{name}: preset and saved file differ");
    }
}

#[test]
fn an_existing_output_is_kept_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.csv"), "precious").unwrap();
    let out = pamexo(
        &["simulate", "wrist-paper-ta0.3", "--out", "t.csv"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("t.csv: exists; pass --force"));
    assert_eq!(
        std::fs::read_to_string(dir.path().join("t.csv")).unwrap(),
        "precious"
    );
    let out = pamexo(
        &["simulate", "wrist-paper-ta0.3", "--out", "t.csv", "--force"],
        dir.path(),
    );
    assert!(out.status.success());
    assert!(std::fs::read_to_string(dir.path().join("t.csv"))
        .unwrap()
        .starts_with("time_s,"));
}

/// Each bad input: (file, old line, new line, text the error must contain).
const BAD: &[(&str, &str, &str, &[&str])] = &[
    ("neg-inertia.toml", "inertia_kg_m2 = ", "inertia_kg_m2 = -0.1", &["joints.fe.inertia_kg_m2", "-0.1", "must lie in [1e-7, 10]"]),
    ("vacuum.toml", "pressure_bar_abs = ", "pressure_bar_abs = -0.5", &["initial.pressure_bar_abs", "-0.5", "below vacuum"]),
    ("supply.toml", "supply_bar_abs = ", "supply_bar_abs = 0.5", &["environment.supply_bar_abs", "0.5", "must not be below the atmosphere"]),
    ("zero-conductance.toml", "discharge_effective_area_mm2 = ", "discharge_effective_area_mm2 = 0.0", &["valves.discharge_effective_area_mm2", "= 0", "zero conductance"]),
    ("flat-braid.toml", "rest_braid_angle_deg = ", "rest_braid_angle_deg = 60.0", &["muscle.rest_braid_angle_deg", "60", "54.7-degree limit"]),
    ("two-braids.toml", "rest_diameter_mm = ", "thread_length_m = 0.3", &["muscle", "thread_length_m, rest_braid_angle_deg", "give either"]),
    ("unknown-key.toml", "rest_diameter_mm = ", "rest_diametre_mm = 9.0", &["unknown field `rest_diametre_mm`", "line"]),
    ("wrong-type.toml", "rest_diameter_mm = ", "rest_diameter_mm = \"wide\"", &["muscle.rest_diameter_mm", "invalid type"]),
    ("scale.toml", "force_scale = ", "force_scale = 0.0", &["muscle.force_scale", "must lie in (0, 100]"]),
    ("unknown-muscle.toml", "active = [\"fe_ext\", \"ru_uln\"]", "active = [\"fe_ext\", \"biceps\"]", &["schedule.active[1]", "biceps", "fe_ext, fe_flex, ru_uln, ru_rad"]),
    ("tiny-step.toml", "method = \"auto\"", "method = \"rk4\"\nfixed_step_ms = 1e-6", &["solver.fixed_step_ms", "1e-6", "at most 1e9"]),
    ("tinier-step.toml", "method = \"auto\"", "method = \"rk4\"\nfixed_step_ms = 1e-300", &["solver.fixed_step_ms", "at most 1e9"]),
    ("rows.toml", "output_interval_ms = 1.0", "output_interval_ms = 0.0001", &["simulation.output_interval_ms", "0.0001", "at most 5e6"]),
    ("schedule-type.toml", "actuation_time_s = ", "actuation_time_s = \"fast\"", &["schedule.actuation_time_s", "invalid type"]),
    (
        "blocked-extra.toml",
        "[schedule]",
        "[schedule]\nkind = \"blocked\"\nactive = [\"fe_ext\"]",
        &["schedule.active", "unknown field"],
    ),
    (
        "backwards.toml",
        "[schedule]",
        "[schedule]\nkind = \"timeline\"\n[[schedule.entries]]\ntime_s = 0.0\nvalves = { fe_ext = \"exhaust\" }\n[[schedule.entries]]\ntime_s = 2.0\nvalves = { fe_ext = \"block\" }\n[[schedule.entries]]\ntime_s = 1.0\nvalves = { fe_ext = \"charge\" }",
        &["schedule.entries[2].time_s", "= 1", "must not go backwards"],
    ),
];

#[test]
fn bad_scenarios_fail_with_the_file_key_value_and_range_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for (file, old, new, expect) in BAD {
        let path = edited(dir.path(), file, old, new);
        let out = pamexo(
            &[
                "simulate",
                path.to_str().unwrap(),
                "--out",
                "bad.csv",
                "--summary",
                "bad.json",
            ],
            dir.path(),
        );
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{file}: {err}");
        assert!(
            err.contains(file),
            "{file}: the error names the file: {err}"
        );
        for e in *expect {
            assert!(err.contains(e), "{file}: expected {e:?} in: {err}");
        }
        assert!(
            !dir.path().join("bad.csv").exists() && !dir.path().join("bad.json").exists(),
            "{file}: no output"
        );
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".pamexo-"))
        .collect();
    assert!(leftovers.is_empty(), "no temporary files left");
}

#[test]
fn a_missing_file_or_preset_and_bad_usage_exit_with_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["simulate", "no-such-thing", "--out", "x.csv"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("no such file, and no such preset"));
    let out = pamexo(&["preset", "show", "nope"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    let out = pamexo(&["simulate"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    let out = pamexo(
        &["simulate", "wrist-paper", "--out", "missing-dir/x.csv"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("does not exist"));
}

/// Regression: results were written through private temporary files and kept their 0600 mode.
#[cfg(unix)]
#[test]
fn output_files_are_ordinary_readable_files() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(
        &["simulate", "wrist-paper-ta0.3", "--out", "t.csv"],
        dir.path(),
    );
    assert!(out.status.success());
    let mode = std::fs::metadata(dir.path().join("t.csv"))
        .unwrap()
        .permissions()
        .mode()
        & 0o777;
    assert_eq!(mode, 0o644);
    let out = pamexo(&["identify", "--law", "sarosi", "--out", "fit"], dir.path());
    assert!(out.status.success());
    let mode = std::fs::metadata(dir.path().join("fit"))
        .unwrap()
        .permissions()
        .mode()
        & 0o777;
    assert_eq!(mode, 0o755);
}

#[test]
fn two_outputs_naming_one_file_and_special_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(
        &[
            "simulate",
            "wrist-paper",
            "--out",
            "t.csv",
            "--summary",
            "./t.csv",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("name the same file"),
        "{}",
        stderr(&out)
    );
    assert!(!dir.path().join("t.csv").exists());
    #[cfg(unix)]
    {
        std::fs::write(dir.path().join("precious.csv"), "precious").unwrap();
        std::os::unix::fs::symlink("precious.csv", dir.path().join("link.csv")).unwrap();
        let out = pamexo(
            &["simulate", "wrist-paper", "--out", "link.csv", "--force"],
            dir.path(),
        );
        assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
        assert!(
            stderr(&out).contains("not a regular file"),
            "{}",
            stderr(&out)
        );
        assert!(std::fs::symlink_metadata(dir.path().join("link.csv"))
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(
            std::fs::read_to_string(dir.path().join("precious.csv")).unwrap(),
            "precious"
        );
    }
}

#[test]
fn the_stiff_and_automatic_methods_integrate_the_exact_law_and_agree_with_dopri5() {
    let dir = tempfile::tempdir().unwrap();
    let text = preset("wrist-paper-mode2-0.5hz", dir.path())
        .replace("regularisation = \"linear\"", "regularisation = \"off\"");
    let mut angles = Vec::new();
    for method in ["dopri5", "auto", "rodas4"] {
        let file = format!("{method}.toml");
        std::fs::write(
            dir.path().join(&file),
            text.replace("method = \"auto\"", &format!("method = \"{method}\"")),
        )
        .unwrap();
        let out = pamexo(
            &["simulate", &file, "--out", &format!("{method}.csv")],
            dir.path(),
        );
        assert!(out.status.success(), "{method}: {}", stderr(&out));
        let csv = std::fs::read_to_string(dir.path().join(format!("{method}.csv"))).unwrap();
        let theta: Vec<f64> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        angles.push(theta);
    }
    let range = angles[0].iter().cloned().fold(f64::MIN, f64::max)
        - angles[0].iter().cloned().fold(f64::MAX, f64::min);
    assert!(range > 1.0);
    for (m, a) in ["auto", "rodas4"].iter().zip(&angles[1..]) {
        assert_eq!(a.len(), angles[0].len());
        let worst = a
            .iter()
            .zip(&angles[0])
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(worst / range < 1e-5, "{m}: {worst} deg of {range}");
    }
}

#[test]
fn force_swaps_a_results_folder_whole_and_never_replaces_what_pamexo_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["identify", "--out", "fit"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let files = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let first = files(&dir.path().join("fit"));
    // a second run with --force replaces pamexo's own results
    let out = pamexo(&["identify", "--out", "fit", "--force"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(files(&dir.path().join("fit")), first);
    // a file pamexo did not write is refused, and nothing changes
    std::fs::write(dir.path().join("fit").join("notes.txt"), "mine").unwrap();
    let out = pamexo(&["identify", "--out", "fit", "--force"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("\"notes.txt\""), "{}", stderr(&out));
    assert_eq!(
        std::fs::read_to_string(dir.path().join("fit").join("notes.txt")).unwrap(),
        "mine"
    );
    // no temporary or set-aside folder is left beside it
    assert!(
        files(dir.path()).iter().all(|f| !f.starts_with('.')),
        "{:?}",
        files(dir.path())
    );
    // a symbolic link to a results folder stays a link; the real folder gets the results
    #[cfg(unix)]
    {
        std::fs::remove_file(dir.path().join("fit").join("notes.txt")).unwrap();
        std::os::unix::fs::symlink("fit", dir.path().join("link")).unwrap();
        let out = pamexo(&["identify", "--out", "link", "--force"], dir.path());
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(std::fs::symlink_metadata(dir.path().join("link"))
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(files(&dir.path().join("fit")), first);
    }
    // a session refuses a folder with foreign files too
    let out = pamexo(&["session", "--out", "fit", "--force"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("which a session would not write"),
        "{}",
        stderr(&out)
    );
}

#[cfg(unix)]
#[test]
fn an_interrupted_command_exits_with_128_plus_the_signal_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let child = common::spawn(
        &["calibrate", "--out", "c.toml", "--threads", "1"],
        dir.path(),
    );
    std::thread::sleep(std::time::Duration::from_millis(1500));
    terminate_and_check_nothing_left(child, dir.path(), "no result was replaced");
}

/// Sends SIGTERM to `child`, then checks its exit (143), that its stderr says `said`, and that
/// `dir` is empty.
#[cfg(unix)]
fn terminate_and_check_nothing_left(child: std::process::Child, dir: &std::path::Path, said: &str) {
    // SAFETY: kill(2) on the child's own pid with a valid signal number
    assert_eq!(
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) },
        0
    );
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(143), "{}", stderr(&out));
    assert!(stderr(&out).contains(said), "{}", stderr(&out));
    let left: Vec<_> = std::fs::read_dir(dir).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
}

#[cfg(unix)]
#[test]
fn an_interruption_while_results_are_written_removes_them_and_exits_with_128_plus_the_signal() {
    // reproduce fills a temporary folder beside its target for seconds: SIGTERM once it exists
    let dir = tempfile::tempdir().unwrap();
    let mut child = common::spawn(&["reproduce", "--out", "rep"], dir.path());
    let staged = || {
        std::fs::read_dir(dir.path()).unwrap().any(|e| {
            e.unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(".pamexo-")
        })
    };
    let started = std::time::Instant::now();
    while !staged() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "finished before it staged"
        );
        assert!(started.elapsed().as_secs() < 300, "never staged");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    terminate_and_check_nothing_left(
        child,
        dir.path(),
        "1 temporary file(s) removed; no result was replaced",
    );
}

#[test]
fn the_templates_print_files_the_commands_accept() {
    let dir = tempfile::tempdir().unwrap();
    for (args, file) in [
        (vec!["request", "show"], "r.toml"),
        (vec!["patient", "show", "stiff"], "p.toml"),
        (vec!["protocol", "show"], "s.toml"),
    ] {
        let out = pamexo(&args, dir.path());
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        assert!(!out.stdout.is_empty());
        std::fs::write(dir.path().join(file), &out.stdout).unwrap();
    }
    let out = pamexo(
        &[
            "plan",
            "--target",
            "r.toml",
            "--patient",
            "p.toml",
            "--plans",
            "1",
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out = pamexo(&["patient", "show", "nobody"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("passive, stiff, healthy"),
        "{}",
        stderr(&out)
    );
    // the protocol template is the session's default: it parses as a protocol
    pamexo_therapy::session::Protocol::parse(
        &std::fs::read_to_string(dir.path().join("s.toml")).unwrap(),
        "s.toml",
        Some(dir.path()),
    )
    .unwrap();
}
