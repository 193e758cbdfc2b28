//! The console's bounds, measured on loopback against the release binary:
//! 1. the emergency stop: from the `stop` message to the trip event back on the page, over
//!    20 sessions (p50, p99, max; the target is p99 at most 50 ms);
//! 2. the heartbeat: from the last heartbeat to the trip (bound 500 ms), and from a closed
//!    page to the trip seen by a watcher;
//! 3. the frames a watching page receives per second (target at least 30);
//! 4. the control loop's deadlines (lateness p99 and missed periods, from each session's
//!    summary) of a session watched by three pages against the same protocol run by
//!    `pamexo session` without the console, interleaved and repeated;
//! 5. the page's load: `/` and every asset it loads, over HTTP (the browser test measures the
//!    page in Chromium as well).
//!
//! `cargo bench -p pamexo --bench console` (about 4 minutes). Set PAMEXO_CONSOLE_REPS to change
//! the number of e-stop sessions (20).

#[path = "../tests/common/server.rs"]
mod server;

use serde_json::{json, Value};
use server::{send, start_session, until, Server};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_pamexo"))
}

fn quantiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (q(0.5), q(0.99), v[v.len() - 1])
}

fn trip(ws: &mut server::Socket, beat: bool) -> Option<(Value, Instant)> {
    until(ws, Duration::from_secs(10), beat, |m| {
        m["type"] == "event" && m["event"]["event"] == "trip"
    })
}

fn ended(ws: &mut server::Socket) {
    until(ws, Duration::from_secs(20), true, |m| m["type"] == "ended");
}

/// 1. The emergency stop's round trip, ms.
fn estop(s: &Server, proto: i64, reps: usize) -> Vec<f64> {
    let mut out = Vec::new();
    for _ in 0..reps {
        let mut ws = s.live();
        start_session(&mut ws, proto);
        until(&mut ws, Duration::from_millis(300), true, |_| false);
        let t0 = Instant::now();
        send(&mut ws, json!({"type": "stop"}));
        let (m, at) = trip(&mut ws, true).expect("a trip");
        assert_eq!(m["event"]["kind"], "operator_stop");
        out.push((at - t0).as_secs_f64() * 1e3);
        ended(&mut ws);
    }
    out
}

/// 2. From the last heartbeat to the trip, and from a closed page to the trip, ms.
fn heartbeat(s: &Server, proto: i64, reps: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut silent, mut closed) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        let mut ws = s.live();
        start_session(&mut ws, proto);
        until(&mut ws, Duration::from_millis(300), true, |_| false);
        send(&mut ws, json!({"type": "heartbeat"}));
        let t0 = Instant::now();
        let (m, at) = trip(&mut ws, false).expect("a trip");
        assert_eq!(m["event"]["kind"], "operator_lost");
        silent.push((at - t0).as_secs_f64() * 1e3);
        ended(&mut ws);
        drop(ws);

        let mut watcher = s.live();
        let mut ws = s.live();
        start_session(&mut ws, proto);
        until(&mut ws, Duration::from_millis(300), true, |_| false);
        let t0 = Instant::now();
        drop(ws);
        let (_, at) = trip(&mut watcher, false).expect("a trip");
        closed.push((at - t0).as_secs_f64() * 1e3);
        until(&mut watcher, Duration::from_secs(20), false, |m| {
            m["type"] == "ended"
        });
    }
    (silent, closed)
}

/// One session watched by `watchers` pages (each reading in its own thread); the frames per
/// second the first received and the session's timing from its summary.
fn watched(s: &Server, proto: i64, watchers: usize) -> (f64, Value) {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut threads = Vec::new();
    for _ in 0..watchers {
        let mut w = s.live();
        let stop = std::sync::Arc::clone(&stop);
        threads.push(std::thread::spawn(move || {
            let (mut frames, mut first, mut last) = (0u32, None, None);
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                if let Some((_, at)) = until(&mut w, Duration::from_millis(100), false, |m| {
                    m["type"] == "frame"
                }) {
                    frames += 1;
                    first.get_or_insert(at);
                    last = Some(at);
                }
            }
            match (first, last) {
                (Some(a), Some(b)) if b > a => (frames - 1) as f64 / (b - a).as_secs_f64(),
                _ => 0.0,
            }
        }));
    }
    let mut ws = s.live();
    let id = start_session(&mut ws, proto);
    ended(&mut ws);
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let fps: Vec<f64> = threads.into_iter().map(|t| t.join().unwrap()).collect();
    let sess = s.call("GET", &format!("/api/sessions/{id}"), None);
    (
        fps.first().copied().unwrap_or(0.0),
        sess["summary"]["timing"].clone(),
    )
}

/// The same protocol by `pamexo session`, without the console: its timing.
fn without_console(folder: &Path) -> Value {
    let out = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(bin())
        .arg("session")
        .arg(folder.join("protocol.toml"))
        .arg("--out")
        .arg(out.path().join("s"))
        .output()
        .unwrap();
    assert!(o.status.code().is_some());
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("s/summary.json")).unwrap())
            .unwrap();
    s["timing"].clone()
}

/// 5. `/` and its assets, ms per load.
fn page_load(s: &Server, reps: usize) -> Vec<f64> {
    let assets = [
        "/",
        "/assets/uPlot.min.css",
        "/assets/console.css",
        "/assets/uPlot.iife.min.js",
        "/assets/wrist-view.js",
        "/assets/console.js",
        "/api/status",
        "/api/patients",
    ];
    (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            for a in assets {
                let (st, _, _) = s.raw("GET", a, &[], None);
                assert_eq!(st, 200, "{a}");
            }
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect()
}

/// Rounds of the deadline comparison, interleaved (a session without the console, then one
/// with three watching pages).
const ROUNDS: usize = 7;

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let reps: usize = std::env::var("PAMEXO_CONSOLE_REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(&bin(), &dir.path().join("data"), "127.0.0.1:0", &[]);
    let proto = s.protocol("bench", 1);

    let e = estop(&s, proto, reps);
    let (p50, p99, max) = quantiles(e.clone());
    println!("emergency stop, stop message to trip event on the page ({} sessions): p50 {p50:.1} ms, p99 {p99:.1} ms, max {max:.1} ms (target p99 <= 50 ms)", e.len());

    let (silent, closed) = heartbeat(&s, proto, 5);
    let (a, _, am) = quantiles(silent);
    let (b, _, bm) = quantiles(closed);
    println!("heartbeat bound 500 ms: last heartbeat to trip on the page: p50 {a:.1} ms, max {am:.1} ms (target <= 500 ms + one 1 ms period + transport)");
    println!("closed operator page to trip seen by a watcher: p50 {b:.1} ms, max {bm:.1} ms");

    let folder = std::fs::read_dir(dir.path().join("data/sessions"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mut rows = Vec::new();
    for round in 0..ROUNDS {
        let base = without_console(&folder);
        let (fps, t) = watched(&s, proto, 3);
        println!("round {round}: without the console: lateness p99 {:.0} us, missed {}; console with 3 watching pages: lateness p99 {:.0} us, missed {}, frames to a page {fps:.1} per second",
            base["lateness_us"]["p99"].as_f64().unwrap_or(f64::NAN), base["missed_deadlines"],
            t["lateness_us"]["p99"].as_f64().unwrap_or(f64::NAN), t["missed_deadlines"]);
        rows.push((base, t, fps));
    }
    let spread = |f: &dyn Fn(&(Value, Value, f64)) -> f64| {
        let v: Vec<f64> = rows.iter().map(f).collect();
        let (m, _, max) = quantiles(v.clone());
        (m, v.iter().copied().fold(f64::INFINITY, f64::min), max)
    };
    let num = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let (b50, blo, bhi) = spread(&|r| num(&r.0["lateness_us"]["p99"]));
    let (c50, clo, chi) = spread(&|r| num(&r.1["lateness_us"]["p99"]));
    let (bm, bmlo, bmhi) = spread(&|r| num(&r.0["missed_deadlines"]));
    let (cm, cmlo, cmhi) = spread(&|r| num(&r.1["missed_deadlines"]));
    println!("median (min to max) of {ROUNDS} interleaved rounds: wake-up lateness p99 without the console {b50:.0} us ({blo:.0} to {bhi:.0}), with 3 watching pages {c50:.0} us ({clo:.0} to {chi:.0}); missed deadlines without {bm:.0} ({bmlo:.0} to {bmhi:.0}), with {cm:.0} ({cmlo:.0} to {cmhi:.0}) of about 5500 periods");
    let (f50, flo, _) = spread(&|r| r.2);
    println!("frames received by a watching page: median {f50:.1} per second, lowest {flo:.1} (target >= 30)");
    let l = page_load(&s, 20);
    let (p50, p99, max) = quantiles(l);
    println!("page load over HTTP (/ and its 5 assets and 2 API calls, 20 loads): p50 {p50:.1} ms, p99 {p99:.1} ms, max {max:.1} ms (target < 1 s)");
}
