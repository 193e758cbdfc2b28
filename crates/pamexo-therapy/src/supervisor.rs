//! The safety supervisor: runs at a fixed rate (default 1 kHz) between the schedule or
//! controller and the valves. Every period it
//!
//! 1. checks sensor health: non-finite readings, stale ones (an angle sensor that delivered no
//!    new sample since the last period) and readings outside the physically possible range;
//! 2. checks the plant against its model: the state predicted one period ago from the then
//!    measured state and the valves then applied must match the measurement; a pressure that
//!    moves otherwise means a stuck valve, a leak or a supply fault, a rate that moves otherwise
//!    an external torque (a spasm);
//! 3. predicts the next period's state under the commanded valves and checks every limit of the
//!    profile on it (torque, range of motion, speed, pressure, the device's 300 N per muscle), so
//!    that a limit is not crossed by more than one period's motion.
//!
//! On any breach it switches every valve to the profile's safe state within the same period,
//! records an [`Event`] (time, cause, values) and refuses to resume until [`Supervisor::reset`].

use crate::plant::Sensors;
use crate::profile::Profile;
use crate::DEVICE_FORCE_LIMIT_N;
use pamexo_model::{Model, ValveState, MAX_MUSCLES, MAX_STATE};

/// Settings of the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// Period, s (1 ms: 1 kHz).
    pub period: f64,
    /// Largest pressure deviation from the model's one-period prediction, Pa.
    pub pressure_residual: f64,
    /// Largest rate deviation from the model's one-period prediction, rad/s.
    pub rate_residual: f64,
    /// Physically possible pressure readings, Pa abs.
    pub pressure_range: (f64, f64),
    /// Physically possible angle readings, rad (absolute).
    pub angle_range: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            period: 1e-3,
            pressure_residual: 50.0,
            rate_residual: 0.05,
            pressure_range: (0.5e5, 12e5),
            angle_range: 90f64.to_radians(),
        }
    }
}

/// The kind of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// A sensor gave a non-finite value.
    SensorNonFinite,
    /// A sensor delivered no new sample.
    SensorStale,
    /// A reading outside the possible range.
    SensorOutOfRange,
    /// The plant does not follow the model (valve, leak, supply, external torque).
    ModelMismatch,
    /// A limit is (or would be within one period) exceeded.
    Limit,
}

impl EventKind {
    /// snake_case name for logs.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::SensorNonFinite => "sensor_non_finite",
            EventKind::SensorStale => "sensor_stale",
            EventKind::SensorOutOfRange => "sensor_out_of_range",
            EventKind::ModelMismatch => "model_mismatch",
            EventKind::Limit => "limit",
        }
    }
}

/// A trip of the supervisor.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Time of the sample that tripped, s.
    pub time: f64,
    /// Kind.
    pub kind: EventKind,
    /// Cause in words.
    pub cause: String,
    /// The values involved (name, value).
    pub values: Vec<(String, f64)>,
}

/// The supervisor.
pub struct Supervisor {
    model: Model,
    profile: Profile,
    config: SupervisorConfig,
    tripped: Option<Event>,
    previous: Option<(Sensors, [ValveState; MAX_MUSCLES])>,
    /// Every trip so far.
    pub events: Vec<Event>,
}

/// One RK4 step of the model under fixed valves, no allocation.
fn rk4(model: &Model, valves: &[ValveState], y: &[f64; MAX_STATE], h: f64) -> [f64; MAX_STATE] {
    let n = model.state_len();
    let mut k1 = [0.0; MAX_STATE];
    let mut k2 = [0.0; MAX_STATE];
    let mut k3 = [0.0; MAX_STATE];
    let mut k4 = [0.0; MAX_STATE];
    let mut ys = [0.0; MAX_STATE];
    model.rhs(valves, &y[..n], &mut k1[..n]);
    for i in 0..n {
        ys[i] = y[i] + 0.5 * h * k1[i];
    }
    model.rhs(valves, &ys[..n], &mut k2[..n]);
    for i in 0..n {
        ys[i] = y[i] + 0.5 * h * k2[i];
    }
    model.rhs(valves, &ys[..n], &mut k3[..n]);
    for i in 0..n {
        ys[i] = y[i] + h * k3[i];
    }
    model.rhs(valves, &ys[..n], &mut k4[..n]);
    let mut out = [0.0; MAX_STATE];
    for i in 0..n {
        out[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

impl Supervisor {
    /// A supervisor for `model` (the nominal plant, with the patient's wrist) and `profile`.
    pub fn new(model: Model, profile: Profile, config: SupervisorConfig) -> Self {
        Supervisor {
            model,
            profile,
            config,
            tripped: None,
            previous: None,
            events: Vec::new(),
        }
    }

    /// The nominal model (e.g. to change the commanded supply).
    pub fn set_model(&mut self, model: Model) {
        self.model = model;
        self.previous = None;
    }

    /// The active trip, if any.
    pub fn tripped(&self) -> Option<&Event> {
        self.tripped.as_ref()
    }

    /// Clears a trip (an operator's decision); the next period starts without a prediction.
    pub fn reset(&mut self) {
        self.tripped = None;
        self.previous = None;
    }

    /// The period, s.
    pub fn period(&self) -> f64 {
        self.config.period
    }

    fn state_of(&self, s: &Sensors) -> [f64; MAX_STATE] {
        let m = &self.model;
        let mut y = [0.0; MAX_STATE];
        for k in 0..m.dofs() {
            y[m.angle_index(k)] = s.angle[k];
            y[m.rate_index(k)] = s.rate[k];
        }
        for i in 0..m.muscle_count() {
            y[m.pressure_index(i)] = s.pressure[i];
        }
        y
    }

    fn trip(&mut self, time: f64, kind: EventKind, cause: String, values: Vec<(String, f64)>) {
        let e = Event {
            time,
            kind,
            cause,
            values,
        };
        self.events.push(e.clone());
        self.tripped = Some(e);
    }

    fn safe(&self) -> [ValveState; MAX_MUSCLES] {
        [self.profile.safe_state; MAX_MUSCLES]
    }

    /// One period: takes the sensors and the commanded valves, returns the valves to apply.
    pub fn step(&mut self, s: &Sensors, command: &[ValveState]) -> [ValveState; MAX_MUSCLES] {
        let mut cmd = [ValveState::Block; MAX_MUSCLES];
        let n_m = self.model.muscle_count().min(command.len());
        cmd[..n_m].copy_from_slice(&command[..n_m]);
        if self.tripped.is_some() {
            self.previous = Some((*s, self.safe()));
            return self.safe();
        }
        if let Some(reason) = self.check(s, &cmd) {
            let (kind, cause, values) = reason;
            self.trip(s.time, kind, cause, values);
            self.previous = Some((*s, self.safe()));
            return self.safe();
        }
        self.previous = Some((*s, cmd));
        cmd
    }

    #[allow(clippy::type_complexity, clippy::needless_range_loop)]
    fn check(
        &self,
        s: &Sensors,
        cmd: &[ValveState; MAX_MUSCLES],
    ) -> Option<(EventKind, String, Vec<(String, f64)>)> {
        let m = &self.model;
        let names = m.dof_names();
        let muscles = m.muscles();
        // 1. health
        for k in 0..m.dofs() {
            if !s.angle[k].is_finite() || !s.rate[k].is_finite() {
                return Some((
                    EventKind::SensorNonFinite,
                    format!("{} angle or rate sensor reads a non-finite value", names[k]),
                    vec![
                        (format!("theta_{}_rad", names[k]), s.angle[k]),
                        (format!("omega_{}_rad_per_s", names[k]), s.rate[k]),
                    ],
                ));
            }
            if s.angle[k].abs() > self.config.angle_range {
                return Some((
                    EventKind::SensorOutOfRange,
                    format!(
                        "{} angle reading outside ±{:.0} degrees",
                        names[k],
                        self.config.angle_range.to_degrees()
                    ),
                    vec![(format!("theta_{}_deg", names[k]), s.angle[k].to_degrees())],
                ));
            }
            if let Some((prev, _)) = &self.previous {
                if s.angle_seq[k] == prev.angle_seq[k] {
                    return Some((
                        EventKind::SensorStale,
                        format!(
                            "{} angle sensor delivered no new sample this period (frozen)",
                            names[k]
                        ),
                        vec![
                            (format!("theta_{}_deg", names[k]), s.angle[k].to_degrees()),
                            ("sample".into(), s.angle_seq[k] as f64),
                        ],
                    ));
                }
            }
        }
        for (i, mu) in muscles.iter().enumerate() {
            let p = s.pressure[i];
            if !p.is_finite() {
                return Some((
                    EventKind::SensorNonFinite,
                    format!("pressure sensor of {} reads a non-finite value", mu.name),
                    vec![(format!("p_{}_pa", mu.name), p)],
                ));
            }
            if p < self.config.pressure_range.0 || p > self.config.pressure_range.1 {
                return Some((
                    EventKind::SensorOutOfRange,
                    format!("pressure of {} outside the possible range", mu.name),
                    vec![(format!("p_{}_bar_abs", mu.name), p / 1e5)],
                ));
            }
        }
        let y = self.state_of(s);
        let n_m = m.muscle_count();
        // 2. the plant against the model's one-period prediction
        if let Some((prev, applied)) = &self.previous {
            let h = s.time - prev.time;
            if h > 0.0 {
                let predicted = rk4(m, &applied[..n_m], &self.state_of(prev), h);
                for (i, mu) in muscles.iter().enumerate() {
                    let j = m.pressure_index(i);
                    let r = y[j] - predicted[j];
                    if r.abs() > self.config.pressure_residual {
                        return Some((
                            EventKind::ModelMismatch,
                            format!("pressure of {} moves {} than its valve ({}) allows: a stuck valve, a leak or a supply fault", mu.name, if r > 0.0 { "higher" } else { "lower" }, applied[i].name()),
                            vec![(format!("p_{}_bar_abs", mu.name), y[j] / 1e5), ("predicted_bar_abs".into(), predicted[j] / 1e5), ("residual_pa".into(), r)],
                        ));
                    }
                }
                for k in 0..m.dofs() {
                    let j = m.rate_index(k);
                    let r = y[j] - predicted[j];
                    if r.abs() > self.config.rate_residual {
                        let torque = r / h * m.joints()[k].inertia;
                        return Some((
                            EventKind::ModelMismatch,
                            format!("{} moves as under an unexpected external torque of about {torque:.2} N m (spasm or contact)", names[k]),
                            vec![(format!("omega_{}_deg_per_s", names[k]), y[j].to_degrees()), ("predicted_deg_per_s".into(), predicted[j].to_degrees()), ("torque_n_m".into(), torque)],
                        ));
                    }
                }
            }
        }
        // 3. limits, now and predicted one period ahead under the command
        let next = rk4(m, &cmd[..n_m], &y, self.config.period);
        for (label, state) in [("now", &y), ("predicted next period", &next)] {
            let obs = m.observe(&cmd[..n_m], &state[..m.state_len()]);
            for k in 0..m.dofs() {
                let (lo, hi) = self.profile.range[k];
                let a = state[m.angle_index(k)];
                if a < lo || a > hi {
                    return Some((
                        EventKind::Limit,
                        format!(
                            "{} angle {label} {:.2} degrees outside the permitted [{:.1}, {:.1}]",
                            names[k],
                            a.to_degrees(),
                            lo.to_degrees(),
                            hi.to_degrees()
                        ),
                        vec![(format!("theta_{}_deg", names[k]), a.to_degrees())],
                    ));
                }
                let w = state[m.rate_index(k)];
                if w.abs() > self.profile.max_speed {
                    return Some((
                        EventKind::Limit,
                        format!(
                            "{} speed {label} {:.1} deg/s above {:.1}",
                            names[k],
                            w.to_degrees(),
                            self.profile.max_speed.to_degrees()
                        ),
                        vec![(format!("omega_{}_deg_per_s", names[k]), w.to_degrees())],
                    ));
                }
                if obs.torque[k].abs() > self.profile.torque_limit {
                    return Some((
                        EventKind::Limit,
                        format!(
                            "{} torque {label} {:.3} N m above {:.2}",
                            names[k], obs.torque[k], self.profile.torque_limit
                        ),
                        vec![(format!("torque_{}_n_m", names[k]), obs.torque[k])],
                    ));
                }
            }
            for (i, mu) in muscles.iter().enumerate() {
                let p = state[m.pressure_index(i)];
                if p > self.profile.max_pressure + crate::PRESSURE_MARGIN_PA {
                    return Some((
                        EventKind::Limit,
                        format!(
                            "pressure of {} {label} {:.3} bar above {:.2} (+{} mbar)",
                            mu.name,
                            p / 1e5,
                            self.profile.max_pressure / 1e5,
                            crate::PRESSURE_MARGIN_PA / 100.0
                        ),
                        vec![(format!("p_{}_bar_abs", mu.name), p / 1e5)],
                    ));
                }
                if obs.force[i] > DEVICE_FORCE_LIMIT_N {
                    return Some((EventKind::Limit, format!("force of {} {label} {:.0} N above the device's {DEVICE_FORCE_LIMIT_N} N", mu.name, obs.force[i]), vec![(format!("force_{}_n", mu.name), obs.force[i])]));
                }
            }
        }
        None
    }
}
