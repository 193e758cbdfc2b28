//! `pamexo serve` as a client sees it: the security checks (401 without the token, 403 for a
//! foreign Origin or Host, 404 for a path outside the API, 413 for an oversized body), the
//! form errors, the operator's stops (the emergency stop, a closed page, a silent page), a
//! watcher that cannot command, SIGTERM, SIGKILL mid-session, and `pamexo import`.

mod common;
#[path = "common/server.rs"]
mod server;

use serde_json::{json, Value};
use server::{send, start_session, until, Server};
use std::path::Path;
use std::time::{Duration, Instant};

fn bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_pamexo"))
}

fn body(b: &[u8]) -> String {
    String::from_utf8_lossy(b).to_string()
}

const TOKEN: &str = "0123456789abcdef-test-token";

fn with_token(dir: &Path) -> Server {
    std::fs::write(dir.join("token"), format!("{TOKEN}\n")).unwrap();
    let tf = dir.join("token");
    Server::start(
        bin(),
        &dir.join("data"),
        "127.0.0.1:0",
        &["--token-file", tf.to_str().unwrap()],
    )
}

#[test]
fn without_the_token_every_request_and_the_socket_get_401() {
    let dir = tempfile::tempdir().unwrap();
    let s = with_token(dir.path());
    for path in [
        "/",
        "/api/status",
        "/assets/console.js",
        "/api/patients",
        "/ws",
    ] {
        let (st, _, b) = s.raw("GET", path, &[], None);
        assert_eq!(st, 401, "{path}: {}", body(&b));
    }
    let wrong = format!("Bearer {TOKEN}x");
    let (st, _, b) = s.raw("GET", "/api/status", &[("Authorization", &wrong)], None);
    assert_eq!(st, 401);
    // the console's token is in its --token-file: the text says so, not "the printed address"
    assert!(body(&b).contains("--token-file"), "{}", body(&b));
    assert!(
        s.socket(&[]).is_err(),
        "the upgrade without a token must be refused"
    );
    let bearer = format!("Bearer {TOKEN}");
    let (st, _, _) = s.raw("GET", "/api/status", &[("Authorization", &bearer)], None);
    assert_eq!(st, 200);
    assert!(s.socket(&[("Authorization", &bearer)]).is_ok());
    // the printed address sets a cookie and leaves the token out of the address
    let (st, head, _) = s.raw("GET", &format!("/?token={TOKEN}"), &[], None);
    assert_eq!(st, 303, "{head}");
    let cookie = head
        .lines()
        .find_map(|l| {
            l.strip_prefix("set-cookie: ")
                .or_else(|| l.strip_prefix("Set-Cookie: "))
        })
        .expect("a cookie")
        .split(';')
        .next()
        .unwrap()
        .to_string();
    assert!(
        head.to_ascii_lowercase().contains("httponly") && head.contains("SameSite=Strict"),
        "{head}"
    );
    let (st, _, _) = s.raw("GET", "/api/status", &[("Cookie", &cookie)], None);
    assert_eq!(st, 200);
    let (st, _, _) = s.raw("GET", "/?token=wrong-token-value", &[], None);
    assert_eq!(st, 401);
}

#[test]
fn a_foreign_origin_or_host_gets_403_and_paths_outside_the_api_404() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let evil = [("Origin", "http://evil.example")];
    let (st, _, _) = s.raw("POST", "/api/patients", &evil, Some(b"{}"));
    assert_eq!(st, 403);
    assert!(s.socket(&[("Origin", "http://evil.example")]).is_err());
    let own = format!("http://{}", s.addr);
    assert!(s.socket(&[("Origin", &own)]).is_ok());
    // DNS rebinding: a name that resolves here but is not this server
    let (st, _, b) = s.raw(
        "GET",
        "/api/status",
        &[("Host", "attacker.example:80")],
        None,
    );
    assert_eq!(st, 403, "{}", body(&b));
    let (st, _, _) = s.raw("GET", "/api/status", &[("Host", &s.addr)], None);
    assert_eq!(st, 200);
    for path in [
        "/assets/..%2f..%2fCargo.toml",
        "/assets/../../Cargo.toml",
        "/../pamexo.sqlite",
        "/pamexo.sqlite",
        "/sessions",
        "/api/sessions/1/files/..%2fpamexo.sqlite",
        "/api/sessions/1/files/%2fetc%2fpasswd",
        "/api/sessions/1/files/trace.csv",
    ] {
        let (st, _, b) = s.raw("GET", path, &[], None);
        assert_eq!(st, 404, "{path}: {}", body(&b));
    }
    let big = vec![b' '; 200 * 1024];
    let (st, _, _) = s.raw("POST", "/api/patients", &[], Some(&big));
    assert_eq!(st, 413);
    // no GET changes anything: these are not routes for GET
    for path in ["/api/patients/1/plans", "/api/plans/1/protocols"] {
        let (st, _, _) = s.raw("GET", path, &[], None);
        assert_eq!(st, 405, "{path}");
    }
}

#[test]
fn off_loopback_the_server_makes_a_token_and_prints_it_once() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "0.0.0.0:0", &[]);
    let t = s
        .token
        .clone()
        .expect("a generated token in the printed address");
    assert!(t.len() >= 32, "{t}");
    let (st, _, _) = s.raw("GET", "/api/status", &[], None);
    assert_eq!(st, 401);
    let bearer = format!("Bearer {t}");
    let (st, _, _) = s.raw("GET", "/api/status", &[("Authorization", &bearer)], None);
    assert_eq!(st, 200);
}

#[test]
fn bad_arguments_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("short"), "abc\n").unwrap();
    for (args, want) in [
        (vec!["--token-file", "short"], "line 1 holds 3 characters"),
        (
            vec!["--listen", "localhost:80"],
            "expected an IP address and port",
        ),
        (vec!["--heartbeat-ms", "20"], "--heartbeat-ms 20"),
        (vec!["--heartbeat-ms", "299"], "expected 300 to 5000 ms"),
        (vec!["--heartbeat-ms", "5001"], "expected 300 to 5000 ms"),
        (
            vec!["--allow-host", "bad host"],
            "--allow-host \"bad host\"",
        ),
        (
            vec!["--allow-host", "clinic.local:0"],
            "--allow-host \"clinic.local:0\"",
        ),
        (vec!["--allow-host", "clinic.local:70000"], "(1-65535)"),
    ] {
        let mut a = vec!["serve", "--data", "d"];
        a.extend(args);
        let out = common::pamexo(&a, dir.path());
        assert_eq!(out.status.code(), Some(2), "{a:?}");
        assert!(
            common::stderr(&out).contains(want),
            "{a:?}: {}",
            common::stderr(&out)
        );
    }
    assert!(
        !dir.path().join("d").exists(),
        "nothing is created for a refused start"
    );
}

#[test]
fn a_form_error_names_the_field_the_value_and_the_range() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let bad = json!({"name": "p", "torque_limit_n_m": "9", "max_pressure_bar_abs": "6", "max_speed_deg_per_s": "60",
        "safe_state": "exhaust", "fe.wrist_stiffness_n_m_per_rad": "3", "fe.wrist_damping_n_m_s_per_rad": "0.06",
        "ru.wrist_stiffness_n_m_per_rad": "3", "ru.wrist_damping_n_m_s_per_rad": "0.06",
        "range_deg.flexion": "60", "range_deg.extension": "52", "range_deg.radial": "15", "range_deg.ulnar": "22"});
    let (st, _, b) = s.raw(
        "POST",
        "/api/patients",
        &[],
        Some(bad.to_string().as_bytes()),
    );
    assert_eq!(st, 422);
    let e: Value = serde_json::from_slice(&b).unwrap();
    assert_eq!(e["field"], "torque_limit_n_m", "{e}");
    assert_eq!(e["value"], "9");
    assert!(e["allowed"].as_str().unwrap().contains("4]"), "{e}");
    let mut text = bad.clone();
    text["range_deg.ulnar"] = json!("wide");
    text["torque_limit_n_m"] = json!("3");
    let (st, _, b) = s.raw(
        "POST",
        "/api/patients?form=1",
        &[],
        Some(text.to_string().as_bytes()),
    );
    assert_eq!(st, 200);
    let e: Value = serde_json::from_slice(&b).unwrap();
    assert_eq!(e["invalid"]["field"], "range_deg.ulnar", "{e}");
    assert_eq!(
        s.call("GET", "/api/patients", None),
        json!([]),
        "nothing was stored"
    );
}

#[test]
fn a_patient_with_a_passive_wrist_keeps_it_and_is_planned_on_it() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let mut form = json!({"name": "aniso", "torque_limit_n_m": "4", "max_pressure_bar_abs": "6",
        "max_speed_deg_per_s": "60", "safe_state": "exhaust",
        "fe.wrist_stiffness_n_m_per_rad": "0", "fe.wrist_damping_n_m_s_per_rad": "0.06",
        "ru.wrist_stiffness_n_m_per_rad": "0", "ru.wrist_damping_n_m_s_per_rad": "0.06",
        "range_deg.flexion": "60", "range_deg.extension": "52", "range_deg.radial": "15",
        "range_deg.ulnar": "22", "passive.coupling_n_m_per_rad": "0.1",
        "passive.flexion.slope_n_m_per_rad": "0.2", "passive.extension.slope_n_m_per_rad": "0.3",
        "passive.radial.slope_n_m_per_rad": "0.5", "passive.ulnar.slope_n_m_per_rad": "0.5",
        "passive.extension.onset_deg": "40", "passive.extension.scale_deg": "15",
        "passive.extension.angle_deg": "90", "passive.extension.moment_n_m": "1.2",
        // a blank field is left out, as in the form
        "passive.flexion.moment_n_m": ""});
    let p = s.call("POST", "/api/patients", Some(form.clone()));
    let got = s.call("GET", &format!("/api/patients/{}", p["id"]), None);
    assert_eq!(got["profile"]["passive.extension.moment_n_m"], 1.2, "{got}");
    assert_eq!(got["profile"]["passive.coupling_n_m_per_rad"], 0.1, "{got}");
    let plan = s.call(
        "POST",
        &format!("/api/patients/{}/plans", p["id"]),
        Some(json!({"direction": "extension", "angle_deg": "5", "tolerance_deg": "1"})),
    );
    assert_eq!(plan["feasible"], true, "{plan}");
    // the linear spring beside the passive wrist is refused at its field
    form["name"] = json!("twice");
    form["fe.wrist_stiffness_n_m_per_rad"] = json!("3");
    let (st, _, b) = s.raw(
        "POST",
        "/api/patients",
        &[],
        Some(form.to_string().as_bytes()),
    );
    assert_eq!(st, 422);
    let e: Value = serde_json::from_slice(&b).unwrap();
    assert_eq!(e["field"], "fe.wrist_stiffness_n_m_per_rad", "{e}");
}

#[test]
fn an_infeasible_request_names_its_cause_and_the_reachable_angle_and_makes_no_protocol() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    s.protocol("far", 1);
    let plan = s.call(
        "POST",
        "/api/patients/1/plans",
        Some(json!({"direction": "flexion", "angle_deg": "55", "tolerance_deg": "1"})),
    );
    assert_eq!(plan["feasible"], false, "{plan}");
    assert!(!plan["reason"].as_str().unwrap().is_empty(), "{plan}");
    let reach = plan["closest"]["peak_angle_deg"].as_f64().unwrap();
    assert!(reach.abs() < 55.0, "{plan}");
    let (st, _, b) = s.raw("GET", &format!("/api/plans/{}/page", plan["id"]), &[], None);
    assert_eq!(st, 200);
    assert!(body(&b).contains("<!DOCTYPE html>"));
    let (st, _, _) = s.raw(
        "POST",
        &format!("/api/plans/{}/protocols", plan["id"]),
        &[],
        Some(b"{\"repetitions\": \"1\"}"),
    );
    assert_eq!(st, 409);
    let bad = s.raw(
        "POST",
        "/api/patients/1/plans",
        &[],
        Some(br#"{"direction": "sideways", "angle_deg": "5"}"#),
    );
    assert_eq!(bad.0, 422);
    let e: Value = serde_json::from_slice(&bad.2).unwrap();
    assert_eq!(e["field"], "direction", "{e}");
}

#[test]
fn the_emergency_stop_trips_with_its_own_reason_and_the_safe_state() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("estop", 1);
    let mut ws = s.live();
    let id = start_session(&mut ws, proto);
    let mut watcher = s.live();
    until(&mut ws, Duration::from_millis(500), true, |_| false);
    send(&mut watcher, json!({"type": "start", "protocol": proto}));
    let (e, _) = until(&mut watcher, Duration::from_secs(5), false, |m| {
        m["type"] == "error"
    })
    .unwrap();
    assert!(e["message"].as_str().unwrap().contains("operator"), "{e}");
    send(&mut ws, json!({"type": "stop"}));
    let (trip, _) = until(&mut ws, Duration::from_secs(5), true, |m| {
        m["type"] == "event" && m["event"]["event"] == "trip"
    })
    .expect("a trip");
    assert_eq!(trip["event"]["kind"], "operator_stop", "{trip}");
    let (frame, _) = until(&mut ws, Duration::from_secs(5), true, |m| {
        m["type"] == "frame" && !m["reaction"].is_null()
    })
    .unwrap();
    assert_eq!(frame["shut_off"], true, "{frame}");
    assert!(
        frame["valves"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v.as_i64() != Some(1)),
        "no valve charges after the trip: {frame}"
    );
    let (end, _) = until(&mut ws, Duration::from_secs(10), true, |m| {
        m["type"] == "ended"
    })
    .unwrap();
    assert_eq!(end["status"], "stopped", "{end}");
    let sess = s.call("GET", &format!("/api/sessions/{id}"), None);
    assert_eq!(sess["summary"]["trip"]["kind"], "operator_stop");
    assert!(
        sess["files"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "report.html"),
        "{sess}"
    );
    let (st, _, csv) = s.raw(
        "GET",
        &format!("/api/sessions/{id}/files/trace.csv"),
        &[],
        None,
    );
    assert_eq!(st, 200);
    assert!(body(&csv).starts_with("time_s,"));
}

#[test]
fn an_old_protocol_runs_against_the_limits_as_they_are_now_or_is_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("lowered", 1);
    let patients = s.call("GET", "/api/patients", None);
    let id = patients[0]["id"].as_i64().unwrap();
    // the therapist lowers the permitted flexion (60 -> 2 deg) and the torque limit (4 -> 0.1)
    let lowered = json!({
        "name": "lowered", "description": "test patient", "torque_limit_n_m": "0.1",
        "max_pressure_bar_abs": "6", "max_speed_deg_per_s": "60", "safe_state": "exhaust",
        "fe.wrist_stiffness_n_m_per_rad": "3", "fe.wrist_damping_n_m_s_per_rad": "0.06",
        "ru.wrist_stiffness_n_m_per_rad": "3", "ru.wrist_damping_n_m_s_per_rad": "0.06",
        "range_deg.flexion": "2", "range_deg.extension": "52", "range_deg.radial": "15",
        "range_deg.ulnar": "22"});
    s.call("PUT", &format!("/api/patients/{id}"), Some(lowered));
    let mut ws = s.live();
    send(&mut ws, json!({"type": "claim"}));
    until(&mut ws, Duration::from_secs(5), false, |m| {
        m["type"] == "role" && m["role"] == "operator"
    })
    .expect("the operator's role");
    send(&mut ws, json!({"type": "start", "protocol": proto}));
    let (m, _) = until(&mut ws, Duration::from_secs(60), false, |m| {
        m["type"] == "error" || m["type"] == "started"
    })
    .expect("an answer to start");
    assert_eq!(
        m["type"], "error",
        "the 5-degree flexion must not start: {m}"
    );
    let why = m["message"].as_str().unwrap();
    assert!(why.contains("limits changed"), "{why}");
    assert!(why.contains("torque limit 4.00 -> 0.10 N m"), "{why}");
    assert!(why.contains("flexion 60.00 -> 2.00 deg"), "{why}");
    assert!(why.contains("plan it again"), "{why}");
    // nothing ran, and no session was recorded
    let sessions = s.call("GET", &format!("/api/patients/{id}/sessions"), None);
    assert_eq!(sessions.as_array().map_or(0, Vec::len), 0, "{sessions}");
}

#[test]
fn a_closed_operator_page_trips_operator_lost() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("closed", 1);
    let mut watcher = s.live();
    let mut ws = s.live();
    let id = start_session(&mut ws, proto);
    drop(ws);
    let (trip, _) = until(&mut watcher, Duration::from_secs(5), false, |m| {
        m["type"] == "event" && m["event"]["event"] == "trip"
    })
    .expect("a trip");
    assert_eq!(trip["event"]["kind"], "operator_lost", "{trip}");
    assert!(
        trip["event"]["cause"]
            .as_str()
            .unwrap()
            .contains("connection closed"),
        "{trip}"
    );
    until(&mut watcher, Duration::from_secs(10), false, |m| {
        m["type"] == "ended"
    })
    .unwrap();
    let sess = s.call("GET", &format!("/api/sessions/{id}"), None);
    assert_eq!(sess["summary"]["trip"]["kind"], "operator_lost");
}

#[test]
fn a_silent_operator_trips_within_the_heartbeat_bound() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(
        bin(),
        &dir.path().join("data"),
        "127.0.0.1:0",
        &["--heartbeat-ms", "300"],
    );
    let proto = s.protocol("silent", 1);
    let mut ws = s.live();
    start_session(&mut ws, proto);
    until(&mut ws, Duration::from_millis(300), true, |_| false);
    send(&mut ws, json!({"type": "heartbeat"}));
    let last = Instant::now();
    let (trip, at) = until(&mut ws, Duration::from_secs(5), false, |m| {
        m["type"] == "event" && m["event"]["event"] == "trip"
    })
    .expect("a trip");
    assert_eq!(trip["event"]["kind"], "operator_lost", "{trip}");
    let waited = at - last;
    // the bound, one period, and the way back to the page on a loaded machine
    assert!(
        waited >= Duration::from_millis(300),
        "tripped before the bound: {waited:?}"
    );
    assert!(
        waited < Duration::from_millis(300 + 250),
        "tripped {waited:?} after the last heartbeat"
    );
}

#[test]
fn sigterm_trips_the_running_session_flushes_its_logs_and_ends_the_server() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("term", 2);
    let mut ws = s.live();
    let id = start_session(&mut ws, proto);
    until(&mut ws, Duration::from_millis(500), true, |_| false);
    s.signal(libc::SIGTERM);
    let (trip, _) = until(&mut ws, Duration::from_secs(5), true, |m| {
        m["type"] == "event" && m["event"]["event"] == "trip"
    })
    .expect("a trip");
    assert_eq!(trip["event"]["kind"], "interrupted", "{trip}");
    let data = s.data.clone();
    let (status, err) = s.wait(Duration::from_secs(20));
    assert!(status.success(), "{err}");
    let s2 = Server::start(bin(), &data, "127.0.0.1:0", &[]);
    let sess = s2.call("GET", &format!("/api/sessions/{id}"), None);
    assert_eq!(sess["status"], "stopped", "{sess}");
    assert!(sess["summary"]["interrupted"]
        .as_str()
        .unwrap()
        .contains("SIGTERM"));
}

#[test]
fn sigkill_mid_session_leaves_a_readable_store_and_trace() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("killed", 2);
    let mut ws = s.live();
    let id = start_session(&mut ws, proto);
    until(&mut ws, Duration::from_millis(1500), true, |_| false);
    s.signal(libc::SIGKILL);
    let data = s.data.clone();
    let (status, _) = s.wait(Duration::from_secs(10));
    assert!(!status.success());
    let s2 = Server::start(bin(), &data, "127.0.0.1:0", &[]);
    let sess = s2.call("GET", &format!("/api/sessions/{id}"), None);
    assert_eq!(sess["status"], "lost", "{sess}");
    assert!(
        sess["events"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["event"] == "repetition_start"),
        "{sess}"
    );
    let (st, _, csv) = s2.raw(
        "GET",
        &format!("/api/sessions/{id}/files/trace.csv"),
        &[],
        None,
    );
    assert_eq!(st, 200);
    let csv = body(&csv);
    let mut lines = csv.lines();
    let width = lines.next().unwrap().split(',').count();
    let mut rows = 0;
    for l in lines {
        assert_eq!(l.split(',').count(), width, "a cut row: {l:?}");
        rows += 1;
    }
    assert!(rows >= 500, "{rows} rows kept of 1.5 s at 1 kHz");
    assert!(csv.ends_with('\n'));
    // and the trace is one that pamexo reads
    let folder = dir.path().join("plot");
    let trace = sess_folder(&data, id).join("trace.csv");
    let out = common::pamexo(
        &[
            "plot",
            trace.to_str().unwrap(),
            "--out",
            folder.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", common::stderr(&out));
}

/// The folder of session `id` (the store's index).
fn sess_folder(data: &Path, id: i64) -> std::path::PathBuf {
    let c = std::fs::read_dir(data.join("sessions")).unwrap();
    let mut dirs: Vec<_> = c.map(|e| e.unwrap().path()).collect();
    dirs.sort();
    dirs[(id - 1) as usize].clone()
}

#[test]
fn import_indexes_session_folders_under_their_patient() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::pamexo(&["session", "example", "--out", "s1"], dir.path());
    assert!(out.status.success(), "{}", common::stderr(&out));
    let out = common::pamexo(&["import", "--data", "data", "s1"], dir.path());
    assert!(out.status.success(), "{}", common::stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("session 1"));
    let again = common::pamexo(&["import", "--data", "data", "s1"], dir.path());
    assert!(String::from_utf8_lossy(&again.stdout).contains("indexed already"));
    let bad = common::pamexo(&["import", "--data", "data", "nowhere"], dir.path());
    assert_eq!(bad.status.code(), Some(2));
    // dated when the session ran (its summary says), not when it was imported
    let summary = common::read_json(&dir.path().join("s1/summary.json"));
    let ran = summary["started_utc_s"]
        .as_f64()
        .expect("the session's start in its summary");
    let copy = dir.path().join("copy");
    std::fs::create_dir(&copy).unwrap();
    for f in ["trace.csv", "events.jsonl", "summary.json"] {
        std::fs::copy(dir.path().join("s1").join(f), copy.join(f)).unwrap();
    }
    std::thread::sleep(Duration::from_millis(1100));
    let out = common::pamexo(&["import", "--data", "data2", "copy"], dir.path());
    assert!(out.status.success(), "{}", common::stderr(&out));
    let s2 = Server::start(bin(), &dir.path().join("data2"), "127.0.0.1:0", &[]);
    let imported = s2.call("GET", "/api/sessions/1", None);
    assert_eq!(imported["started"].as_f64(), Some(ran), "{imported}");
    drop(s2);
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let patients = s.call("GET", "/api/patients", None);
    assert_eq!(patients[0]["name"], "passive", "{patients}");
    let list = s.call(
        "GET",
        &format!("/api/patients/{}/sessions", patients[0]["id"]),
        None,
    );
    assert_eq!(list.as_array().unwrap().len(), 1);
    let progress = s.call(
        "GET",
        &format!("/api/patients/{}/progress", patients[0]["id"]),
        None,
    );
    assert!(
        progress[0]["flexion_deg"].as_f64().unwrap() > 1.0,
        "{progress}"
    );
}

#[test]
fn allowed_host_names_are_served_and_others_refused() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(
        bin(),
        &dir.path().join("data"),
        "127.0.0.1:0",
        &[
            "--allow-host",
            "console.clinic.local",
            "--allow-host",
            "localhost:9000",
        ],
    );
    let port = s.addr.rsplit_once(':').unwrap().1.to_string();
    for (host, want) in [
        (format!("console.clinic.local:{port}"), 200),
        ("console.clinic.local".to_string(), 200),
        ("localhost:9000".to_string(), 200),
        ("localhost:9001".to_string(), 403),
        (format!("other.clinic.local:{port}"), 403),
    ] {
        let (st, _, b) = s.raw("GET", "/api/status", &[("Host", &host)], None);
        assert_eq!(st, want, "{host}: {}", body(&b));
    }
    // the page's socket from a tunnelled address: its Origin is the tunnel's
    assert!(s.socket(&[("Origin", "http://localhost:9000")]).is_ok());
    assert!(s.socket(&[("Origin", "http://localhost:9001")]).is_err());
}

#[test]
fn two_consoles_set_cookies_of_their_own_names() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let (sa, sb) = (with_token(&a), with_token(&b));
    let name = |s: &Server| {
        let (_, head, _) = s.raw("GET", &format!("/?token={TOKEN}"), &[], None);
        head.lines()
            .find_map(|l| {
                l.to_ascii_lowercase()
                    .strip_prefix("set-cookie: ")
                    .map(str::to_string)
            })
            .and_then(|c| c.split('=').next().map(str::to_string))
            .expect("a cookie")
    };
    let (na, nb) = (name(&sa), name(&sb));
    assert_ne!(na, nb, "one machine's two consoles must not share a cookie");
    let port = sa.addr.rsplit_once(':').unwrap().1;
    assert!(na.starts_with(&format!("pamexo_{port}_")), "{na}");
    // the other console's cookie is not this one's token
    let (st, _, _) = sa.raw(
        "GET",
        "/api/status",
        &[("Cookie", &format!("{nb}={TOKEN}"))],
        None,
    );
    assert_eq!(st, 401);
    let (st, _, _) = sa.raw(
        "GET",
        "/api/status",
        &[("Cookie", &format!("{na}={TOKEN}"))],
        None,
    );
    assert_eq!(st, 200);
}

#[test]
fn a_trip_is_latched_until_acknowledged_and_the_audit_log_records_who_did_what() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("alarm", 1);
    let mut ws = s.live();
    send(&mut ws, json!({"type": "claim", "by": "Ana"}));
    let id = start_session(&mut ws, proto);
    let mut watcher = s.live();
    send(&mut ws, json!({"type": "stop", "by": "Ana"}));
    until(&mut ws, Duration::from_secs(5), true, |m| {
        m["type"] == "event" && m["event"]["event"] == "trip"
    })
    .expect("a trip");
    until(&mut ws, Duration::from_secs(15), true, |m| {
        m["type"] == "ended"
    })
    .expect("the end");
    // the alarm outlives the session: a page opened now raises it too
    let mut late = s.live();
    let (hello, _) = until(&mut late, Duration::from_secs(5), false, |m| {
        m["type"] == "hello"
    })
    .unwrap();
    assert_eq!(hello["alarm"]["session"], id, "{hello}");
    assert_eq!(hello["alarm"]["kind"], "operator_stop", "{hello}");
    send(
        &mut late,
        json!({"type": "ack", "session": 999_999, "by": "Ana"}),
    );
    let (e, _) = until(&mut late, Duration::from_secs(5), false, |m| {
        m["type"] == "error"
    })
    .unwrap();
    assert!(
        e["message"].as_str().unwrap().contains("no session 999999"),
        "{e}"
    );
    send(
        &mut late,
        json!({"type": "ack", "session": id, "by": "Ben"}),
    );
    let (ack, _) = until(&mut watcher, Duration::from_secs(5), false, |m| {
        m["type"] == "acknowledged"
    })
    .expect("every page hears the acknowledgement");
    assert_eq!(
        (ack["session"].as_i64(), ack["by"].as_str()),
        (Some(id), Some("Ben"))
    );
    let (hello, _) = until(&mut s.live(), Duration::from_secs(5), false, |m| {
        m["type"] == "hello"
    })
    .unwrap();
    assert!(hello["alarm"].is_null(), "{hello}");
    // a patient edit by HTTP names its operator and what changed
    let who = [("X-Pamexo-Operator", "Cleo%20D.")];
    let mut p = s.call("GET", "/api/patients/1", None)["profile"].clone();
    p["name"] = json!("alarm");
    p["torque_limit_n_m"] = json!("2");
    let (st, _, b) = s.raw(
        "PUT",
        "/api/patients/1",
        &who,
        Some(p.to_string().as_bytes()),
    );
    assert_eq!(st, 200, "{}", body(&b));
    let log = s.call("GET", "/api/audit", None);
    let entries: Vec<(String, String)> = log
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["who"].as_str().unwrap().to_string(),
                e["action"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    for want in [
        ("Ana", "claim"),
        ("Ana", "stop"),
        ("Ben", "acknowledge"),
        ("Cleo D.", "edit patient"),
    ] {
        assert!(
            entries
                .iter()
                .any(|(w, a)| (w.as_str(), a.as_str()) == want),
            "{want:?} not in {log}"
        );
    }
    let edit = log
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["action"] == "edit patient")
        .unwrap();
    assert!(
        edit["detail"]
            .as_str()
            .unwrap()
            .contains("torque limit 4.00 -> 2.00"),
        "{edit}"
    );
    let (st, head, csv) = s.raw("GET", "/api/audit.csv", &[], None);
    assert_eq!(st, 200);
    assert!(head.to_ascii_lowercase().contains("text/csv"), "{head}");
    let csv = body(&csv);
    assert!(
        csv.starts_with("id,time_utc_s,who,action,detail\r\n"),
        "{csv}"
    );
    assert!(csv.contains("\"Ben\",\"acknowledge\""), "{csv}");
}

#[test]
fn a_watchers_flood_is_dropped_and_the_operators_stop_still_lands() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("flood", 3);
    let mut ws = s.live();
    start_session(&mut ws, proto);
    let mut watcher = s.live();
    for _ in 0..3000 {
        send(&mut watcher, json!({"type": "claim"}));
    }
    let (notice, _) = until(&mut watcher, Duration::from_secs(5), false, |m| {
        m["type"] == "error" && m["message"].as_str().unwrap_or("").contains("dropped")
    })
    .expect("the flooding page is told");
    eprintln!("{notice}");
    // the watcher's claims changed nothing, so the operator's page heard none of them
    let mut role_changes = 0;
    until(&mut ws, Duration::from_millis(500), true, |m| {
        role_changes += usize::from(m["type"] == "role_changed");
        false
    });
    assert_eq!(role_changes, 0, "no-op claims must not be broadcast");
    let t0 = Instant::now();
    send(&mut ws, json!({"type": "stop"}));
    let (_, at) = until(&mut ws, Duration::from_secs(5), true, |m| {
        m["type"] == "stopping"
    })
    .expect("the stop is answered");
    let took = at - t0;
    eprintln!("stop answered {took:?} after it was sent, during the flood");
    assert!(took < Duration::from_millis(200), "{took:?}");
}

#[test]
fn a_protocols_repetitions_must_be_a_whole_number_and_are_refused_at_their_field() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    s.protocol("reps", 1);
    for bad in ["2.5", "0", "-1", "many"] {
        let body_ = json!({ "repetitions": bad }).to_string();
        let (st, _, b) = s.raw(
            "POST",
            "/api/plans/1/protocols",
            &[],
            Some(body_.as_bytes()),
        );
        assert_eq!(st, 422, "{bad}: {}", body(&b));
        let e: Value = serde_json::from_slice(&b).unwrap();
        assert_eq!(e["field"], "repetitions", "{e}");
        assert_eq!(e["value"], bad, "{e}");
        assert!(e["error"].as_str().unwrap().contains("whole number"), "{e}");
    }
    let (st, _, b) = s.raw(
        "POST",
        "/api/plans/1/protocols",
        &[],
        Some(br#"{"repetitions": "3"}"#),
    );
    assert_eq!(st, 200, "{}", body(&b));
}

#[test]
fn tls_makes_a_self_signed_pair_once_uses_it_after_and_refuses_half_a_pair() {
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = (dir.path().join("cert.pem"), dir.path().join("key.pem"));
    let (c, k) = (cert.to_str().unwrap(), key.to_str().unwrap());
    let args = [
        "--tls-cert",
        c,
        "--tls-key",
        k,
        "--tls-generate",
        "--allow-host",
        "console.clinic.test",
    ];
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &args);
    assert!(s.url.starts_with("https://127.0.0.1:"), "{}", s.url);
    let pem = std::fs::read_to_string(&cert).unwrap();
    assert!(pem.starts_with("-----BEGIN CERTIFICATE-----"), "{pem}");
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&key).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600, "the key is its owner's only");
    // plain HTTP to the TLS port is not served
    {
        use std::io::{Read, Write};
        let mut t = std::net::TcpStream::connect(&s.addr).unwrap();
        t.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        t.write_all(b"GET /api/status HTTP/1.1\r\nHost: x\r\n\r\n")
            .unwrap();
        let mut got = Vec::new();
        let _ = t.read_to_end(&mut got);
        assert!(!String::from_utf8_lossy(&got).contains("200 OK"), "{got:?}");
    }
    drop(s);
    // a second start uses the pair as it is
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &args);
    assert!(s.url.starts_with("https://"), "{}", s.url);
    drop(s);
    assert_eq!(
        std::fs::read_to_string(&cert).unwrap(),
        pem,
        "the certificate is not replaced"
    );
    // half a pair is refused, naming both files, and nothing is written
    std::fs::remove_file(&key).unwrap();
    let out = common::pamexo(
        &[
            "serve",
            "--data",
            "d2",
            "--listen",
            "127.0.0.1:0",
            "--tls-cert",
            c,
            "--tls-key",
            k,
            "--tls-generate",
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", common::stderr(&out));
    assert!(
        common::stderr(&out).contains("key.pem (missing)"),
        "{}",
        common::stderr(&out)
    );
    assert!(!key.exists());
    // a file that is no PEM pair is refused at the start, naming the files
    std::fs::write(&key, "not a key\n").unwrap();
    let out = common::pamexo(
        &[
            "serve",
            "--data",
            "d3",
            "--listen",
            "127.0.0.1:0",
            "--tls-cert",
            c,
            "--tls-key",
            k,
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", common::stderr(&out));
    assert!(
        common::stderr(&out).contains("expected a PEM certificate chain"),
        "{}",
        common::stderr(&out)
    );
    assert!(
        !dir.path().join("d3").exists(),
        "nothing is created for a refused start"
    );
    // a key without its certificate is refused by the arguments
    let out = common::pamexo(&["serve", "--data", "d4", "--tls-key", k], dir.path());
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn any_plan_of_the_list_can_become_a_protocol_and_an_archived_one_no_longer_starts() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let first = s.protocol("choose", 1);
    let plan = s.call("GET", "/api/plans/1", None);
    let n = plan["plans"].as_array().map_or(0, Vec::len);
    assert!(n >= 2, "{plan}");
    // the second plan keeps its own settings; the first is the request, planned at start
    let second = s.call(
        "POST",
        "/api/plans/1/protocols",
        Some(json!({"plan": "2", "repetitions": "1"})),
    );
    let text = second["protocol"].as_str().unwrap();
    assert!(
        text.contains("[exercise.mode1]") || text.contains("[exercise.mode2]"),
        "{text}"
    );
    assert!(!text.contains("[exercise.request]"), "{text}");
    let want = plan["plans"][1]["exercise"].to_string();
    assert!(want.contains("p_init_bar_abs"), "{want}");
    for bad in ["0", &(n + 1).to_string(), "two"] {
        let b = json!({ "plan": bad }).to_string();
        let (st, _, r) = s.raw("POST", "/api/plans/1/protocols", &[], Some(b.as_bytes()));
        assert_eq!(st, 422, "{bad}: {}", body(&r));
        let e: Value = serde_json::from_slice(&r).unwrap();
        assert_eq!(e["field"], "plan", "{e}");
    }
    // archived: out of the list, refused at start, its record kept
    let id = second["id"].as_i64().unwrap();
    let who = [("X-Pamexo-Operator", "Ana")];
    let (st, _, _) = s.raw(
        "POST",
        &format!("/api/protocols/{id}/archive"),
        &who,
        Some(b"{}"),
    );
    assert_eq!(st, 200);
    let list = s.call("GET", "/api/patients/1/protocols", None);
    let ids: Vec<i64> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids, [first], "{list}");
    let mut ws = s.live();
    send(&mut ws, json!({"type": "claim"}));
    send(&mut ws, json!({"type": "start", "protocol": id}));
    let (e, _) = until(&mut ws, Duration::from_secs(10), false, |m| {
        m["type"] == "error"
    })
    .unwrap();
    assert!(e["message"].as_str().unwrap().contains("archived"), "{e}");
    let (st, _, _) = s.raw(
        "POST",
        &format!("/api/protocols/{id}/archive"),
        &who,
        Some(b"{}"),
    );
    assert_eq!(st, 404, "archived once");
    let (st, _, _) = s.raw("POST", "/api/patients/1/archive", &who, Some(b"{}"));
    assert_eq!(st, 200);
    assert_eq!(s.call("GET", "/api/patients", None), json!([]));
    let log = s.call("GET", "/api/audit", None).to_string();
    assert!(
        log.contains("archive protocol") && log.contains("archive patient"),
        "{log}"
    );
}

#[test]
fn a_stop_from_any_page_while_a_start_is_checked_cancels_it() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("cancel", 3);
    let mut ws = s.live();
    send(&mut ws, json!({"type": "claim"}));
    until(&mut ws, Duration::from_secs(5), false, |m| {
        m["type"] == "role" && m["role"] == "operator"
    })
    .unwrap();
    let mut watcher = s.live();
    send(&mut ws, json!({"type": "start", "protocol": proto}));
    // the start's checks (the protocol planned and dry-run) take a while: stop during them
    std::thread::sleep(Duration::from_millis(50));
    send(&mut watcher, json!({"type": "stop"}));
    let (answer, _) = until(&mut watcher, Duration::from_secs(10), false, |m| {
        m["type"] == "stopping" || m["type"] == "error"
    })
    .unwrap();
    assert_eq!(
        answer["type"], "stopping",
        "a stop is never refused while a start is checked: {answer}"
    );
    // either the start was cancelled before anything moved, or the session it made tripped
    let (outcome, _) = until(&mut ws, Duration::from_secs(60), true, |m| {
        (m["type"] == "error" && m["message"].as_str().unwrap_or("").contains("cancelled"))
            || (m["type"] == "event" && m["event"]["event"] == "trip")
    })
    .expect("the start cancelled or the session stopped");
    if outcome["type"] == "event" {
        assert_eq!(outcome["event"]["kind"], "operator_stop", "{outcome}");
    }
    eprintln!("{outcome}");
}
