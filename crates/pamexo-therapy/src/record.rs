//! What a session writes, as it happens: one [`Row`] per supervisor period and a stream of
//! [`LogEvent`]s. A [`Recorder`] takes them; [`FileRecorder`] writes `trace.csv` and
//! `events.jsonl` directly into the output directory (events flushed at once, the trace every
//! [`FLUSH_ROWS`] rows), so a session killed without warning leaves everything up to its last
//! flush; [`MemoryRecorder`] keeps them for tests.

use crate::ledger::Breach;
use crate::supervisor::{Event, Reaction};
use crate::MUSCLES;
use pamexo_model::{ValveState, MAX_MUSCLES};
use serde_json::json;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// The trace is flushed after this many rows (100 ms at the default 1 ms period).
pub const FLUSH_ROWS: usize = 100;

/// The trace's buffer, bytes: more than [`FLUSH_ROWS`] rows of the longest row (40 numbers of
/// at most 25 characters).
const TRACE_BUFFER: usize = 1 << 18;

/// One row of the session log (one supervisor period).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Time, s.
    pub time: f64,
    /// Exercise index (or -1 outside exercises).
    pub exercise: i32,
    /// Repetition (1-based, 0 outside).
    pub repetition: u32,
    /// Angles, rad (true ones on a simulated plant, else measured).
    pub angle: [f64; 2],
    /// Rates, rad/s.
    pub rate: [f64; 2],
    /// Muscle pressures, Pa abs.
    pub pressure: [f64; MAX_MUSCLES],
    /// Supply line pressure, Pa abs.
    pub supply: f64,
    /// Muscle torque per DOF, N·m.
    pub torque: [f64; 2],
    /// Tensile force per muscle (one of a bank), N: checked against the device's 300 N.
    pub force: [f64; MAX_MUSCLES],
    /// External torque per DOF (a spasm; 0 where unknown), N·m.
    pub external: [f64; 2],
    /// Commanded valves.
    pub command: [ValveState; MAX_MUSCLES],
    /// Valves the supervisor applied.
    pub applied: [ValveState; MAX_MUSCLES],
    /// Valves as they really are (stuck ones included; the applied ones where unknown).
    pub actual: [ValveState; MAX_MUSCLES],
    /// The supply shut-off has been commanded.
    pub shut_off: bool,
    /// The supervisor's reaction in force, if tripped.
    pub reaction: Option<Reaction>,
    /// Deadlines the real-time loop has missed so far (0 when not paced by the clock); for a
    /// live display, not written to the trace.
    pub missed_deadlines: u64,
}

/// A log entry of the event stream.
#[derive(Debug, Clone, PartialEq)]
pub enum LogEvent {
    /// An exercise repetition started.
    RepetitionStart {
        /// Time, s.
        time: f64,
        /// Exercise.
        exercise: usize,
        /// Repetition.
        repetition: u32,
        /// Settings.
        settings: String,
    },
    /// A fault became active in the plant.
    Fault {
        /// Time, s.
        time: f64,
        /// What.
        what: String,
    },
    /// The supervisor tripped, or escalated or found more after its trip.
    Trip(Event),
    /// A limit was crossed (what really happened, not the supervisor's view).
    BreachStart(Breach),
    /// A breach ended (or the session did): its peak excess and the time outside.
    BreachEnd(Breach),
    /// The link to a hardware plant failed, or what the session did about it.
    Link {
        /// Time, s.
        time: f64,
        /// What happened, in words.
        what: String,
    },
    /// The session was interrupted by a signal.
    Interrupted {
        /// Time, s.
        time: f64,
        /// The signal's name.
        signal: String,
    },
    /// The session ended.
    End {
        /// Time, s.
        time: f64,
        /// Whether all exercises ran.
        completed: bool,
    },
}

/// Takes a session's rows and events as they happen.
pub trait Recorder {
    /// One period.
    fn row(&mut self, row: &Row) -> io::Result<()>;
    /// One event.
    fn event(&mut self, event: &LogEvent) -> io::Result<()>;
    /// Makes everything so far durable.
    fn flush(&mut self) -> io::Result<()>;
}

/// Keeps everything in memory.
#[derive(Debug, Default)]
pub struct MemoryRecorder {
    /// Rows.
    pub rows: Vec<Row>,
    /// Events.
    pub events: Vec<LogEvent>,
}

impl Recorder for MemoryRecorder {
    fn row(&mut self, row: &Row) -> io::Result<()> {
        self.rows.push(row.clone());
        Ok(())
    }
    fn event(&mut self, event: &LogEvent) -> io::Result<()> {
        self.events.push(event.clone());
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// Writes `trace.csv` and `events.jsonl` into a directory.
pub struct FileRecorder {
    trace: BufWriter<std::fs::File>,
    events: std::fs::File,
    rows: usize,
}

impl FileRecorder {
    /// Creates (or, when allowed, replaces) `trace.csv` and `events.jsonl` in `dir` and writes
    /// the trace's header.
    pub fn create(dir: &Path) -> io::Result<Self> {
        // the buffer holds more than FLUSH_ROWS rows, so the file is only ever written at the
        // explicit flushes, at the end of a row: a killed session leaves whole lines
        let mut trace =
            BufWriter::with_capacity(TRACE_BUFFER, std::fs::File::create(dir.join("trace.csv"))?);
        let events = std::fs::File::create(dir.join("events.jsonl"))?;
        write!(trace, "time_s,exercise,repetition,theta_fe_deg,theta_ru_deg,omega_fe_deg_per_s,omega_ru_deg_per_s,torque_fe_n_m,torque_ru_n_m,external_fe_n_m,external_ru_n_m")?;
        for n in MUSCLES {
            write!(trace, ",p_{n}_bar_abs")?;
        }
        write!(trace, ",supply_bar_abs")?;
        for n in MUSCLES {
            write!(trace, ",force_{n}_n")?;
        }
        for prefix in ["command", "valve", "actual"] {
            for n in MUSCLES {
                write!(trace, ",{prefix}_{n}_state")?;
            }
        }
        writeln!(trace, ",shut_off,reaction")?;
        trace.flush()?;
        Ok(FileRecorder {
            trace,
            events,
            rows: 0,
        })
    }
}

impl Recorder for FileRecorder {
    fn row(&mut self, r: &Row) -> io::Result<()> {
        let w = &mut self.trace;
        write!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{}",
            r.time,
            r.exercise,
            r.repetition,
            r.angle[0].to_degrees(),
            r.angle[1].to_degrees(),
            r.rate[0].to_degrees(),
            r.rate[1].to_degrees(),
            r.torque[0],
            r.torque[1],
            r.external[0],
            r.external[1]
        )?;
        for p in r.pressure {
            write!(w, ",{}", p / 1e5)?;
        }
        write!(w, ",{}", r.supply / 1e5)?;
        for f in r.force {
            write!(w, ",{f}")?;
        }
        for v in [r.command, r.applied, r.actual] {
            for s in v {
                write!(w, ",{}", s.code())?;
            }
        }
        writeln!(
            w,
            ",{},{}",
            r.shut_off as u8,
            r.reaction.map_or("", Reaction::name)
        )?;
        self.rows += 1;
        if self.rows.is_multiple_of(FLUSH_ROWS) {
            w.flush()?;
        }
        Ok(())
    }

    fn event(&mut self, e: &LogEvent) -> io::Result<()> {
        writeln!(self.events, "{}", event_json(e))?;
        self.events.flush()
    }

    fn flush(&mut self) -> io::Result<()> {
        self.trace.flush()?;
        self.events.flush()
    }
}

fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        json!(v.to_string())
    }
}

/// A breach as JSON.
pub fn breach_json(b: &Breach) -> serde_json::Value {
    json!({
        "limit": b.name,
        "limit_value": b.limit,
        "start_s": b.start,
        "end_s": b.end,
        "peak_excess": b.peak_excess,
        "time_outside_s": b.duration,
        "excused_by_spasm": b.excused,
        "over": b.closed,
    })
}

/// One event as a JSON object (one line of `events.jsonl`).
pub fn event_json(e: &LogEvent) -> serde_json::Value {
    match e {
        LogEvent::RepetitionStart {
            time,
            exercise,
            repetition,
            settings,
        } => {
            json!({"time_s": time, "event": "repetition_start", "exercise": exercise, "repetition": repetition, "settings": settings})
        }
        LogEvent::Fault { time, what } => {
            json!({"time_s": time, "event": "fault_injected", "fault": what})
        }
        LogEvent::Trip(t) => json!({
            "time_s": t.time,
            "event": if t.first { "trip" } else { "finding_after_trip" },
            "kind": t.kind.name(),
            "cause": t.cause,
            "values": t.values.iter().map(|(k, v)| (k.clone(), finite(*v))).collect::<serde_json::Map<_, _>>(),
            "reaction": t.reaction.name(),
            "supply": "shut off and dumped",
        }),
        LogEvent::BreachStart(b) => {
            let mut j = breach_json(b);
            j["event"] = json!("breach_start");
            j["time_s"] = json!(b.start);
            j
        }
        LogEvent::BreachEnd(b) => {
            let mut j = breach_json(b);
            j["event"] = json!("breach_end");
            j["time_s"] = json!(b.end);
            j
        }
        LogEvent::Link { time, what } => {
            json!({"time_s": time, "event": "link", "what": what})
        }
        LogEvent::Interrupted { time, signal } => {
            json!({"time_s": time, "event": "interrupted", "signal": signal})
        }
        LogEvent::End { time, completed } => {
            json!({"time_s": time, "event": "session_end", "completed": completed})
        }
    }
}
