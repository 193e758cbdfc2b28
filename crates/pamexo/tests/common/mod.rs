//! Helpers shared by the end-to-end tests.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `pamexo` binary with `args` in `dir`.
pub fn pamexo(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("pamexo runs")
}

/// The standard error of a run, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A JSON file a run wrote.
pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The events of a session folder's `events.jsonl`.
pub fn events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A short mode-1 session on the passive profile (1 ms, fast pacing): the hardware tests' protocol.
pub const SHORT: &str = include_str!("../data/short-session.toml");

/// Checks that `out` is a refusal of bad input (exit code 2) whose message holds each of
/// `expect`; `what` names the case in the failure.
#[allow(dead_code)]
pub fn assert_refused(out: &Output, what: &str, expect: &[&str]) {
    assert_eq!(out.status.code(), Some(2), "{what}: {}", stderr(out));
    for e in expect {
        assert!(
            stderr(out).contains(e),
            "{what}: expected {e:?} in {}",
            stderr(out)
        );
    }
}

/// `pamexo simulate wrist-paper --out t.csv --summary s.json` in `dir`.
#[allow(dead_code)]
pub fn simulate_paper(dir: &Path) -> Output {
    pamexo(
        &[
            "simulate",
            "wrist-paper",
            "--out",
            "t.csv",
            "--summary",
            "s.json",
        ],
        dir,
    )
}

/// Starts `pamexo ARGS` in `dir` with stdout closed and stderr piped (for a test that signals
/// it while it runs).
#[allow(dead_code)]
pub fn spawn(args: &[&str], dir: &Path) -> std::process::Child {
    std::process::Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args(args)
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}
