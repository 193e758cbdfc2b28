//! The PD controller with acceleration feedforward of the paper (Sect. 6 is missing from our
//! copy; `docs/model.md` fixes it): on one DOF driven in mode 1, the antagonist stays at atmospheric
//! pressure and the agonist's pressure is commanded so that its force makes the torque
//!
//! tau_cmd = I theta_d'' + K_p e + K_d e' [+ (B_v + B_j) theta_d' + k_j theta_d],  e = theta_d - theta,
//!
//! by inverting Sarosi's Eq. (3) at the agonist's current contraction. The command is clamped to
//! [atmosphere, supply]. How the pressure is made is a choice ([`PressureSource`]): an ideal
//! source (the chamber follows the command at once) or a first-order lag
//! dP/dt = (P_cmd - P) / tau. The mechanics are the model's Eqs. (8)/(11).

use crate::integrate::dopri5::Dopri5;
use crate::integrate::{OdeSystem, SegmentEnd, Sink, Tolerances};
use pamexo_model::{ForceLaw, Model, ValveState, MAX_MUSCLES, MAX_STATE};

/// How the agonist's pressure follows its command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PressureSource {
    /// P = P_cmd at every instant.
    Ideal,
    /// dP/dt = (P_cmd - P) / tau, tau in s.
    Lag {
        /// Time constant, s.
        tau: f64,
    },
    /// The agonist's own 5/3 valve and flow-control valve (the orifice model, Eqs. 1-2, with the
    /// chamber Eqs. 5-6), switched by a sampled hysteresis controller: every `period` s it
    /// charges if P < P_cmd - band, exhausts if P > P_cmd + band, blocks otherwise.
    OnOff {
        /// Hysteresis half-band, Pa.
        band: f64,
        /// Switching period, s.
        period: f64,
    },
}

/// A minimum-jerk move from 0 to `amplitude` (rad) in `duration` (s), then held
/// (Flash and Hogan 1985): theta_d = A (10 s³ - 15 s⁴ + 6 s⁵), s = t / T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MinimumJerk {
    /// Final angle, rad.
    pub amplitude: f64,
    /// Duration, s.
    pub duration: f64,
}

impl MinimumJerk {
    /// (theta_d, theta_d', theta_d'') at `t`.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let tt = self.duration;
        if t >= tt {
            return (self.amplitude, 0.0, 0.0);
        }
        let s = (t / tt).max(0.0);
        let a = self.amplitude;
        (
            a * s * s * s * (10.0 - 15.0 * s + 6.0 * s * s),
            a * 30.0 * s * s * (1.0 - s) * (1.0 - s) / tt,
            a * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (tt * tt),
        )
    }
}

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller {
    /// Proportional gain, N·m/rad.
    pub kp: f64,
    /// Derivative gain, N·m·s/rad.
    pub kd: f64,
    /// Add the known damping and stiffness terms to the feedforward.
    pub compensate_joint: bool,
    /// Pressure generation.
    pub source: PressureSource,
}

impl Controller {
    /// Gains by pole placement: the error dynamics I e'' + (B + K_d) e' + K_p e = 0 of the
    /// nominal plant with damping `damping` (N·m·s/rad) get a double pole at -`bandwidth`
    /// (rad/s): K_p = I w², K_d = 2 I w - B (not below 0).
    pub fn pole_placement(
        inertia: f64,
        damping: f64,
        bandwidth: f64,
        source: PressureSource,
    ) -> Self {
        Controller {
            kp: inertia * bandwidth * bandwidth,
            kd: (2.0 * inertia * bandwidth - damping).max(0.0),
            compensate_joint: true,
            source,
        }
    }
}

/// The closed loop: model + controller + reference, as an ODE.
struct Loop<'a> {
    model: &'a Model,
    dof: usize,
    agonist: usize,
    antagonist: usize,
    controller: Controller,
    reference: MinimumJerk,
    /// The agonist's valve state during this control period (on/off source only).
    valve: ValveState,
}

impl Loop<'_> {
    /// The commanded agonist pressure (Pa abs) at state `y` and time `t`.
    fn command(&self, t: f64, y: &[f64]) -> f64 {
        pressure_command(
            self.model,
            self.dof,
            self.agonist,
            self.antagonist,
            &self.controller,
            self.reference.at(t),
            y,
        )
    }

    /// The state the muscles act with at `t`: `y`, with the agonist at its command (ideal
    /// source) and the antagonist at atmosphere (every source but the on/off valve, which
    /// integrates both pressures).
    fn acting(&self, t: f64, y: &[f64]) -> [f64; MAX_STATE] {
        let m = self.model;
        let n = m.state_len();
        let mut ys = [0.0; MAX_STATE];
        ys[..n].copy_from_slice(&y[..n]);
        if let PressureSource::OnOff { .. } = self.controller.source {
            return ys;
        }
        if self.controller.source == PressureSource::Ideal {
            ys[m.pressure_index(self.agonist)] = self.command(t, y);
        }
        ys[m.pressure_index(self.antagonist)] = m.environment().atmosphere;
        ys
    }
}

/// The agonist pressure (Pa abs) that makes the torque of the PD law with acceleration
/// feedforward (module docs) at state `y`, for the desired (angle rad, rate rad/s, acceleration
/// rad/s²) `desired` on DOF `dof`: Sarosi's Eq. (3) inverted at the agonist's contraction,
/// clamped to [atmosphere, supply].
pub fn pressure_command(
    m: &Model,
    dof: usize,
    agonist: usize,
    antagonist: usize,
    controller: &Controller,
    desired: (f64, f64, f64),
    y: &[f64],
) -> f64 {
    let joint = &m.joints()[dof];
    let (td, wd, ad) = desired;
    let theta = y[m.angle_index(dof)];
    let omega = y[m.rate_index(dof)];
    let mut tau = joint.inertia * ad + controller.kp * (td - theta) + controller.kd * (wd - omega);
    if controller.compensate_joint {
        tau += (joint.damping + joint.wrist_damping) * wd + joint.wrist_stiffness * td;
    }
    let valves = [ValveState::Block; MAX_MUSCLES];
    let obs = m.observe(&valves[..m.muscle_count()], y);
    let ag = &m.muscles()[agonist];
    let an = &m.muscles()[antagonist];
    // tau = count (a_ag F_ag + a_an F_an): the agonist force that makes tau_cmd
    let f_an = obs.force[antagonist];
    let f_cmd = (tau / ag.count - an.arms[dof] * f_an) / ag.arms[dof];
    // the law's own force is F / s (force-law scale s)
    let f_law = f_cmd / ag.force_scale;
    let env = m.environment();
    let p_gauge = match ag.force_law {
        ForceLaw::Sarosi(c) => c.pressure_for_force(obs.contraction[agonist], f_law.max(0.0)),
        _ => None,
    };
    (p_gauge.unwrap_or(env.supply - env.atmosphere) + env.atmosphere)
        .clamp(env.atmosphere, env.supply)
}

/// The agonist's valve of the sampled hysteresis controller ([`PressureSource::OnOff`]):
/// charge below `p_cmd - band`, exhaust above `p_cmd + band`, block between (Pa).
pub fn on_off(p: f64, p_cmd: f64, band: f64) -> ValveState {
    if p < p_cmd - band {
        ValveState::Charge
    } else if p > p_cmd + band {
        ValveState::Exhaust
    } else {
        ValveState::Block
    }
}

impl OdeSystem for Loop<'_> {
    fn len(&self) -> usize {
        self.model.state_len()
    }
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let m = self.model;
        let n = m.state_len();
        if let PressureSource::OnOff { .. } = self.controller.source {
            // the real valves: the agonist's as decided for this period, the antagonist vented
            let mut valves = [ValveState::Block; MAX_MUSCLES];
            valves[self.agonist] = self.valve;
            valves[self.antagonist] = ValveState::Exhaust;
            m.rhs(&valves[..m.muscle_count()], &y[..n], dy);
            return;
        }
        let p_cmd = self.command(t, y);
        let ys = self.acting(t, y);
        let pa = m.pressure_index(self.agonist);
        let valves = [ValveState::Block; MAX_MUSCLES];
        m.rhs(&valves[..m.muscle_count()], &ys[..n], dy);
        for i in 0..m.muscle_count() {
            dy[m.pressure_index(i)] = 0.0;
        }
        if let PressureSource::Lag { tau } = self.controller.source {
            dy[pa] = (p_cmd - y[pa]) / tau;
        }
    }
}

/// One sample of a tracking run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingSample {
    /// Time, s.
    pub time: f64,
    /// Reference angle, rad.
    pub reference: f64,
    /// Angle, rad.
    pub angle: f64,
    /// Agonist pressure, Pa abs.
    pub pressure: f64,
    /// Commanded agonist pressure, Pa abs.
    pub command: f64,
    /// Torque of the muscles on the DOF (Eq. 8's tau), N·m.
    pub torque: f64,
}

struct Collect<'a> {
    lp: &'a Loop<'a>,
    dt: f64,
    next: usize,
    count: usize,
    out: Vec<TrackingSample>,
}

impl Sink for Collect<'_> {
    fn next_time(&self) -> Option<f64> {
        (self.next < self.count).then_some(self.next as f64 * self.dt)
    }
    fn emit(&mut self, t: f64, y: &[f64]) {
        let m = self.lp.model;
        let command = self.lp.command(t, y);
        let pressure = if self.lp.controller.source == PressureSource::Ideal {
            command
        } else {
            y[m.pressure_index(self.lp.agonist)]
        };
        self.out.push(TrackingSample {
            time: t,
            reference: self.lp.reference.at(t).0,
            angle: y[m.angle_index(self.lp.dof)],
            pressure,
            command,
            torque: m.torques(&self.lp.acting(t, y)[..m.state_len()])[self.lp.dof],
        });
        self.next += 1;
    }
}

/// Runs the tracking loop on DOF `dof` of `model` with muscle `agonist` pulling towards the
/// target and `antagonist` at atmosphere, from rest at theta = 0, for `end_time` s, sampled every
/// `dt` s. Returns the samples.
#[allow(clippy::too_many_arguments)]
pub fn track(
    model: &Model,
    dof: usize,
    agonist: usize,
    antagonist: usize,
    controller: Controller,
    reference: MinimumJerk,
    end_time: f64,
    dt: f64,
) -> Result<Vec<TrackingSample>, crate::SimError> {
    let mut lp = Loop {
        model,
        dof,
        agonist,
        antagonist,
        controller,
        reference,
        valve: ValveState::Block,
    };
    let n = model.state_len();
    let mut y = [0.0; MAX_STATE];
    let env = model.environment();
    for i in 0..model.muscle_count() {
        y[model.pressure_index(i)] = env.atmosphere;
    }
    y[model.pressure_index(agonist)] = lp.command(0.0, &y[..n]);
    let mut atol = vec![1e-9; n];
    for i in 0..model.muscle_count() {
        atol[model.pressure_index(i)] = 1e-2;
    }
    let mut solver = Dopri5::new(n, Tolerances { rtol: 1e-8, atol });
    let count = (end_time / dt).round() as usize + 1;
    let mut out = Vec::with_capacity(count);
    let mut next = 0;
    // segments: the reference has a kink in its jerk at the end of the move, and the on/off
    // source holds its valve state for a switching period
    let mut cuts = vec![0.0];
    if let PressureSource::OnOff { period, .. } = controller.source {
        let k = (end_time / period).ceil() as usize;
        cuts.extend((1..=k).map(|i| (i as f64 * period).min(end_time)));
    } else {
        cuts.push(reference.duration.min(end_time));
        cuts.push(end_time);
    }
    cuts.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    for w in cuts.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        if let PressureSource::OnOff { band, .. } = controller.source {
            let p = y[model.pressure_index(agonist)];
            lp.valve = on_off(p, lp.command(t0, &y[..n]), band);
        }
        let end = if t1 >= end_time - 1e-12 {
            SegmentEnd::Closed
        } else {
            SegmentEnd::Open
        };
        let mut sink = Collect {
            lp: &lp,
            dt,
            next,
            count,
            out,
        };
        solver
            .integrate(&lp, t0, t1, &mut y[..n], &mut sink, end)
            .map_err(|f| crate::SimError::Invalid(format!("tracking loop failed: {f:?}")))?;
        next = sink.next;
        out = sink.out;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_jerk_starts_and_ends_at_rest() {
        let r = MinimumJerk {
            amplitude: 1.0,
            duration: 2.0,
        };
        assert_eq!(r.at(0.0), (0.0, 0.0, 0.0));
        let (p, v, a) = r.at(2.0);
        assert_eq!((p, v, a), (1.0, 0.0, 0.0));
        let (p, v, _) = r.at(1.0);
        assert!((p - 0.5).abs() < 1e-15);
        assert!((v - 30.0 / 16.0 / 2.0).abs() < 1e-12);
        // velocity is the derivative of position
        let h = 1e-6;
        let fd = (r.at(0.7 + h).0 - r.at(0.7 - h).0) / (2.0 * h);
        assert!((fd - r.at(0.7).1).abs() < 1e-8);
        let fd = (r.at(0.7 + h).1 - r.at(0.7 - h).1) / (2.0 * h);
        assert!((fd - r.at(0.7).2).abs() < 1e-6);
    }
}
