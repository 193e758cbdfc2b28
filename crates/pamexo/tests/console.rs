//! A session survives its console: a hung-up terminal (SIGHUP) is handled like SIGTERM, a
//! closed or full stdout or stderr is never fatal, and no command panics on a write error.

mod common;

use common::{events, pamexo, stderr};
use std::process::{Command, Stdio};

#[test]
fn sighup_commands_the_safe_state_and_writes_every_log() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args(["session", "example", "--out", "s"])
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // the example runs about 14 s of plant time; hang up while its exercises run
    let s = dir.path().join("s");
    let t0 = std::time::Instant::now();
    while !s.join("trace.csv").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGHUP) };
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(129), "128 + SIGHUP");
    let ev = events(&s);
    let trip = ev.iter().find(|e| e["event"] == "trip").expect("a trip");
    assert_eq!(trip["kind"], "interrupted", "{trip}");
    assert!(ev
        .iter()
        .any(|e| e["event"] == "interrupted" && e["signal"] == "SIGHUP"));
    assert_eq!(ev.last().unwrap()["event"], "session_end");
    assert!(s.join("summary.json").exists() && s.join("summary.md").exists());
}

#[test]
fn a_closed_console_does_not_end_a_session() {
    let dir = tempfile::tempdir().unwrap();
    // stdout and stderr into pipes whose readers are gone before anything is written
    let mut child = Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args(["session", "example", "--out", "s"])
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0), "the example session ends normally");
    let s = dir.path().join("s");
    assert_eq!(events(&s).last().unwrap()["event"], "session_end");
    let summary = std::fs::read_to_string(s.join("summary.md")).unwrap();
    assert!(summary.contains("no limit breached"), "{summary}");
}

#[test]
fn a_full_stdout_is_a_clear_failure_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    for args in [
        &["preset", "show", "wrist-paper"][..],
        &["presets"],
        &["patient", "show", "passive"],
        &["protocol", "show"],
        &["request", "show"],
        &["device", "show"],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_pamexo"))
            .args(args)
            .current_dir(dir.path())
            .stdout(full.try_clone().unwrap())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}: {}", stderr(&out));
        let e = stderr(&out);
        assert!(
            e.contains("cannot write to standard output"),
            "{args:?}: {e}"
        );
        assert!(!e.contains("panicked"), "{args:?}: {e}");
    }
    let _ = pamexo(&["presets"], dir.path());
}
