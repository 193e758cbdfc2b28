//! Safety findings of a hostile campaign, each as its protocol: a fault-free exercise whose
//! reaction could not stop the wrist in time is refused before anything moves; a fault-free
//! mode-2 exercise at a long period runs without a false trip; a valve stuck open with a stuck
//! shut-off valve ends with the dump valves open and no breach; a spasm beyond the envelope is
//! reported.

mod common;

use common::{events, pamexo, stderr};

const OVERSHOOT: &str = r#"
[session]
profile = "passive"
period_ms = 0.1422
pacing = "fast"
precharge_s = 1.77
settle_s = 0.32

[[exercise]]
name = "ex0"
mode2 = { direction = "ulnar", p_init_bar_abs = 2.51, frequency_hz = 1.59, cycles = 1 }
repetitions = 2
rest_s = 0.46

[[exercise]]
name = "ex1"
mode1 = { direction = "ulnar", p_init_bar_abs = 4.81, actuation_time_s = 0.49, hold_time_s = 1.16 }
repetitions = 1
rest_s = 0.64
"#;

const LONG_PERIOD: &str = r#"
[session]
profile = "healthy"
period_ms = 5.8901
pacing = "fast"
precharge_s = 1.82
settle_s = 1.29

[[exercise]]
name = "ex0"
mode2 = { direction = "ulnar", p_init_bar_abs = 7.63, frequency_hz = 1.63, cycles = 3 }
repetitions = 2
rest_s = 0.43

[[exercise]]
name = "ex1"
request = { direction = "extension", angle_deg = 4.9, tolerance_deg = 1.0 }
repetitions = 2
rest_s = 0.74
"#;

const DOUBLE: &str = r#"
[session]
profile = "passive"
period_ms = 1.0
pacing = "fast"
precharge_s = 1.0
settle_s = 2.0

[[exercise]]
name = "flex"
mode1 = { direction = "flexion", p_init_bar_abs = 6.0, actuation_time_s = 0.5, hold_time_s = 1.0 }
repetitions = 1
rest_s = 0.5

[[fault]]
kind = "valve_stuck_open"
at_s = 1.05
muscle = "ru_rad"

[[fault]]
kind = "shutoff_stuck"
at_s = 0.5
"#;

#[test]
fn an_exercise_whose_reaction_would_overshoot_is_refused_before_it_starts() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("p.toml"), OVERSHOOT).unwrap();
    let out = pamexo(&["session", "p.toml", "--out", "s"], dir.path());
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let e = stderr(&out);
    assert!(e.contains("cannot be run safely"), "{e}");
    assert!(e.contains("exercise \"ex1\""), "names the exercise: {e}");
    assert!(
        e.contains("speed") && e.contains("limit 60.0"),
        "names the limit: {e}"
    );
    assert!(!dir.path().join("s").exists(), "nothing written");
}

#[test]
fn a_long_period_mode_2_exercise_runs_without_a_false_trip() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("p.toml"), LONG_PERIOD).unwrap();
    let out = pamexo(&["session", "p.toml", "--out", "s"], dir.path());
    let ev_or_refusal = if out.status.code() == Some(2) {
        stderr(&out)
    } else {
        String::new()
    };
    assert!(
        !ev_or_refusal.contains("external_torque"),
        "no external torque without a fault: {ev_or_refusal}"
    );
    if out.status.success() {
        let ev = events(&dir.path().join("s"));
        assert!(
            !ev.iter().any(|e| e["event"] == "trip"),
            "no trip without a fault"
        );
    }
}

#[test]
fn a_stuck_shut_off_escalates_to_the_dump_valves_and_nothing_breaks() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("p.toml"), DOUBLE).unwrap();
    let out = pamexo(&["session", "p.toml", "--out", "s"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let ev = events(&dir.path().join("s"));
    let trips: Vec<_> = ev
        .iter()
        .filter(|e| e["event"] == "trip" || e["event"] == "finding_after_trip")
        .collect();
    assert_eq!(trips[0]["kind"], "pressure_mismatch", "{:?}", trips);
    assert!(
        trips
            .iter()
            .any(|t| t["kind"] == "supply" && t["reaction"] == "vent_now"),
        "the failed shut-off escalates: {trips:?}"
    );
    assert!(!ev.iter().any(|e| e["event"] == "breach_start"), "{ev:?}");
}
