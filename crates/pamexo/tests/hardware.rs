//! End-to-end tests of `pamexo device-sim` and `pamexo session --device` on loopback.

mod common;

use common::{pamexo, stderr, SHORT};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

/// Starts `pamexo device-sim` for `protocol`'s plant on a free port for at most 30 s; returns
/// it and its address.
fn device_sim(dir: &std::path::Path, protocol: &str, extra: &[&str]) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_pamexo"))
        .args([
            "device-sim",
            "--protocol",
            protocol,
            "--listen",
            "127.0.0.1:0",
            "--duration",
            "30",
        ])
        .args(extra)
        .current_dir(dir)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let address = first
        .rsplit_once("listening on ")
        .unwrap_or_else(|| panic!("{first}"))
        .1
        .to_string();
    // keep draining its stderr so it never blocks
    std::thread::spawn(move || for _ in lines {});
    (child, address)
}

/// One at a time: each is a real-time loop beside its simulator, on two cores.
fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A session of `protocol` over the wire against a fresh simulator with `extra` options;
/// retried (up to [`ATTEMPTS`] times, each reported) when a stall of this shared machine stopped
/// it: before `fault_at` s on stale data, on an answer later than the response timeout, or in
/// the pressure comparison after a period more than a period late; at any time on stale data
/// after such a late period. Returns the output and the summary.
fn session(
    dir: &std::path::Path,
    protocol: &str,
    extra: &[&str],
    fault_at: f64,
) -> (std::process::Output, serde_json::Value) {
    let device = tolerant_device(dir);
    let device = device.as_str();
    for attempt in 1..=ATTEMPTS {
        let sim_args: Vec<&str> = ["--device", device].iter().chain(extra).copied().collect();
        let (mut sim, address) = device_sim(dir, protocol, &sim_args);
        let _ = std::fs::remove_dir_all(dir.join("s"));
        let out = pamexo(
            &[
                "session",
                protocol,
                "--device",
                device,
                "--address",
                &address,
                "--out",
                "s",
            ],
            dir,
        );
        let _ = sim.kill();
        let _ = sim.wait();
        // 0, or 5 when the link failed
        assert!(
            matches!(out.status.code(), Some(0 | 5)),
            "{:?}: {}",
            out.status,
            stderr(&out)
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("s/summary.json")).unwrap())
                .unwrap();
        // a period that ran later than one period (the run measures its own lateness) may
        // trip the pressure comparison falsely: the valves acted later than the samples say
        let late = summary["timing"]["lateness_us"]["max"]
            .as_f64()
            .unwrap_or(0.0)
            > 1000.0;
        let kind = &summary["trip"]["kind"];
        // a stall of the simulator's process past the response timeout ends the link; a
        // stall of the host's loop leaves its last sample too old, after the fault too
        let before = summary["trip"]["time_s"]
            .as_f64()
            .is_some_and(|t| t < fault_at);
        let stall = (late && kind == "sensor_stale")
            || (before
                && (kind == "sensor_stale"
                    || kind == "communication"
                    || (late && kind == "pressure_mismatch")));
        if !stall {
            return (out, summary);
        }
        eprintln!(
            "attempt {attempt}: a stall stopped it: {}",
            summary["verdict"]
        );
        // let a burst of the machine's load pass before the next try
        std::thread::sleep(std::time::Duration::from_secs(2));
    }
    panic!("{ATTEMPTS} sessions were stopped by stalls");
}

/// Sessions tried before a test gives up on this machine's stalls.
const ATTEMPTS: usize = 5;

/// The example device with the link's bounds widened for a loaded loopback (response timeout
/// 25 ms, watchdog 100 ms), written into `dir`: on two shared cores a 5 ms stall is common, and
/// it is not what these tests test; the example's own 5 ms are for a real terminal beside a
/// real-time host.
fn tolerant_device(dir: &std::path::Path) -> String {
    let example = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/cpx-device.toml"
    );
    let text = std::fs::read_to_string(example).unwrap();
    let text = text
        .replace("response_timeout_ms = 5 ", "response_timeout_ms = 25 ")
        .replace("timeout_ms = 50 ", "timeout_ms = 100 ");
    assert!(text.contains("response_timeout_ms = 25 ") && text.contains("\ntimeout_ms = 100 "));
    std::fs::write(dir.join("tolerant.toml"), text).unwrap();
    "tolerant.toml".into()
}

#[test]
fn a_session_runs_over_modbus_against_the_device_simulator() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT).unwrap();
    let (_, summary) = session(dir.path(), "short.toml", &[], f64::INFINITY);
    assert_eq!(summary["completed"], true, "{summary}");
    let timing = &summary["timing"];
    assert_eq!(timing["periods"], 1900, "{timing}");
    assert!(timing["lateness_us"]["p99_9"].as_f64().is_some());
    let fe = summary["range_deg"]["fe"][0].as_f64().unwrap();
    assert!(fe < -2.0, "the wrist flexed over the wire: {fe}");
    let events = std::fs::read_to_string(dir.path().join("s/events.jsonl")).unwrap();
    assert!(events.contains("session end: supply shut off"), "{events}");
}

#[test]
fn the_example_protocol_over_the_wire_gives_the_results_of_the_simulated_plant() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let out = pamexo(&["session", "example", "--out", "sim"], dir.path());
    assert!(out.status.success(), "{}", stderr(&out));
    let sim: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("sim/summary.json")).unwrap(),
    )
    .unwrap();
    // the device simulator injects the protocol's leak at 12 s of the session
    let (_, wire) = session(dir.path(), "example", &[], 12.0);
    eprintln!(
        "simulated: {}\nover the wire: {}",
        sim["verdict"], wire["verdict"]
    );
    assert_eq!(
        wire["trip"]["kind"], sim["trip"]["kind"],
        "{}",
        wire["verdict"]
    );
    let (ts, tw) = (
        sim["trip"]["time_s"].as_f64().unwrap(),
        wire["trip"]["time_s"].as_f64().unwrap(),
    );
    // within 5 ms, plus the longest stall the run's loop measured on this shared machine
    let stall = wire["timing"]["lateness_us"]["max"].as_f64().unwrap() * 1e-6;
    assert!(
        (tw - ts).abs() < 0.005 + stall,
        "tripped at {tw} s over the wire, {ts} s simulated (stall {stall} s)"
    );
    for dof in ["fe", "ru"] {
        // during a stall the device's plant runs on under the last command, at most at the
        // wrist's peak speed: the same allowance as the trip time's, in degrees
        let speed = [&sim, &wire]
            .iter()
            .map(|s| s["peak_speed_deg_per_s"][dof].as_f64().unwrap())
            .fold(0.0, f64::max);
        for i in 0..2 {
            let (a, b) = (
                sim["range_deg"][dof][i].as_f64().unwrap(),
                wire["range_deg"][dof][i].as_f64().unwrap(),
            );
            assert!(
                (a - b).abs() < 0.3 + speed * stall,
                "range {dof}[{i}]: {a} vs {b} (peak speed {speed} deg/s, stall {stall} s)"
            );
        }
    }
    let (a, b) = (
        sim["peak_torque_n_m"].as_f64().unwrap(),
        wire["peak_torque_n_m"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 0.05 * a, "peak torque {a} vs {b}");
    assert_eq!(wire["unexcused_breaches"], 0);
}

#[test]
fn a_link_fault_on_the_wire_ends_the_session_in_the_safe_state() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT).unwrap();
    let (out, summary) = session(dir.path(), "short.toml", &["--fault", "timeout@0.5"], 0.5);
    assert_eq!(out.status.code(), Some(5), "a failed link exits 5");
    assert!(
        stderr(&out).contains("the link to the device failed"),
        "{}",
        stderr(&out)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("the link to the plant failed"), "{text}");
    assert!(
        text.contains("no answer within 25.0 ms (response timeout)"),
        "{text}"
    );
    assert_eq!(summary["trip"]["kind"], "communication");
    let t = summary["trip"]["time_s"].as_f64().unwrap();
    // the terminal's clock starts at the first watchdog write, inside the host's period 0, and
    // the host stamps the trip with the period whose request failed: it may read one period
    // before the fault's 0.5 s
    let period = summary["period_ms"].as_f64().unwrap() * 1e-3;
    assert!(
        (0.5 - period - 1e-9..0.52).contains(&t),
        "tripped {t} s, the fault began at 0.5 s"
    );
}

#[test]
fn bad_device_files_and_unreachable_devices_are_refused_before_anything_moves() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short.toml"), SHORT).unwrap();
    let good = pamexo(&["device", "show"], dir.path());
    assert!(good.status.success());
    let text = String::from_utf8(good.stdout).unwrap();
    let bad = text.replace("raw_max = 32000", "raw_max = 100");
    std::fs::write(dir.path().join("dev.toml"), &bad).unwrap();
    let out = pamexo(
        &[
            "session",
            "short.toml",
            "--device",
            "dev.toml",
            "--out",
            "s",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let line = bad
        .lines()
        .position(|l| l.starts_with("raw_max = 100"))
        .unwrap()
        + 1;
    let e = stderr(&out);
    assert!(
        e.contains(&format!("dev.toml:{line}: inputs.pressure[0].raw_max: 100")),
        "{e}"
    );
    assert!(
        !dir.path().join("s").exists(),
        "nothing written on bad input"
    );

    let free = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string();
    // an earlier session's folder survives a session that never started
    let first = pamexo(&["session", "short.toml", "--out", "s2"], dir.path());
    assert!(first.status.success(), "{}", stderr(&first));
    let files = || -> Vec<Vec<u8>> {
        ["trace.csv", "events.jsonl", "summary.json"]
            .iter()
            .map(|f| std::fs::read(dir.path().join("s2").join(f)).unwrap())
            .collect()
    };
    let before = files();
    let out = pamexo(
        &[
            "session",
            "short.toml",
            "--device",
            "example",
            "--address",
            &free,
            "--out",
            "s2",
            "--force",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("cannot connect"), "{}", stderr(&out));
    assert!(
        before == files(),
        "the earlier session's files are untouched"
    );

    let out = pamexo(&["device-sim", "--fault", "melt@1"], dir.path());
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("kind \"melt\""), "{}", stderr(&out));
    let out = pamexo(
        &[
            "session",
            "short.toml",
            "--device",
            "example",
            "--address",
            "localhost",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("--address \"localhost\""),
        "{}",
        stderr(&out)
    );
}

#[test]
fn fmu_export_checks_its_arguments_and_writes_nothing_on_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str); 3] = [
        (&["--out", "wrist.zip"], "ends in .fmu"),
        (&["--out", "w.fmu", "--binary", "nowhere.so"], "nowhere.so"),
        (
            &["--out", "w.fmu", "--set", "joints.fe.inertia_kg_m2=-1"],
            "inertia_kg_m2",
        ),
    ];
    for (extra, said) in cases {
        let args: Vec<&str> = ["fmu", "wrist-paper"]
            .iter()
            .chain(extra)
            .copied()
            .collect();
        let out = pamexo(&args, dir.path());
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(stderr(&out).contains(said), "{args:?}: {}", stderr(&out));
    }
    assert!(!dir.path().join("w.fmu").exists());
}
