//! A console session in progress: the operator watch that the control loop asks every period
//! (the emergency stop, the operator's heartbeat and connection, the server's signals), and the
//! recorder that writes the session's files and sends decimated frames to the pages.
//!
//! The browser is never in the control loop: the loop runs in its own thread at the
//! supervisor's period and only *reads* the watch's atomics; the pages only set them. A frame
//! is sent every [`FRAME_S`] of plant time; sending never waits (a page that falls behind
//! loses frames, never the loop's deadline).

use pamexo_therapy::record::{event_json, LogEvent, Recorder, Row};
use pamexo_therapy::session::{Stop, StopSource};
use pamexo_therapy::supervisor::EventKind;
use serde_json::json;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

/// Plant time between two frames to the pages, s (50 frames per second).
pub const FRAME_S: f64 = 0.02;

/// Frames kept for a page that opens during a session (30 s).
const HISTORY: usize = 1500;

/// What the loop asks every period. The pages and the signal handlers set it.
pub struct Watch {
    epoch: Instant,
    /// Nanoseconds after `epoch` of the operator's last heartbeat.
    last_beat: AtomicU64,
    estop: AtomicBool,
    /// The operator's connection closed.
    closed: AtomicBool,
    /// The server's signal flag (shared by every session).
    signal: Arc<AtomicUsize>,
    bound: Duration,
}

impl Watch {
    /// A watch whose operator has just beaten.
    pub fn new(signal: Arc<AtomicUsize>, bound: Duration) -> Self {
        Watch {
            epoch: Instant::now(),
            last_beat: AtomicU64::new(0),
            estop: AtomicBool::new(false),
            closed: AtomicBool::new(false),
            signal,
            bound,
        }
    }

    /// The operator's page is there.
    pub fn beat(&self) {
        let ns = self.epoch.elapsed().as_nanos() as u64;
        self.last_beat.store(ns, Ordering::SeqCst);
    }

    /// The emergency stop.
    pub fn emergency_stop(&self) {
        self.estop.store(true, Ordering::SeqCst);
    }

    /// The operator's connection closed.
    pub fn connection_closed(&self) {
        self.closed.store(true, Ordering::SeqCst);
    }
}

impl StopSource for Watch {
    fn stop(&self) -> Option<Stop> {
        if let Some(s) = self.signal.as_ref().stop() {
            return Some(Stop {
                cause: format!(
                    "{} received by the console's server: safe state commanded",
                    s.name
                ),
                ..s
            });
        }
        let lost = |cause: String| {
            Some(Stop {
                kind: EventKind::OperatorLost,
                name: "operator_lost".into(),
                cause,
            })
        };
        if self.estop.load(Ordering::SeqCst) {
            return Some(Stop {
                kind: EventKind::OperatorStop,
                name: "operator_stop".into(),
                cause: "the operator pressed the emergency stop".into(),
            });
        }
        if self.closed.load(Ordering::SeqCst) {
            return lost("the operator's connection closed".into());
        }
        let since = self.epoch.elapsed().as_nanos() as u64 - self.last_beat.load(Ordering::SeqCst);
        if since > self.bound.as_nanos() as u64 {
            return lost(format!(
                "no heartbeat from the operator's page for {:.0} ms (bound {:.0} ms)",
                since as f64 / 1e6,
                self.bound.as_secs_f64() * 1e3
            ));
        }
        None
    }
}

/// Where a session's frames and events go: every page's socket, and a short history.
pub struct Hub {
    pub tx: broadcast::Sender<Arc<str>>,
    history: Mutex<std::collections::VecDeque<Arc<str>>>,
    /// The running session's `started` message, which a page needs before any frame: kept
    /// apart from the history, which drops its oldest messages.
    started: Mutex<Option<Arc<str>>>,
    /// The latest trip not yet acknowledged (`session`, `kind`, `cause`, `reaction`,
    /// `time_s`): a page that opens later raises the same latched alarm.
    alarm: Mutex<Option<serde_json::Value>>,
}

impl Hub {
    pub fn new() -> Self {
        Hub {
            tx: broadcast::channel(4096).0,
            history: Mutex::new(Default::default()),
            started: Mutex::new(None),
            alarm: Mutex::new(None),
        }
    }

    /// Sends to every page; never waits for one. `keep` puts it in the history; the control
    /// thread skips the history when a page holds it.
    pub fn send(&self, msg: String, keep: bool) {
        let msg: Arc<str> = msg.into();
        if keep {
            if let Ok(mut h) = self.history.try_lock() {
                if h.len() >= HISTORY {
                    h.pop_front();
                }
                h.push_back(Arc::clone(&msg));
            }
        }
        let _ = self.tx.send(msg);
    }

    /// The session in progress: its `started` message, then its frames and events of the
    /// last 30 s.
    pub fn history(&self) -> Vec<Arc<str>> {
        let started = self.started.lock().map(|s| s.clone()).unwrap_or(None);
        let h = self.history.lock();
        started
            .into_iter()
            .chain(h.iter().flat_map(|h| h.iter().cloned()))
            .collect()
    }

    /// The latched alarm, if a trip is not yet acknowledged.
    pub fn alarm(&self) -> Option<serde_json::Value> {
        self.alarm.lock().map(|a| a.clone()).unwrap_or(None)
    }

    /// A session's trip raises the latched alarm.
    fn raise(&self, alarm: serde_json::Value) {
        if let Ok(mut a) = self.alarm.lock() {
            *a = Some(alarm);
        }
    }

    /// The alarm of `session` is acknowledged: it is lifted (a later session's stays).
    pub fn acknowledge(&self, session: i64) {
        if let Ok(mut a) = self.alarm.lock() {
            if a.as_ref().is_some_and(|x| x["session"] == session) {
                *a = None;
            }
        }
    }

    /// A new session starts: the last one's frames go, and every page gets `started`.
    pub fn start(&self, started: String) {
        if let Ok(mut h) = self.history.lock() {
            h.clear();
        }
        let msg: Arc<str> = started.into();
        if let Ok(mut s) = self.started.lock() {
            *s = Some(Arc::clone(&msg));
        }
        let _ = self.tx.send(msg);
    }
}

/// Passes everything to the session's files and sends a frame every [`FRAME_S`] (with the
/// largest |torque| and pressure since the last frame, so no peak falls between frames) and
/// every event at once.
pub struct LiveRecorder<'a> {
    inner: &'a mut dyn Recorder,
    hub: &'a Hub,
    session: i64,
    /// Rows between two frames.
    every: u64,
    rows: u64,
    peak_torque: f64,
    peak_pressure: f64,
}

impl<'a> LiveRecorder<'a> {
    pub fn new(inner: &'a mut dyn Recorder, hub: &'a Hub, session: i64, period: f64) -> Self {
        LiveRecorder {
            inner,
            hub,
            session,
            every: ((FRAME_S / period).round() as u64).max(1),
            rows: 0,
            peak_torque: 0.0,
            peak_pressure: 0.0,
        }
    }

    fn frame(&self, r: &Row) -> String {
        let bar: Vec<f64> = r.pressure.iter().map(|p| p / 1e5).collect();
        let code = |v: &[pamexo_model::ValveState]| v.iter().map(|s| s.code()).collect::<Vec<_>>();
        json!({
            "type": "frame",
            "session": self.session,
            "t": r.time,
            "exercise": r.exercise,
            "repetition": r.repetition,
            "angle_deg": [r.angle[0].to_degrees(), r.angle[1].to_degrees()],
            "torque_n_m": r.torque,
            "peak_torque_n_m": self.peak_torque,
            "pressure_bar_abs": bar,
            "peak_pressure_bar_abs": self.peak_pressure / 1e5,
            "supply_bar_abs": r.supply / 1e5,
            "valves": code(&r.applied),
            "actual": code(&r.actual),
            "shut_off": r.shut_off,
            "reaction": r.reaction.map(|x| x.name()),
            "periods": self.rows,
            "missed_deadlines": r.missed_deadlines,
        })
        .to_string()
    }
}

impl Recorder for LiveRecorder<'_> {
    fn row(&mut self, r: &Row) -> std::io::Result<()> {
        self.rows += 1;
        self.peak_torque = r
            .torque
            .iter()
            .fold(self.peak_torque, |a, t| a.max(t.abs()));
        self.peak_pressure = r.pressure.iter().fold(self.peak_pressure, |a, p| a.max(*p));
        if self.rows % self.every == 1 || self.every == 1 {
            self.hub.send(self.frame(r), true);
            self.peak_torque = 0.0;
            self.peak_pressure = 0.0;
        }
        self.inner.row(r)
    }

    fn event(&mut self, e: &LogEvent) -> std::io::Result<()> {
        let result = self.inner.event(e);
        let ev = event_json(e);
        if let LogEvent::Trip(t) = e {
            if t.first {
                self.hub.raise(
                    json!({"session": self.session, "kind": ev["kind"], "cause": ev["cause"],
                    "reaction": ev["reaction"], "time_s": t.time}),
                );
            }
        }
        let msg = json!({"type": "event", "session": self.session, "event": ev});
        self.hub.send(msg.to_string(), true);
        result
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watch_stops_for_each_cause_with_its_own_kind() {
        let sig = Arc::new(AtomicUsize::new(0));
        let w = Watch::new(Arc::clone(&sig), Duration::from_millis(200));
        w.beat();
        assert!(w.stop().is_none());
        w.emergency_stop();
        assert_eq!(w.stop().unwrap().kind, EventKind::OperatorStop);
        let w = Watch::new(Arc::clone(&sig), Duration::from_millis(200));
        w.beat();
        w.connection_closed();
        assert_eq!(w.stop().unwrap().kind, EventKind::OperatorLost);
        let w = Watch::new(Arc::clone(&sig), Duration::from_millis(50));
        w.beat();
        std::thread::sleep(Duration::from_millis(80));
        let s = w.stop().unwrap();
        assert_eq!(s.kind, EventKind::OperatorLost);
        assert!(s.cause.contains("no heartbeat"), "{}", s.cause);
        sig.store(15, Ordering::SeqCst);
        assert_eq!(w.stop().unwrap().name, "SIGTERM");
    }

    #[test]
    fn a_page_joining_a_long_session_gets_its_start_and_the_last_frames() {
        let hub = Hub::new();
        hub.start("started 1".into());
        for k in 0..HISTORY + 10 {
            hub.send(format!("frame {k}"), true);
        }
        let h = hub.history();
        assert_eq!(h.len(), HISTORY + 1);
        assert_eq!(&*h[0], "started 1");
        assert_eq!(&*h[1], "frame 10");
        hub.start("started 2".into());
        assert_eq!(hub.history().len(), 1);
    }
}
