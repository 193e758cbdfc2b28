//! A write that fails during a session is a fault: the session trips on it, holds the safe
//! state (over a link: commands it to the device), records what it still can and exits 6. The
//! failure is made by the kernel's file size limit (RLIMIT_FSIZE, with SIGXFSZ ignored): every
//! write past it fails with EFBIG, as a full disk fails with ENOSPC, through the same path, and
//! it needs no privileges.

mod common;

use common::{events, read_json, stderr, SHORT};
use std::os::unix::process::CommandExt;
use std::process::{Command, Output, Stdio};

/// Largest file the limited run may write, bytes: the trace reaches it about 0.2 s into the
/// session; the events and the summary stay below it.
const LIMIT: u64 = 60_000;

/// `pamexo ARGS` in `dir` with files limited to [`LIMIT`] bytes.
fn limited(args: &[&str], dir: &std::path::Path) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_pamexo"));
    cmd.args(args).current_dir(dir);
    // SAFETY: setrlimit and signal are async-signal-safe, called between fork and exec
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: LIMIT,
                rlim_max: LIMIT,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    cmd.output().expect("pamexo runs")
}

/// What every failed write must leave: exit 6, a `write_failed` trip before the end, the end
/// event, and no partial or temporary report.
fn assert_tripped_on_the_write(out: &Output, dir: &std::path::Path) -> Vec<serde_json::Value> {
    assert_eq!(out.status.code(), Some(6), "{}", stderr(out));
    assert!(
        stderr(out).contains("the session's log could not be written"),
        "{}",
        stderr(out)
    );
    let ev = events(&dir.join("o"));
    let trip = ev
        .iter()
        .find(|e| e["event"] == "trip")
        .expect("a trip event");
    assert_eq!(trip["kind"], "write_failed", "{trip}");
    assert!(trip["cause"].as_str().unwrap().contains("File too large"));
    assert_eq!(trip["supply"], "shut off and dumped");
    let end = ev.last().unwrap();
    assert_eq!(end["event"], "session_end", "{end}");
    assert_eq!(end["completed"], false);
    assert!(
        std::fs::metadata(dir.join("o/trace.csv")).unwrap().len() <= LIMIT,
        "the trace stops at the limit"
    );
    // the report is larger than the limit: none, neither whole nor partial nor temporary
    let names: Vec<String> = std::fs::read_dir(dir.join("o"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n == "report.html"), "{names:?}");
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
    let summary = read_json(&dir.join("o/summary.json"));
    assert_eq!(summary["trip"]["kind"], "write_failed");
    ev
}

#[test]
fn a_write_that_fails_on_the_simulated_plant_trips_and_holds_the_safe_state() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT).unwrap();
    let out = limited(&["session", "short.toml", "--out", "o"], dir.path());
    let ev = assert_tripped_on_the_write(&out, dir.path());
    // the trip came at the failed row, inside the exercise, and the safe state was held for
    // the settle time after it
    let trip = ev.iter().find(|e| e["event"] == "trip").unwrap();
    let t = trip["time_s"].as_f64().unwrap();
    let end = ev.last().unwrap()["time_s"].as_f64().unwrap();
    assert!(t > 0.05 && t < 1.0, "tripped at {t} s");
    assert!(end - t >= 0.3 - 1e-9, "held {:.3} s", end - t);
}

/// One session of `SHORT` over loopback Modbus against a fresh simulator, with files limited:
/// the session's output and the simulator's log.
fn over_modbus(dir: &std::path::Path) -> (Output, String) {
    let _ = std::fs::remove_dir_all(dir.join("o"));
    let log = std::fs::File::create(dir.join("sim.log")).unwrap();
    let mut sim = Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args([
            "device-sim",
            "--protocol",
            "short.toml",
            "--listen",
            "127.0.0.1:0",
            "--duration",
            "30",
        ])
        .current_dir(dir)
        .stderr(Stdio::from(log))
        .spawn()
        .unwrap();
    let address = (0..100)
        .find_map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(50));
            let text = std::fs::read_to_string(dir.join("sim.log")).ok()?;
            let line = text.lines().find(|l| l.contains("listening on "))?;
            Some(line.rsplit_once("listening on ")?.1.trim().to_string())
        })
        .expect("the simulator listens");
    let args = [
        "session",
        "short.toml",
        "--device",
        "example",
        "--address",
        &address,
        "--out",
        "o",
    ];
    let out = limited(&args, dir);
    std::thread::sleep(std::time::Duration::from_millis(200));
    let _ = sim.kill();
    let _ = sim.wait();
    (out, std::fs::read_to_string(dir.join("sim.log")).unwrap())
}

#[test]
fn a_write_that_fails_over_modbus_commands_the_safe_state_to_the_device() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT).unwrap();
    // a stall of this shared machine can end the link before the write fails (exit 5): that
    // is another test's subject, so such a run is tried again, at most three times
    let (out, sim_log) = (0..3)
        .map(|_| over_modbus(dir.path()))
        .find(|(o, _)| o.status.code() != Some(5))
        .expect("three runs ended on the link before the write failed");
    assert_tripped_on_the_write(&out, dir.path());
    // the host shut the supply off at the trip, before the terminal's watchdog acted on the
    // silence after the session
    let host = sim_log.find("supply shut off by the host");
    let watchdog = sim_log.find("watchdog: no write").unwrap_or(usize::MAX);
    assert!(host.is_some_and(|h| h < watchdog), "{sim_log}");
}
