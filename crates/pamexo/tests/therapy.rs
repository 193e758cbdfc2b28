//! End-to-end tests of `pamexo plan` and `pamexo session`.

mod common;

use common::{pamexo, stderr};

#[test]
fn plan_and_session_run_on_the_shipped_examples_with_no_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["plan", "--out", "plans.json"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("| 1 | mode"), "{text}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("plans.json")).unwrap())
            .unwrap();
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
    assert_eq!(trip["kind"], "model_mismatch");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(s.join("summary.json")).unwrap()).unwrap();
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
        assert_eq!(out.status.code(), Some(2), "{name}: {}", stderr(&out));
        for e in *expect {
            assert!(
                stderr(&out).contains(e),
                "{name}: expected {e:?} in {}",
                stderr(&out)
            );
        }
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
        assert_eq!(out.status.code(), Some(2), "{name}: {}", stderr(&out));
        for e in *expect {
            assert!(
                stderr(&out).contains(e),
                "{name}: expected {e:?} in {}",
                stderr(&out)
            );
        }
        assert!(!dir.path().join("s").exists());
    }
}
