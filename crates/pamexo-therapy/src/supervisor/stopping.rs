//! The stopping check (step 4 of the supervisor): a command is allowed only if the reaction
//! that a trip one period later would take can still stop the wrist inside every limit.
//!
//! From the state predicted one period ahead under the command, the profile's reaction (hold
//! or the staged vent, with the same valve rule as the supervisor after a trip) and, for a
//! profile that holds, also the staged vent (the reaction to a pressure or supply fault) are
//! followed with
//! the nominal model (Eqs. 5-8 and 11, the relief valves included) by RK4 in steps of
//! [`FINE_STEP`] over its first [`FINE_TIME`] and [`STOP_STEP`] after, and every limit of the
//! profile is checked at each step: range, speed, torque
//! (99 % of the limit), pressure (+[`crate::PRESSURE_MARGIN_PA`]) and 300 N per muscle. The
//! reaction is followed for at least [`STOP_MIN`] and until every joint is slower than
//! [`REST_SPEED`] and accelerates less than [`REST_ACCEL`], at most [`STOP_HORIZON`]. A breach on the way trips the supervisor now,
//! while the reaction from the present state (checked one period earlier) still holds.
//!
//! By induction the check holds on the nominal plant: the state a trip starts from was the
//! start of a stopping check one period before. What a fault adds before it is detected is
//! what the single-fault campaigns measure.

use super::{limits_label, Finding, Reaction, Supervisor};
use pamexo_model::orifice::Restriction;
use pamexo_model::{ValveState, MAX_DOF, MAX_MUSCLES, MAX_STATE};

/// Longest step of the stopping check after its first [`FINE_TIME`], s, and never more than
/// 80 % of the midpoint rule's stability limit 2 J / B of the most damped joint (1.7 ms on the
/// wrist-paper radial/ulnar joint with a passive wrist): against a 0.1 ms run the largest
/// excursion moves by less than 2 % (`tests/stopping.rs`).
pub const STOP_STEP: f64 = 4e-3;

/// The first part of the reaction, where the pressures still drive the wrist and its speed
/// peaks, is followed in steps of [`FINE_STEP`] for this long, s.
pub const FINE_TIME: f64 = 4e-3;

/// Step of the first [`FINE_TIME`], s: the speed's peak is sampled at least this finely.
pub const FINE_STEP: f64 = 1e-3;

/// Shortest reaction the stopping check follows, s: long enough for a held joint (above
/// 60 rad/s) to turn a torque imbalance into motion.
pub const STOP_MIN: f64 = 0.03;

/// Longest reaction the stopping check follows, s.
pub const STOP_HORIZON: f64 = 0.2;

/// Share of the speed limit the stopping path keeps clear: what a fault adds before it is
/// detected (a leak at a long period on a light joint, measured at 4.5 % in the randomised
/// protocol campaign) must not carry the reaction over the limit. Not kept on the dump path
/// ([`Supervisor::stopping_path`] with [`Reaction::VentNow`]): the faults that trip into it add
/// none of the device's speed.
pub const STOP_SPEED_GUARD: f64 = 0.1;

/// What the stopping path keeps clear of each end of the range, rad (0.01 degrees): what a
/// leak below the detection floor drifts the wrist by while the reaction runs (the fault-domain
/// grid measured 0.00014 degrees, a 0.02 mm² leak on a wrist without stiffness at 0.1 ms). Not
/// kept on the dump path, as [`STOP_SPEED_GUARD`].
pub const STOP_RANGE_GUARD: f64 = 0.01 * std::f64::consts::PI / 180.0;

/// Below this speed on every joint (after [`STOP_MIN`]) the reaction has stopped the wrist,
/// rad/s (1 deg/s).
pub const REST_SPEED: f64 = std::f64::consts::PI / 180.0;

/// Below this angular acceleration on every joint (with [`REST_SPEED`]) the wrist is at rest,
/// rad/s² (20 deg/s²).
pub const REST_ACCEL: f64 = 20.0 * std::f64::consts::PI / 180.0;

/// Two starts closer than this in every angle (rad), rate (rad/s) and pressure (Pa) give
/// paths that differ by less than half of [`SLACK`] (`tests/stopping.rs` measures the
/// sensitivity): a start near the last one that passed with that much to spare is not followed
/// again (a wrist at rest, or moving slowly; at short periods, consecutive periods).
pub const SAME_START: [f64; 3] = [2e-4, 5e-3, 50.0];

/// What a passed path must keep from every limit for a nearby start ([`SAME_START`]) to reuse
/// it: range (rad), speed (rad/s), torque (N·m): 2 degrees, 4 deg/s, 0.1 N·m. The staged
/// vent's valve rule decides on thresholds, so a nearby start can take another valve step and
/// its path moves by more than a smooth sensitivity would say (`tests/stopping.rs`: up to
/// 0.029 degrees, 1.47 deg/s and 0.030 N·m on the wrist-paper plant).
pub const SLACK: [f64; 3] = [0.034_906_6, 0.069_813_2, 0.1];

impl Supervisor {
    /// The first limit that the profile's reaction, started in state `start`, would break
    /// before the wrist comes to rest (module docs).
    pub(super) fn stopping(&self, start: &[f64; MAX_STATE]) -> Option<Finding> {
        if self
            .stop_passed
            .get()
            .is_some_and(|p| self.same_start(&p, start))
        {
            return None;
        }
        let mut slack = [f64::INFINITY; 3];
        let profile = self.profile_reaction();
        // the profile's reaction (to a limit, a sensor, a signal) and, for a profile that
        // holds, the staged vent (to a pressure or supply fault) must both stop the wrist. The
        // dump (to a spasm or an overpressure) is not followed here yet: it swung the radial/ulnar
        // joint to its speed limit from planned holds (measured on the previous calibration,
        // docs/decisions.md D56), and a check that refuses those holds needs the planner to agree
        let reactions: &[Reaction] = if profile == Reaction::Vent {
            &[Reaction::Vent]
        } else {
            &[Reaction::Hold, Reaction::Vent]
        };
        let mut found = None;
        for &r in reactions {
            let (f, steps) = self.follow(r, start, (None, false), |_, y, torque| {
                let s = self.slack(y, torque);
                for (a, b) in slack.iter_mut().zip(s) {
                    *a = a.min(b);
                }
            });
            let (s, n) = self.stopping_work.get();
            self.stopping_work.set((s + steps as u64, n + 1));
            if f.is_some() {
                found = f;
                break;
            }
        }
        let roomy = slack.iter().zip(SLACK).all(|(s, need)| *s >= need);
        self.stop_passed
            .set((found.is_none() && roomy).then_some(*start));
        found
    }

    /// How far state `y` (muscle torques `torque`) keeps from the range, the speed limit and
    /// the torque limit, over every DOF.
    fn slack(&self, y: &[f64; MAX_STATE], torque: &[f64; MAX_DOF]) -> [f64; 3] {
        let m = &self.predict;
        let p = &self.profile;
        let mut s = [f64::INFINITY; 3];
        for k in 0..m.dofs() {
            let (lo, hi) = p.range[k];
            let a = y[m.angle_index(k)];
            s[0] = s[0].min(a - lo).min(hi - a);
            s[1] = s[1].min(p.max_speed - y[m.rate_index(k)].abs());
            s[2] = s[2].min(p.torque_limit - torque[k].abs());
        }
        s
    }

    fn same_start(&self, a: &[f64; MAX_STATE], b: &[f64; MAX_STATE]) -> bool {
        let m = &self.predict;
        let near = |j: usize, tol: f64| (a[j] - b[j]).abs() <= tol;
        (0..m.dofs())
            .all(|k| near(m.angle_index(k), SAME_START[0]) && near(m.rate_index(k), SAME_START[1]))
            && (0..m.muscle_count()).all(|i| near(m.pressure_index(i), SAME_START[2]))
    }

    /// Follows reaction `r` from `start`, with muscle `leak.0` leaking through the orifice
    /// `leak.1` when given; `visit(t, y)` sees every step. Returns the first breach and the
    /// steps taken; with `through` the path goes on past a breach to rest or the horizon.
    pub(super) fn follow(
        &self,
        r: Reaction,
        start: &[f64; MAX_STATE],
        (leak, through): (Option<(usize, &Restriction)>, bool),
        mut visit: impl FnMut(f64, &[f64; MAX_STATE], &[f64; MAX_DOF]),
    ) -> (Option<Finding>, usize) {
        let m = &self.predict;
        let (n, n_m, n_d) = (m.state_len(), m.muscle_count(), m.dofs());
        let exhaust = [ValveState::Exhaust; MAX_MUSCLES];
        let mut y = *start;
        let mut t = 0.0;
        let mut steps = 0;
        let horizon = self.config.stop_horizon;
        let mut valves = [ValveState::Block; MAX_MUSCLES];
        let mut decide_at = 0.0;
        let mut first = None;
        // the guard keeps room for what an undetected fault adds; the faults that trip into the
        // dump add none of the device's own (a spasm's speed is the patient's, an overpressure
        // adds none), so the dump keeps the full limit
        let speed_limit = if r == Reaction::VentNow {
            self.profile.max_speed
        } else {
            (1.0 - STOP_SPEED_GUARD) * self.profile.max_speed
        };
        // the same for the range: a leak below the detection floor drifts the wrist on while
        // the reaction runs
        let range_guard = if r == Reaction::VentNow {
            0.0
        } else {
            STOP_RANGE_GUARD
        };
        // the midpoint rule is stable for h < 2 J / B on a joint's damping
        let coarse = m.joints().iter().fold(self.config.stop_step, |h, j| {
            h.min(0.8 * 2.0 * j.inertia / (j.damping + j.wrist_damping).max(1e-12))
        });
        loop {
            if !y[..n].iter().all(|v| v.is_finite()) {
                // the prediction itself failed: no proof of a safe stop
                return (Some(self.failed_prediction(r, t)), steps);
            }
            // one evaluation per step serves the valve rule and the limits (a muscle's force
            // does not depend on its valve)
            let obs = m.observe(&exhaust[..n_m], &y[..n]);
            visit(t, &y, &obs.torque);
            if t > 0.0 {
                let label = || limits_label(r, t);
                let f = self.limits_with(
                    &label,
                    &y,
                    &obs.torque,
                    &obs.force,
                    self.profile_reaction(),
                    (speed_limit, range_guard),
                );
                if f.is_some() && !through {
                    return (f, steps);
                }
                first = first.or(f);
            }
            // at rest: slow and not accelerating (a held joint at a turning point is slow too)
            let at_rest = (0..n_d).all(|k| {
                let (a, w) = (y[m.angle_index(k)], y[m.rate_index(k)]);
                let accel = m.joints()[k].angular_acceleration(obs.torque[k], a, w);
                w.abs() < REST_SPEED && accel.abs() < REST_ACCEL
            });
            if t >= horizon - 1e-12 || (t >= STOP_MIN - 1e-12 && at_rest) {
                return (first, steps);
            }
            let step = if t < FINE_TIME - 1e-12 {
                FINE_STEP
            } else {
                coarse
            };
            // the supervisor decides its valves once a period, at the period's start; a period
            // shorter than the step is decided at the step
            if t >= decide_at - 1e-12 {
                valves = match r {
                    // the torque is at hand: the vent rules without a second evaluation
                    Reaction::Vent | Reaction::VentNow => {
                        self.staged_vent(&y, &obs.torque, r == Reaction::Vent)
                    }
                    Reaction::Hold => self.valves_for(r, &y),
                };
                decide_at = t + self.config.period.max(step);
            }
            // the dump valves open their response time after the trip, a step boundary
            let dump = match (r, &self.dump) {
                (Reaction::VentNow, Some((orifice, response))) => {
                    if t < response - 1e-12 {
                        decide_at = decide_at.min(*response);
                        None
                    } else {
                        Some(orifice)
                    }
                }
                _ => None,
            };
            let h = step.min(decide_at - t).max(1e-9);
            y = midpoint(m, &valves[..n_m], (dump, leak), &y, h);
            t += h;
            steps += 1;
        }
    }

    fn failed_prediction(&self, r: Reaction, t: f64) -> Finding {
        Finding {
            kind: super::EventKind::Limit,
            cause: format!(
                "the stopping prediction ({}) failed {:.0} ms after the next period",
                r.name(),
                t * 1e3
            ),
            values: vec![("stopping_time_ms".into(), t * 1e3)],
            reaction: r,
        }
    }

    /// The reaction `r` followed from `start` as the stopping check does (the dump,
    /// [`Reaction::VentNow`], with the dump valves of [`super::SupervisorConfig::muscle_dump`]):
    /// the time and state of every step, and the first breach (for tests and figures).
    pub fn stopping_path(
        &self,
        r: Reaction,
        start: &[f64; MAX_STATE],
    ) -> (Vec<(f64, [f64; MAX_STATE])>, Option<String>) {
        let mut path = Vec::new();
        let (f, _) = self.follow(r, start, (None, false), |t, y, _| path.push((t, *y)));
        (path, f.map(|f| f.cause))
    }
}

/// One step of the explicit midpoint rule (second order, two evaluations).
fn midpoint(
    m: &pamexo_model::Model,
    valves: &[ValveState],
    vents: Vents,
    y: &[f64; MAX_STATE],
    h: f64,
) -> [f64; MAX_STATE] {
    let n = m.state_len();
    let (mut k1, mut k2) = ([0.0; MAX_STATE], [0.0; MAX_STATE]);
    rhs(m, valves, vents, &y[..n], &mut k1[..n]);
    let mut mid = *y;
    for j in 0..n {
        mid[j] += 0.5 * h * k1[j];
    }
    rhs(m, valves, vents, &mid[..n], &mut k2[..n]);
    let mut out = *y;
    for j in 0..n {
        out[j] += h * k2[j];
    }
    out
}

/// What vents a muscle to atmosphere beside its directional valve on the stopping path: every
/// muscle's dump valve (when open), and one muscle's leak.
type Vents<'a> = (Option<&'a Restriction>, Option<(usize, &'a Restriction)>);

/// The model's right-hand side (Eqs. 5-8, 11) with, when given, every muscle's dump valve open
/// and one muscle leaking: an isothermal outflow to atmosphere through each orifice (Eq. 6 with
/// the flow of Eqs. 1-2), as the simulated plant has it.
fn rhs(
    m: &pamexo_model::Model,
    valves: &[ValveState],
    (dump, leak): Vents,
    y: &[f64],
    dy: &mut [f64],
) {
    m.rhs(valves, y, dy);
    if dump.is_some() || leak.is_some() {
        crate::vent::subtract_outflow(m, valves, y, dy, |i| {
            let leaking = leak.filter(|(j, _)| *j == i).map(|(_, r)| r);
            dump.into_iter().chain(leaking)
        });
    }
}
