//! End-to-end tests of `pamexo plan` and `pamexo session`.

mod common;

use common::{pamexo, read_json, stderr};

#[test]
fn plan_and_session_run_on_the_shipped_examples_with_no_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["plan", "--out", "plans.json"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("| 1 | mode"), "{text}");
    let json: serde_json::Value = read_json(&dir.path().join("plans.json"));
    assert_eq!(json["feasible"], true);
    assert!(!json["plans"].as_array().unwrap().is_empty());

    let out = pamexo(&["session"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let s = dir.path().join("pamexo-session");
    let events = std::fs::read_to_string(s.join("events.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = events
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines.iter().any(|e| e["event"] == "fault_injected"));
    let trip = lines
        .iter()
        .find(|e| e["event"] == "trip")
        .expect("the example's leak trips the supervisor");
    assert_eq!(trip["kind"], "pressure_mismatch");
    assert_eq!(trip["reaction"], "vent");
    let text = String::from_utf8(out.stdout.clone()).unwrap();
    assert!(
        text.trim_end().ends_with("no limit breached"),
        "the last line says whether a limit was breached: {text}"
    );
    let summary: serde_json::Value = read_json(&s.join("summary.json"));
    assert_eq!(summary["completed"], false);
    assert!(
        summary["peak_torque_n_m"].as_f64().unwrap()
            < summary["torque_limit_n_m"].as_f64().unwrap()
    );
    let trace = std::fs::read_to_string(s.join("trace.csv")).unwrap();
    assert!(trace
        .lines()
        .next()
        .unwrap()
        .starts_with("time_s,exercise,repetition,theta_fe_deg"));
    assert!(trace.lines().count() > 1000);
}

#[test]
fn bad_profiles_and_protocols_name_the_key_and_range() {
    let dir = tempfile::tempdir().unwrap();
    let profile = include_str!("../../pamexo-therapy/profiles/passive.toml");
    let cases: &[(&str, String, &[&str])] = &[
        (
            "torque.toml",
            profile.replace("torque_limit_n_m = 4.0 ", "torque_limit_n_m = 6.0 "),
            &["torque.toml: patient.torque_limit_n_m = 6", "(0, 4]"],
        ),
        (
            "range.toml",
            profile.replace("radial = 15.0", "radial = 80.0"),
            &["patient.range_deg.radial = 80", "(0, 45]"],
        ),
        (
            "unknown.toml",
            profile.replace("[patient.fe]", "colour = 1\n[patient.fe]"),
            &["unknown field `colour`"],
        ),
    ];
    for (name, text, expect) in cases {
        std::fs::write(dir.path().join(name), text).unwrap();
        let out = pamexo(&["plan", "--patient", name], dir.path());
        common::assert_refused(&out, name, expect);
    }
    let protocol = include_str!("../../pamexo-therapy/profiles/protocol-example.toml");
    let cases: &[(&str, String, &[&str])] = &[
        (
            "p1.toml",
            protocol.replace("muscle = \"fe_ext\"", "muscle = \"biceps\""),
            &[
                "fault[0].muscle = \"biceps\"",
                "fe_ext, fe_flex, ru_uln, ru_rad",
            ],
        ),
        (
            "p2.toml",
            protocol.replace("p_init_bar_abs = 6.0", "p_init_bar_abs = 9.0"),
            &["exercise[1].mode2.p_init_bar_abs = 9", "(1, 6]"],
        ),
        (
            "p3.toml",
            protocol.replace("kind = \"leak\"", "kind = \"earthquake\""),
            &["fault[0].kind = \"earthquake\""],
        ),
        (
            "p4.toml",
            protocol.replace("period_ms = 1.0", "period_ms = -1.0"),
            &["session.period_ms = -1"],
        ),
        (
            "p5.toml",
            protocol.replace("profile = \"passive\"", "profile = \"nobody\""),
            &["session.profile = \"nobody\""],
        ),
    ];
    for (name, text, expect) in cases {
        std::fs::write(dir.path().join(name), text).unwrap();
        let out = pamexo(&["session", name, "--out", "s"], dir.path());
        common::assert_refused(&out, name, expect);
        assert!(!dir.path().join("s").exists());
    }
}

/// Starts a real-time session, sends `signal` half a second after it started, waits for the
/// exit.
fn interrupted(signal: i32) -> (std::process::Output, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let protocol = include_str!("../../pamexo-therapy/profiles/protocol-example.toml")
        .replace("pacing = \"fast\"", "pacing = \"realtime\"");
    std::fs::write(dir.path().join("rt.toml"), protocol).unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args(["session", "rt.toml", "--out", "s"])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // wait until the session runs (planning comes first), then let it run half a second
    let events = dir.path().join("s").join("events.jsonl");
    for _ in 0..600 {
        if std::fs::read_to_string(&events).is_ok_and(|e| e.contains("repetition_start")) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    std::thread::sleep(std::time::Duration::from_millis(500));
    // SAFETY: kill(2) on the child's own pid with a valid signal number
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    assert_eq!(rc, 0);
    (child.wait_with_output().unwrap(), dir)
}

#[test]
fn sigint_and_sigterm_command_the_safe_state_flush_the_logs_and_exit_128_plus_the_signal() {
    for (name, signal, code) in [("INT", libc::SIGINT, 130), ("TERM", libc::SIGTERM, 143)] {
        let (out, dir) = interrupted(signal);
        assert_eq!(out.status.code(), Some(code), "{}", stderr(&out));
        let s = dir.path().join("s");
        let events: Vec<serde_json::Value> = std::fs::read_to_string(s.join("events.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert!(events
            .iter()
            .any(|e| e["event"] == "interrupted" && e["signal"] == format!("SIG{name}")));
        let trip = events.iter().find(|e| e["event"] == "trip").unwrap();
        assert_eq!(trip["kind"], "interrupted");
        assert_eq!(events.last().unwrap()["event"], "session_end");
        // the trace holds the run up to the signal and the held safe state after it
        let trace = std::fs::read_to_string(s.join("trace.csv")).unwrap();
        let last = trace.lines().last().unwrap();
        assert!(last.ends_with(",1,vent"), "{last}");
        assert!(trace.lines().count() > 500);
        // no hidden temporary file anywhere
        for d in [dir.path(), s.as_path()] {
            for e in std::fs::read_dir(d).unwrap() {
                let name = e.unwrap().file_name().to_string_lossy().into_owned();
                assert!(
                    !name.starts_with('.'),
                    "hidden file {name} left in {}",
                    d.display()
                );
            }
        }
        assert!(s.join("summary.json").exists());
        // the report is drawn from what was recorded, the interruption marked on it
        let report = std::fs::read_to_string(s.join("report.html")).unwrap();
        assert!(
            report.contains(&format!("SIG{name}")),
            "the interruption is in the report"
        );
        assert!(report.matches("<figure class=\"fig\"").count() >= 4);
    }
}

#[test]
fn a_killed_session_leaves_its_log_up_to_the_last_flush() {
    let (out, dir) = interrupted(libc::SIGKILL);
    assert_eq!(out.status.code(), None, "killed by the signal");
    let s = dir.path().join("s");
    let events = std::fs::read_to_string(s.join("events.jsonl")).unwrap();
    assert!(events.contains("repetition_start"), "{events}");
    let trace = std::fs::read_to_string(s.join("trace.csv")).unwrap();
    // 0.5 s of real-time pacing: several flushes of 100 rows each
    assert!(
        trace.lines().count() > 300,
        "{} lines",
        trace.lines().count()
    );
    assert!(!s.join("summary.json").exists());
}

#[test]
fn an_infeasible_plan_names_its_binding_cause_once_and_writes_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["request", "show"], dir.path());
    let text = String::from_utf8(out.stdout)
        .unwrap()
        .replace("angle_deg = 5.0", "angle_deg = 40.0");
    std::fs::write(dir.path().join("far.toml"), text).unwrap();
    let out = pamexo(
        &["plan", "--target", "far.toml", "--out", "plan.json"],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("the plant's capacity, not a limit"), "{err}");
    assert_eq!(err.matches("infeasible").count(), 1, "{err}");
    assert!(!dir.path().join("plan.json").exists());
}

#[test]
fn a_session_tells_faults_and_trips_on_stderr_as_they_are_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["session", "--out", "s"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    let fault = err
        .find("fault injected: leak of 0.200 mm² on fe_ext")
        .expect(&err);
    let trip = err.find("SAFE STATE (pressure_mismatch)").expect(&err);
    assert!(fault < trip, "{err}");
}

/// One sign convention everywhere (docs/model.md: extension and ulnar deviation positive): the
/// plan's peak angle, the session's trace and its summary give the same move the same sign.
#[test]
fn the_same_move_has_the_same_sign_in_the_plan_the_trace_and_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    for (direction, dof, column, sign) in [
        ("flexion", "fe", "theta_fe_deg", -1.0),
        ("ulnar", "ru", "theta_ru_deg", 1.0),
    ] {
        let request = format!(
            "[request]\ndirection = \"{direction}\"\nangle_deg = 5.0\ntolerance_deg = 1.0\n"
        );
        std::fs::write(dir.path().join("r.toml"), &request).unwrap();
        let plan_file = format!("plan-{direction}.json");
        let out = pamexo(
            &["plan", "--target", "r.toml", "--out", &plan_file],
            dir.path(),
        );
        assert!(out.status.success(), "{}", stderr(&out));
        let plans: serde_json::Value = read_json(&dir.path().join(&plan_file));
        let top = &plans["plans"][0];
        assert_eq!(top["dof"], dof);
        let planned = top["peak_angle_deg"].as_f64().unwrap();
        assert!(planned * sign > 4.0, "{direction}: plan says {planned}");

        let protocol = format!(
            "[session]\nprofile = \"passive\"\n\n[[exercise]]\nname = \"move\"\nrequest = {{ direction = \"{direction}\", angle_deg = 5.0, tolerance_deg = 1.0 }}\n"
        );
        std::fs::write(dir.path().join("p.toml"), protocol).unwrap();
        let session = format!("session-{direction}");
        let out = pamexo(&["session", "p.toml", "--out", &session], dir.path());
        assert!(out.status.success(), "{}", stderr(&out));
        let s = dir.path().join(&session);
        let trace = std::fs::read_to_string(s.join("trace.csv")).unwrap();
        let mut lines = trace.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let j = header.iter().position(|h| *h == column).unwrap();
        let extreme = lines
            .map(|l| l.split(',').nth(j).unwrap().parse::<f64>().unwrap())
            .fold(0.0f64, |m, a| if a * sign > m * sign { a } else { m });
        let summary: serde_json::Value = read_json(&s.join("summary.json"));
        let range = &summary["range_deg"][dof];
        let reached = if sign < 0.0 { &range[0] } else { &range[1] };
        let reached = reached.as_f64().unwrap();
        // the same move: the same sign and, run on the same plant, nearly the same angle
        for (what, v) in [("trace", extreme), ("summary", reached)] {
            assert!(
                v * planned > 0.0 && (v - planned).abs() < 0.3,
                "{direction}: plan {planned}, {what} {v}"
            );
        }
    }
}

/// A plan or a simulation on the radial/ulnar DOF of the shipped plant warns once, with the
/// factor the reproduction measured; one on flexion/extension alone does not.
#[test]
fn the_radial_ulnar_dof_is_flagged_where_the_reproduction_misses_it() {
    let dir = tempfile::tempdir().unwrap();
    for (direction, warns) in [("ulnar", true), ("flexion", false)] {
        let request = format!(
            "[request]\ndirection = \"{direction}\"\nangle_deg = 5.0\ntolerance_deg = 1.0\n"
        );
        std::fs::write(dir.path().join("r.toml"), &request).unwrap();
        let out = pamexo(&["plan", "--target", "r.toml"], dir.path());
        assert!(out.status.success(), "{}", stderr(&out));
        let err = stderr(&out);
        let n = err.matches("warning: radial/ulnar").count();
        assert_eq!(n, usize::from(warns), "{direction}: {err}");
        if warns {
            assert!(err.contains("times the paper's"), "{err}");
            assert!(err.contains("docs/reproduction.md"), "{err}");
        }
    }
    let out = common::simulate_paper(dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: serde_json::Value = read_json(&dir.path().join("s.json"));
    let warnings = summary["warnings"].as_array().unwrap();
    assert_eq!(
        warnings
            .iter()
            .filter(|w| w.as_str().unwrap().starts_with("radial/ulnar"))
            .count(),
        1,
        "{warnings:?}"
    );
}

/// A protocol of 3,300 s of plant time (under the one-hour bound) at a 10 ms period: its dry
/// run takes minutes.
const LONG: &str = r#"
[session]
profile = "healthy"
period_ms = 10
pacing = "fast"
precharge_s = 1.0
settle_s = 1.0

[[exercise]]
name = "flex"
mode1 = { direction = "flexion", p_init_bar_abs = 6.0, actuation_time_s = 0.5, hold_time_s = 1.0 }
repetitions = 300
rest_s = 0.5

[[exercise]]
name = "swing"
mode2 = { direction = "radial", p_init_bar_abs = 3.0, frequency_hz = 0.5, cycles = 3 }
repetitions = 300
rest_s = 0.5
"#;

#[test]
fn sigint_and_sigterm_end_the_dry_run_within_a_second_and_nothing_is_written() {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("long.toml"), LONG).unwrap();
        let mut child = common::spawn(&["session", "long.toml", "--out", "s"], dir.path());
        // the checks take well under a second; the dry run then runs for minutes
        std::thread::sleep(std::time::Duration::from_millis(1500));
        assert!(child.try_wait().unwrap().is_none(), "still in the dry run");
        // SAFETY: kill(2) on the child's own pid with a valid signal number
        assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, signal) }, 0);
        let sent = std::time::Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(
                sent.elapsed() < std::time::Duration::from_secs(5),
                "signal {signal} not honoured within 5 s"
            );
            std::thread::sleep(std::time::Duration::from_millis(10));
        };
        let took = sent.elapsed();
        let out = child.wait_with_output().unwrap();
        assert_eq!(status.code(), Some(128 + signal), "{}", stderr(&out));
        assert!(took < std::time::Duration::from_secs(1), "took {took:?}");
        assert!(
            stderr(&out).contains("during the dry run"),
            "{}",
            stderr(&out)
        );
        assert!(!dir.path().join("s").exists(), "nothing is written");
    }
}

#[test]
fn a_protocol_a_device_cannot_run_is_refused_before_anything_starts() {
    // the example device has no regulator: one P_init per protocol
    let dir = tempfile::tempdir().unwrap();
    let two = r#"
[session]
profile = "passive"
period_ms = 1.0
pacing = "realtime"

[[exercise]]
name = "m1"
mode1 = { direction = "flexion", p_init_bar_abs = 6.0, actuation_time_s = 0.5, hold_time_s = 1.0 }

[[exercise]]
name = "m2"
mode2 = { direction = "extension", p_init_bar_abs = 3.0, frequency_hz = 0.5, cycles = 2 }
"#;
    std::fs::write(dir.path().join("two.toml"), two).unwrap();
    // nothing listens at this address: the refusal must come before any connection
    let out = pamexo(
        &[
            "session",
            "two.toml",
            "--device",
            "example",
            "--address",
            "127.0.0.1:9",
            "--out",
            "s",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let e = stderr(&out);
    assert!(
        e.contains("exercise[1] (\"m2\") starts at P_init 3.00 bar abs")
            && e.contains("supply.regulator_register"),
        "{e}"
    );
    assert!(!e.contains("connecting"), "{e}");
    assert!(!dir.path().join("s").exists());
}

#[test]
fn a_request_that_cannot_be_planned_is_named_as_the_file_gives_it() {
    let dir = tempfile::tempdir().unwrap();
    let protocol = include_str!("../../pamexo-therapy/profiles/protocol-example.toml").replace(
        "request = { direction = \"flexion\", angle_deg = 5.0, tolerance_deg = 1.0 }",
        "request = { direction = \"flexion\", angle_deg = 55.0, tolerance_deg = 1.0 }",
    );
    std::fs::write(dir.path().join("far.toml"), protocol).unwrap();
    let out = pamexo(&["session", "far.toml", "--out", "s"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let e = stderr(&out);
    assert!(
        e.contains("exercise[0].request = { ")
            && e.contains("angle_deg = 55.0")
            && e.contains("direction = \"flexion\"")
            && e.contains("cannot be planned"),
        "{e}"
    );
    assert!(!e.contains("= -:"), "{e}");
}
