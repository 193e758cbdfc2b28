//! The PD controller with acceleration feedforward as a session exercise: it tracks its
//! minimum-jerk move through the supervisor, and a fault during it still ends in the safe state.

use pamexo_therapy::record::MemoryRecorder;
use pamexo_therapy::session::{run, Protocol};
use std::sync::atomic::AtomicUsize;

const TRACK: &str = r#"
[session]
profile = "passive"
period_ms = 1.0
precharge_s = 0.5
settle_s = 0.3

[[exercise]]
name = "track"
track = { direction = "flexion", p_init_bar_abs = 6.0, amplitude_deg = 10.0, duration_s = 1.5, hold_s = 1.0, bandwidth_rad_s = 30.0 }
"#;

#[test]
fn the_controller_tracks_its_move_within_half_a_degree() {
    let p = Protocol::parse(TRACK, "track", None).unwrap();
    let log = run(&p, &mut MemoryRecorder::default(), &AtomicUsize::new(0)).unwrap();
    assert!(log.completed, "{}", log.verdict());
    let t = log.tracking[0].expect("a tracking exercise reports its error");
    eprintln!(
        "rms {:.3} deg, max {:.3} deg",
        t.rms().to_degrees(),
        t.max.to_degrees()
    );
    assert!(t.samples == 2500, "{}", t.samples);
    assert!(
        t.rms().to_degrees() < 0.5 && t.max.to_degrees() < 0.6,
        "{t:?}"
    );
    // it went where it was sent: flexion of nearly 10 degrees
    assert!(
        log.peaks.range[0].0.to_degrees() < -9.0,
        "{:?}",
        log.peaks.range[0]
    );
    assert!(log.unexcused().next().is_none());
}

#[test]
fn a_leak_during_tracking_ends_in_the_safe_state() {
    let text = format!(
        "{TRACK}\n[[fault]]\nkind = \"leak\"\nat_s = 1.2\nmuscle = \"fe_flex\"\nleak_area_mm2 = 0.3\n"
    );
    let p = Protocol::parse(&text, "track with a leak", None).unwrap();
    let log = run(&p, &mut MemoryRecorder::default(), &AtomicUsize::new(0)).unwrap();
    let trip = log.trip().expect("the leak is caught");
    assert_eq!(trip.kind.name(), "pressure_mismatch", "{}", log.verdict());
    assert!(trip.time > 1.2 && trip.time < 1.3, "{}", trip.time);
    assert!(log.unexcused().next().is_none(), "{}", log.verdict());
}

#[test]
fn a_bad_tracking_exercise_names_its_key() {
    let bad = TRACK.replace("amplitude_deg = 10.0", "amplitude_deg = 90.0");
    let e = Protocol::parse(&bad, "p.toml", None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("exercise[0].track.amplitude_deg = 90"), "{e}");
}
