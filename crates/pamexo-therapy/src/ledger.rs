//! The breach ledger: every limit of the profile checked on what really happened, every period,
//! before and after a trip, independent of the supervisor's verdict. A breach is recorded with
//! its limit, its peak excess and the time spent outside.
//!
//! One exception is stated, not hidden: a departure from the range of motion or the speed
//! limit is *excused* when an external torque (a spasm) pushed the joint that way and the
//! muscles applied no torque in that direction (at most [`EXCUSE_TORQUE`]) at every sample of
//! the breach. An excused breach is still recorded and reported.

use crate::plant::Truth;
use crate::profile::Profile;
use crate::{DEVICE_FORCE_LIMIT_N, PRESSURE_MARGIN_PA};
use pamexo_model::{MAX_DOF, MAX_MUSCLES};

/// Muscle torque toward an excursion that still counts as none, N·m.
pub const EXCUSE_TORQUE: f64 = 0.01;

/// What a limit bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// |muscle torque| on a DOF, N·m.
    Torque(usize),
    /// Angle of a DOF against its range, rad.
    Angle(usize),
    /// |rate| of a DOF, rad/s.
    Speed(usize),
    /// Pressure of a muscle, Pa abs.
    Pressure(usize),
    /// Tensile force of a muscle, N.
    Force(usize),
}

/// One breach: from its start until the quantity is back inside (or the session ended).
#[derive(Debug, Clone, PartialEq)]
pub struct Breach {
    /// What.
    pub quantity: Quantity,
    /// Name of the limit, e.g. `torque_fe` or `pressure_fe_ext`.
    pub name: String,
    /// The limit, in display units (N m, deg, deg/s, bar abs, N).
    pub limit: f64,
    /// Start, s.
    pub start: f64,
    /// End, s (the last sample outside).
    pub end: f64,
    /// Largest excess beyond the limit, in display units.
    pub peak_excess: f64,
    /// Time outside, s (samples × period).
    pub duration: f64,
    /// Whether the spasm exception holds at every sample (module docs).
    pub excused: bool,
    /// Whether it is over.
    pub closed: bool,
}

/// The ledger of a session.
pub struct Ledger {
    profile: Profile,
    /// Every limit checked, with its name, built once.
    quantities: Vec<(Quantity, String)>,
    open: Vec<Breach>,
    /// Closed breaches, in the order they ended.
    pub closed: Vec<Breach>,
}

impl Ledger {
    /// A ledger for `profile` on a plant with these DOF and muscle names.
    pub fn new(profile: &Profile, dofs: &[String], muscles: &[String]) -> Self {
        let mut quantities = Vec::with_capacity(3 * MAX_DOF + 2 * MAX_MUSCLES);
        for (k, d) in dofs.iter().enumerate() {
            quantities.push((Quantity::Torque(k), format!("torque_{d}")));
            quantities.push((Quantity::Angle(k), format!("range_{d}")));
            quantities.push((Quantity::Speed(k), format!("speed_{d}")));
        }
        for (i, n) in muscles.iter().enumerate() {
            quantities.push((Quantity::Pressure(i), format!("pressure_{n}")));
            quantities.push((Quantity::Force(i), format!("force_{n}")));
        }
        Ledger {
            profile: profile.clone(),
            quantities,
            open: Vec::new(),
            closed: Vec::new(),
        }
    }

    /// (limit in display units, excess in display units, excusable as a start, excusable as a
    /// continuation) of `q` at one sample; `excess > 0` means outside.
    fn excess(&self, q: Quantity, x: &Truth) -> (f64, f64, (bool, bool)) {
        let p = &self.profile;
        match q {
            Quantity::Torque(k) => (
                p.torque_limit,
                x.torque[k].abs() - p.torque_limit,
                (false, false),
            ),
            Quantity::Angle(k) => {
                let (lo, hi) = p.range[k];
                let a = x.angle[k];
                let (excess, dir, limit) = if a < lo {
                    (lo - a, -1.0, lo)
                } else {
                    (a - hi, 1.0, hi)
                };
                (limit.to_degrees(), excess.to_degrees(), excused(x, k, dir))
            }
            Quantity::Speed(k) => {
                let w = x.rate[k];
                (
                    p.max_speed.to_degrees(),
                    (w.abs() - p.max_speed).to_degrees(),
                    excused(x, k, w.signum()),
                )
            }
            Quantity::Pressure(i) => (
                (p.max_pressure + PRESSURE_MARGIN_PA) / 1e5,
                (x.pressure[i] - p.max_pressure - PRESSURE_MARGIN_PA) / 1e5,
                (false, false),
            ),
            Quantity::Force(i) => (
                DEVICE_FORCE_LIMIT_N,
                x.force[i] - DEVICE_FORCE_LIMIT_N,
                (false, false),
            ),
        }
    }

    /// Adds the sample at `time` (one period `dt` long); returns the breaches that started and
    /// those that ended with it.
    pub fn sample(&mut self, time: f64, dt: f64, x: &Truth) -> (Vec<Breach>, Vec<Breach>) {
        let mut started = Vec::new();
        let mut ended = Vec::new();
        for (q, name) in &self.quantities {
            let q = *q;
            let (limit, excess, excusable) = self.excess(q, x);
            let at = self.open.iter().position(|b| b.quantity == q);
            match (at, excess > 0.0) {
                (None, true) => {
                    let b = Breach {
                        quantity: q,
                        name: name.clone(),
                        limit,
                        start: time,
                        end: time,
                        peak_excess: excess,
                        duration: dt,
                        excused: excusable.0,
                        closed: false,
                    };
                    started.push(b.clone());
                    self.open.push(b);
                }
                (Some(j), true) => {
                    let b = &mut self.open[j];
                    b.end = time;
                    b.peak_excess = b.peak_excess.max(excess);
                    b.duration += dt;
                    b.excused &= excusable.1;
                }
                (Some(j), false) => {
                    let mut b = self.open.remove(j);
                    b.closed = true;
                    ended.push(b.clone());
                    self.closed.push(b);
                }
                (None, false) => {}
            }
        }
        (started, ended)
    }

    /// Closes the ledger: open breaches end with the session.
    pub fn finish(&mut self) -> Vec<Breach> {
        let open = std::mem::take(&mut self.open);
        self.closed.extend(open.iter().cloned());
        open
    }

    /// Every breach, closed or open.
    pub fn all(&self) -> impl Iterator<Item = &Breach> {
        self.closed.iter().chain(self.open.iter())
    }
}

/// The spasm exception at one sample of DOF `k` for an excursion of sign `dir`: (as the start of
/// a breach: an external torque toward it and no muscle torque toward it; as its continuation:
/// no muscle torque toward it).
fn excused(x: &Truth, k: usize, dir: f64) -> (bool, bool) {
    let device_clear = x.torque[k] * dir <= EXCUSE_TORQUE;
    let pushed = x.external[k] * dir > 0.0;
    (pushed && device_clear, device_clear)
}
