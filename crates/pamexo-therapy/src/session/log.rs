//! What a session leaves in memory ([`SessionLog`]): its events, breaches, peaks, the signal or
//! link failure or failed write that ended it, its timing and each tracking exercise's error.

use super::*;

/// The largest values a session reached (what really happened).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Peaks {
    /// Largest |muscle torque| on any DOF, N·m.
    pub torque: f64,
    /// Range reached per DOF (min, max), rad.
    pub range: [(f64, f64); 2],
    /// Largest |rate| per DOF, rad/s.
    pub speed: [f64; 2],
    /// Largest muscle pressure, Pa abs.
    pub pressure: f64,
}

impl Peaks {
    pub(super) fn add(&mut self, x: &Truth) {
        for k in 0..2 {
            self.torque = self.torque.max(x.torque[k].abs());
            self.range[k].0 = self.range[k].0.min(x.angle[k]);
            self.range[k].1 = self.range[k].1.max(x.angle[k]);
            self.speed[k] = self.speed[k].max(x.rate[k].abs());
        }
        for p in x.pressure {
            self.pressure = self.pressure.max(p);
        }
    }
}

/// What a session did (the rows went to the [`Recorder`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SessionLog {
    /// The protocol.
    pub protocol: Protocol,
    /// Events in time order.
    pub events: Vec<LogEvent>,
    /// Repetitions done per exercise.
    pub repetitions_done: Vec<u32>,
    /// Every limit breach, closed or open at the end.
    pub breaches: Vec<Breach>,
    /// Peaks.
    pub peaks: Peaks,
    /// Plant time at the end, s.
    pub duration: f64,
    /// The signal that interrupted the session, if one did.
    pub interrupted: Option<String>,
    /// Whether every exercise ran without a trip.
    pub completed: bool,
    /// The failure of the link to a hardware plant that ended the session, if one did.
    pub link_lost: Option<String>,
    /// The real-time loop's deadline accounting, when the session was paced by the clock.
    pub timing: Option<crate::realtime::Timing>,
    /// Per exercise, the tracking error of a tracking exercise.
    pub tracking: Vec<Option<TrackingError>>,
    /// The largest model residuals the supervisor saw before a trip (the floor its thresholds
    /// must stand above).
    pub residuals: crate::supervisor::Residuals,
    /// The first failed write of the session's log (a full disk, an I/O error): the session
    /// tripped on it, held the safe state and recorded what it still could.
    pub write_failed: Option<String>,
    /// When the session started, by the wall clock: seconds since 1970 (UTC).
    pub started_utc: f64,
}

impl SessionLog {
    /// The first trip, if any.
    pub fn trip(&self) -> Option<&Event> {
        self.events.iter().find_map(|e| match e {
            LogEvent::Trip(t) if t.first => Some(t),
            _ => None,
        })
    }

    /// Breaches not excused by a spasm.
    pub fn unexcused(&self) -> impl Iterator<Item = &Breach> {
        self.breaches.iter().filter(|b| !b.excused)
    }

    /// The last line a session prints: completed, stopped, interrupted, and any breach.
    pub fn verdict(&self) -> String {
        let outcome = match (&self.interrupted, self.trip()) {
            (Some(sig), _) => format!("interrupted by {sig}: safe state commanded"),
            (None, Some(t)) if t.kind == crate::supervisor::EventKind::Communication => format!(
                "stopped at {:.3} s: the link to the plant failed ({}); the safe state was commanded again, and the device's watchdog vents if the link cannot carry it",
                t.time,
                t.cause
            ),
            (None, Some(t)) => format!(
                "stopped by the supervisor at {:.3} s ({}, {}); not resumed",
                t.time,
                t.kind.name(),
                t.reaction.name()
            ),
            (None, None) => "completed".into(),
        };
        let outcome = match (&self.link_lost, self.trip()) {
            (Some(cause), Some(t)) if t.kind != crate::supervisor::EventKind::Communication => {
                format!("{outcome}; then the link failed ({cause})")
            }
            _ => outcome,
        };
        let bad: Vec<_> = self.unexcused().collect();
        let excused = self.breaches.len() - bad.len();
        let excused = if excused > 0 {
            format!("; {excused} excursion(s) by a spasm's own torque with no muscle torque toward them")
        } else {
            String::new()
        };
        if bad.is_empty() {
            format!("{outcome}; no limit breached{excused}")
        } else {
            let names: Vec<String> = bad
                .iter()
                .map(|b| format!("{} by {:.4} for {:.3} s", b.name, b.peak_excess, b.duration))
                .collect();
            format!("{outcome}; LIMIT BREACHED: {}{excused}", names.join(", "))
        }
    }
}

/// How closely a tracking exercise followed its reference (all repetitions), from the angle
/// sensor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrackingError {
    /// Samples.
    pub samples: u64,
    /// Sum of squared errors, rad².
    pub sum_sq: f64,
    /// Largest |error|, rad.
    pub max: f64,
}

impl TrackingError {
    pub(super) fn add(&mut self, e: f64) {
        self.samples += 1;
        self.sum_sq += e * e;
        self.max = self.max.max(e.abs());
    }

    /// Root-mean-square error, rad.
    pub fn rms(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            (self.sum_sq / self.samples as f64).sqrt()
        }
    }
}
