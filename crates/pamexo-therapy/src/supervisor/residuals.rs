//! Step 3 of the supervisor: the plant against its model over a window. The pressures run open loop
//! under the valves applied (Eqs. 5-7) with the measured joints; the joints run with the measured
//! pressures (Eqs. 8, 11), and each rate residual becomes an external impulse (the damped
//! joint's J e x / (1 - e^(-x)), x = B h / J).

use super::*;

/// The open-loop model prediction of a residual window and the summed external impulses (N·m·s).
#[derive(Debug, Clone, Copy)]
pub(super) struct Window {
    start: f64,
    time: f64,
    state: [f64; MAX_STATE],
    rate_sum: [f64; MAX_DOF],
    /// Per muscle, the part of the pressure residual that the unknown moment of the valves'
    /// switches within the window can explain, Pa (see [`Supervisor::predict_pressures`]).
    allowance: [f64; MAX_MUSCLES],
}

/// One window's comparison of the plant with its model, at a sample.
pub(super) struct Compared<'a> {
    /// The measured state.
    measured: &'a [f64; MAX_STATE],
    /// The prediction (pressures open loop from the window's start).
    predicted: &'a [f64; MAX_STATE],
    /// Per muscle, the residual the valves' switch times can explain, Pa.
    allowance: &'a [f64; MAX_MUSCLES],
    /// Per DOF, the summed external impulses, N·m·s.
    rate_sum: [f64; MAX_DOF],
    /// The previous sample (measured) and the window's prediction at it: their difference is
    /// the previous residual, which a finding reads (a leak's rate).
    previous: (&'a [f64; MAX_STATE], &'a [f64; MAX_STATE]),
    /// The time between the two samples, s.
    h: f64,
}

/// The angular impulse (N·m·s) of a constant external torque that leaves `joint` with the rate
/// residual `residual` (rad/s) after `h` s from a state the prediction shared: from
/// J ω' = τ − B ω, ω(h) = (τ / B)(1 − e^(−B h / J)), so τ h = residual · J · x / (1 − e^(−x))
/// with x = B h / J (B the bearing and wrist damping). For x → 0 it is J · residual (the light
/// or briefly sampled joint); on a damped joint at a long period the rate settles at τ / B
/// within the period, and the factor keeps the estimate the same at every period.
pub fn external_impulse(joint: &pamexo_model::joint::Joint, residual: f64, h: f64) -> f64 {
    let x = (joint.damping + joint.wrist_damping) * h / joint.inertia;
    let factor = if x < 1e-6 {
        1.0
    } else {
        x / (1.0 - (-x).exp())
    };
    residual * joint.inertia * factor
}

/// A joint's angle (rad) and rate (rad/s) at `t` s into a period of `h` s between two
/// measurements `(angle, rate)`: the cubic Hermite curve through both angles with both rates as
/// slopes, and its derivative. The valves switch at samples, so within a period the joint's
/// acceleration is smooth and the cubic follows it; a straight line would not: a chamber near
/// its supply pressure, whose inflow is steep in the pressure, turns the line's volume-rate
/// error at a fast turn of the joint into a pressure residual above the threshold.
pub(super) fn joint_between(y0: (f64, f64), y1: (f64, f64), h: f64, t: f64) -> (f64, f64) {
    let s = (t / h).clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    let angle = (2.0 * s3 - 3.0 * s2 + 1.0) * y0.0
        + (s3 - 2.0 * s2 + s) * h * y0.1
        + (3.0 * s2 - 2.0 * s3) * y1.0
        + (s3 - s2) * h * y1.1;
    let rate = (6.0 * s2 - 6.0 * s) * (y0.0 - y1.0) / h
        + (3.0 * s2 - 4.0 * s + 1.0) * y0.1
        + (3.0 * s2 - 2.0 * s) * y1.1;
    (angle, rate)
}

/// RK4 of the whole model under fixed valves over `h` s in steps of at most
/// [`PREDICTION_STEP`] (the plant's own step rule), no allocation.
pub(super) fn predict(
    model: &Model,
    valves: &[ValveState],
    y: &[f64; MAX_STATE],
    h: f64,
) -> [f64; MAX_STATE] {
    predict_part(
        model,
        valves,
        y,
        y,
        y,
        h,
        PREDICTION_STEP,
        0..model.state_len(),
    )
}

/// RK4 over `h` s of the slots in `advance` alone, from `start`, in steps of at most `step`;
/// every other slot moves from its value in `y0` to that in `y1` (the two measurements). The
/// joints run this way with the measured pressures (linear between the samples), the pressures
/// with the measured joints ([`joint_between`]), so each residual answers for its own element.
#[allow(clippy::too_many_arguments)]
pub(super) fn predict_part(
    model: &Model,
    valves: &[ValveState],
    start: &[f64; MAX_STATE],
    y0: &[f64; MAX_STATE],
    y1: &[f64; MAX_STATE],
    h: f64,
    step: f64,
    advance: std::ops::Range<usize>,
) -> [f64; MAX_STATE] {
    let n = model.state_len();
    let steps = ((h / step) - 1e-9).ceil().max(1.0) as usize;
    let dt = h / steps as f64;
    let at = |x: &[f64; MAX_STATE], t: f64| {
        let mut y = *x;
        for j in (model.pressure_index(0)..n).filter(|j| !advance.contains(j)) {
            y[j] = y0[j] + (y1[j] - y0[j]) * (t / h);
        }
        for k in 0..model.dofs() {
            let (a, w) = (model.angle_index(k), model.rate_index(k));
            if !advance.contains(&a) && !advance.contains(&w) {
                (y[a], y[w]) = joint_between((y0[a], y0[w]), (y1[a], y1[w]), h, t);
            }
        }
        y
    };
    let mut out = *start;
    let mut t = 0.0;
    let (mut k1, mut k2, mut k3, mut k4) = (
        [0.0; MAX_STATE],
        [0.0; MAX_STATE],
        [0.0; MAX_STATE],
        [0.0; MAX_STATE],
    );
    for _ in 0..steps {
        model.rhs(valves, &at(&out, t)[..n], &mut k1[..n]);
        let mut ys = out;
        for j in advance.clone() {
            ys[j] = out[j] + 0.5 * dt * k1[j];
        }
        model.rhs(valves, &at(&ys, t + 0.5 * dt)[..n], &mut k2[..n]);
        for j in advance.clone() {
            ys[j] = out[j] + 0.5 * dt * k2[j];
        }
        model.rhs(valves, &at(&ys, t + 0.5 * dt)[..n], &mut k3[..n]);
        for j in advance.clone() {
            ys[j] = out[j] + dt * k3[j];
        }
        model.rhs(valves, &at(&ys, t + dt)[..n], &mut k4[..n]);
        for j in advance.clone() {
            out[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
        t += dt;
    }
    let mut done = at(&out, h);
    for j in advance {
        done[j] = out[j];
    }
    done
}

impl Supervisor {
    /// Step 3 of the module docs: moves the window's prediction to this sample and compares.
    pub(super) fn check_residuals(&mut self, s: &Sensors) -> Vec<Finding> {
        let Some((prev, applied)) = self.previous else {
            return Vec::new();
        };
        let m = &self.model;
        let n_m = m.muscle_count();
        // between the samples' own times (on hardware the answers' delays jitter)
        let t0 = prev.sampled(m.dofs(), n_m);
        let h = s.sampled(m.dofs(), n_m) - t0;
        if h.is_nan() || h <= 0.0 {
            return Vec::new();
        }
        // an angle sensor without a new sample says nothing of this period's motion (a frozen
        // sensor, until it is old enough to fail): the model is not compared with it, and the
        // window starts again at the next new sample
        if (0..m.dofs()).any(|k| s.angle_seq[k] == prev.angle_seq[k]) {
            self.window = None;
            return Vec::new();
        }
        // the prediction runs on the measured supply line; a step in it starts a new window
        if (prev.supply - self.predict.environment().supply).abs() > 100.0 {
            let supply = prev.supply.max(m.environment().atmosphere);
            if let Ok(p) = m.with_supply(supply) {
                self.predict = p;
            }
            self.window = None;
        }
        let anchor = self.state_of(&prev);
        let w = match self.window {
            Some(w) if w.time == prev.time => w,
            _ => Window {
                start: prev.time,
                time: prev.time,
                state: anchor,
                rate_sum: [0.0; MAX_DOF],
                allowance: [0.0; MAX_MUSCLES],
            },
        };
        let y = self.state_of(s);
        let joints = 0..m.pressure_index(0);
        // the pressures over the period with the measured joints (Eqs. 5-7), open loop from the
        // window's start; the joints with the measured pressures (Eqs. 8, 11) from the previous
        // sample: a joint fault never reads as a pressure fault, nor the other way round
        let switched = s.switched.map(|(a, b)| (a - t0, b - t0));
        let (predicted, switch) =
            self.predict_pressures((h, switched), &applied, &w.state, &anchor, &y);
        let mut allowance = w.allowance;
        allowance.iter_mut().zip(switch).for_each(|(a, b)| *a += b);
        let p = &self.predict;
        let mechanical = predict_part(
            p,
            &applied[..n_m],
            &anchor,
            &anchor,
            &y,
            h,
            JOINT_STEP,
            joints,
        );
        let mut rate_sum = w.rate_sum;
        for (k, sum) in rate_sum.iter_mut().enumerate().take(m.dofs()) {
            let j = m.rate_index(k);
            *sum += external_impulse(&m.joints()[k], y[j] - mechanical[j], h);
        }
        let elapsed = s.time - w.start;
        self.note_peaks(&y, &predicted, &rate_sum);
        let compared = Compared {
            measured: &y,
            predicted: &predicted,
            allowance: &allowance,
            rate_sum,
            previous: (&anchor, &w.state),
            h,
        };
        let findings = self.residual_findings(&compared, &applied, elapsed);
        self.window = Some(if elapsed >= self.config.window - 1e-12 {
            Window {
                start: s.time,
                time: s.time,
                state: y,
                rate_sum: [0.0; MAX_DOF],
                allowance: [0.0; MAX_MUSCLES],
            }
        } else {
            Window {
                start: w.start,
                time: s.time,
                state: predicted,
                rate_sum,
                allowance,
            }
        });
        findings
    }

    /// The pressures `h` s after the previous sample, open loop from the window's `start` under
    /// the valves (Eqs. 5-7) with the measured joints, linear from `anchor` (the previous
    /// sample) to `y`, and per muscle the residual that the unknown moment of the valves' switch
    /// can explain, Pa. Where a plant reports when this period's valves took effect
    /// (`switched`, s after the previous sample; [`Sensors::switched`], a terminal), the
    /// earlier valves hold until the middle of
    /// that interval; the switch may lie half the interval to either side, which moves a
    /// pressure by at most that time times the difference of its rates under the two valve
    /// states.
    pub(super) fn predict_pressures(
        &self,
        (h, switched): (f64, Option<(f64, f64)>),
        applied: &[ValveState; MAX_MUSCLES],
        start: &[f64; MAX_STATE],
        anchor: &[f64; MAX_STATE],
        y: &[f64; MAX_STATE],
    ) -> ([f64; MAX_STATE], [f64; MAX_MUSCLES]) {
        let m = &self.predict;
        let (n, n_m) = (m.state_len(), m.muscle_count());
        let pressures = m.pressure_index(0)..n;
        let (earlier, applied) = (&self.earlier[..n_m], &applied[..n_m]);
        let mut allowance = [0.0; MAX_MUSCLES];
        let (a, b) = match switched {
            Some((a, b)) if earlier != applied => (a.clamp(0.0, h), b.clamp(0.0, h)),
            _ => (0.0, 0.0),
        };
        let mid = 0.5 * (a + b);
        if mid <= 0.0 {
            let p = predict_part(m, applied, start, anchor, y, h, PREDICTION_STEP, pressures);
            return (p, allowance);
        }
        let (mut before, mut after) = ([0.0; MAX_STATE], [0.0; MAX_STATE]);
        m.rhs(earlier, &anchor[..n], &mut before[..n]);
        m.rhs(applied, &anchor[..n], &mut after[..n]);
        for (i, slot) in allowance.iter_mut().enumerate().take(n_m) {
            let j = m.pressure_index(i);
            *slot = 0.5 * (b - a) * (after[j] - before[j]).abs();
        }
        let mut at_switch = *anchor;
        for k in 0..m.dofs() {
            let (a, w) = (m.angle_index(k), m.rate_index(k));
            (at_switch[a], at_switch[w]) =
                joint_between((anchor[a], anchor[w]), (y[a], y[w]), h, mid);
        }
        let step = PREDICTION_STEP;
        let first = predict_part(
            m,
            earlier,
            start,
            anchor,
            &at_switch,
            mid,
            step,
            pressures.clone(),
        );
        if h - mid <= 0.0 {
            return (first, allowance);
        }
        let rest = predict_part(m, applied, &first, &at_switch, y, h - mid, step, pressures);
        (rest, allowance)
    }

    /// Keeps the largest residuals (compared muscles and DOFs only).
    pub(super) fn note_peaks(
        &mut self,
        y: &[f64; MAX_STATE],
        predicted: &[f64; MAX_STATE],
        rate_sum: &[f64; MAX_DOF],
    ) {
        if self.reaction.is_some() {
            return;
        }
        let m = &self.model;
        for (i, mu) in m.muscles().iter().enumerate() {
            let failed = (0..m.dofs()).any(|k| mu.arms[k] != 0.0 && self.angle_failed[k].is_some());
            let j = m.pressure_index(i);
            if !failed {
                self.peaks.pressure = self.peaks.pressure.max((y[j] - predicted[j]).abs());
            }
        }
        for (k, sum) in rate_sum.iter().enumerate().take(m.dofs()) {
            if self.angle_failed[k].is_none() {
                let t = (sum / self.config.window).abs();
                self.peaks.torque[k] = self.peaks.torque[k].max(t);
            }
        }
    }

    /// The findings of the residuals of one window (pressure first, then the joints).
    pub(super) fn residual_findings(
        &self,
        compared: &Compared,
        applied: &[ValveState; MAX_MUSCLES],
        elapsed: f64,
    ) -> Vec<Finding> {
        let (y, predicted, rate_sum) = (compared.measured, compared.predicted, compared.rate_sum);
        let m = &self.model;
        let mut out = Vec::new();
        let failed = |k: usize| self.angle_failed[k].is_some();
        for (i, mu) in m.muscles().iter().enumerate() {
            if (0..m.dofs()).any(|k| mu.arms[k] != 0.0 && failed(k)) {
                continue;
            }
            let j = m.pressure_index(i);
            let r = y[j] - predicted[j];
            if r.abs() > self.config.pressure_residual + compared.allowance[i] {
                // air leaving where the valve cannot let it out: the leak's reaction
                let (before, predicted_before) = compared.previous;
                let rate = (r - (before[j] - predicted_before[j])) / compared.h;
                let leak = self.leak_area(i, y, rate);
                let reaction = if r < 0.0 {
                    self.leak_reaction(i, leak, y)
                } else {
                    Reaction::Vent
                };
                out.push(Finding {
                    kind: EventKind::PressureMismatch,
                    cause: format!(
                        "pressure of {} {} than its valve ({}) allows over {:.1} ms: a stuck valve, a leak or a supply fault",
                        mu.name,
                        if r > 0.0 { "higher" } else { "lower" },
                        applied[i].name(),
                        elapsed * 1e3
                    ),
                    values: vec![
                        (format!("p_{}_bar_abs", mu.name), y[j] / 1e5),
                        ("predicted_bar_abs".into(), predicted[j] / 1e5),
                        ("residual_pa".into(), r),
                        ("allowed_pa".into(), self.config.pressure_residual + compared.allowance[i]),
                        ("leak_mm2".into(), leak * 1e6),
                    ],
                    reaction,
                });
                break;
            }
        }
        let names = m.dof_names();
        for (k, r) in rate_sum.iter().enumerate().take(m.dofs()) {
            if failed(k) {
                continue;
            }
            let impulse = *r;
            if impulse.abs() > self.config.external_torque * self.config.window {
                let torque = impulse / elapsed.max(1e-9);
                out.push(Finding {
                    kind: EventKind::ExternalTorque,
                    cause: format!(
                        "{} moves as under an external torque of about {torque:.2} N m (spasm or contact)",
                        names[k]
                    ),
                    values: vec![
                        ("impulse_n_m_s".into(), impulse),
                        ("torque_n_m".into(), torque),
                    ],
                    reaction: Reaction::VentNow,
                });
                break;
            }
        }
        out
    }
}
