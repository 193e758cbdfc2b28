//! Step 4 of the supervisor: every limit of the profile on the sample and on the state predicted
//! one period ahead under the command (torque within 99 % of its limit, range, speed, pressure,
//! 300 N per muscle), then the stopping check; while holding, a limit predicted within a period.

use super::*;

/// How a limit message names a state on the stopping check's path.
pub(super) fn limits_label(r: Reaction, t: f64) -> String {
    format!(
        "{:.0} ms into a {} started after the next period",
        t * 1e3,
        r.name()
    )
}

impl Supervisor {
    /// Step 4 of the module docs: every limit now and one period ahead under `cmd`.
    pub(super) fn check_limits(
        &self,
        s: &Sensors,
        cmd: &[ValveState; MAX_MUSCLES],
    ) -> Option<Finding> {
        let m = &self.model;
        let n_m = m.muscle_count();
        let y = self.state_of(s);
        let next = predict(&self.predict, &cmd[..n_m], &y, self.config.period);
        let reaction = self.profile_reaction();
        for (label, state) in [("now", &y), ("predicted next period", &next)] {
            if let Some(f) = self.limits_at(label, cmd, state, reaction, true) {
                return Some(f);
            }
        }
        self.stopping(&next)
    }

    /// After the trip: would the held or vented state break the range or the torque within a
    /// period? Then escalate to the staged vent (from hold).
    pub(super) fn check_hold(&self, s: &Sensors, r: Reaction) -> Option<Finding> {
        if r != Reaction::Hold {
            return None;
        }
        let m = &self.model;
        let y = self.state_of(s);
        let valves = [ValveState::Block; MAX_MUSCLES];
        let next = predict(
            &self.predict,
            &valves[..m.muscle_count()],
            &y,
            self.config.period,
        );
        // holding brakes the joint, so its speed is not a reason to vent
        self.limits_at(
            "predicted while holding",
            &valves,
            &next,
            Reaction::Vent,
            false,
        )
    }

    pub(super) fn limits_at(
        &self,
        label: &str,
        valves: &[ValveState; MAX_MUSCLES],
        state: &[f64; MAX_STATE],
        reaction: Reaction,
        speed: bool,
    ) -> Option<Finding> {
        let m = &self.model;
        let obs = m.observe(&valves[..m.muscle_count()], &state[..m.state_len()]);
        self.limits_with(
            &|| label.to_string(),
            state,
            &obs.torque,
            &obs.force,
            reaction,
            (
                if speed {
                    self.profile.max_speed
                } else {
                    f64::INFINITY
                },
                0.0,
            ),
        )
    }

    /// Every limit of the profile on `state`, whose muscle torques and forces are given.
    /// `label` names the state in a finding (made only then: a healthy period allocates
    /// nothing).
    pub(super) fn limits_with(
        &self,
        label: &dyn Fn() -> String,
        state: &[f64; MAX_STATE],
        torque: &[f64; MAX_DOF],
        force: &[f64; MAX_MUSCLES],
        reaction: Reaction,
        (speed, range_guard): (f64, f64),
    ) -> Option<Finding> {
        let m = &self.model;
        let names = m.dof_names();
        let p = &self.profile;
        let limit = |cause: String, name: String, v: f64, reaction| Finding {
            kind: EventKind::Limit,
            cause,
            values: vec![(name, v)],
            reaction,
        };
        for k in 0..m.dofs() {
            let (lo, hi) = p.range[k];
            let a = state[m.angle_index(k)];
            if a < lo + range_guard || a > hi - range_guard {
                return Some(limit(
                    format!(
                        "{} angle {} {:.2} degrees outside the permitted [{:.1}, {:.1}]{}",
                        names[k],
                        label(),
                        a.to_degrees(),
                        lo.to_degrees(),
                        hi.to_degrees(),
                        if range_guard > 0.0 {
                            format!(" less {:.2} degrees", range_guard.to_degrees())
                        } else {
                            String::new()
                        }
                    ),
                    format!("theta_{}_deg", names[k]),
                    a.to_degrees(),
                    reaction,
                ));
            }
            let w = state[m.rate_index(k)];
            if w.abs() > speed {
                return Some(limit(
                    format!(
                        "{} speed {} {:.1} deg/s above {:.1}{}",
                        names[k],
                        label(),
                        w.to_degrees(),
                        speed.to_degrees(),
                        if speed < p.max_speed {
                            format!(
                                " ({:.0} % of the limit {:.1})",
                                100.0 * speed / p.max_speed,
                                p.max_speed.to_degrees()
                            )
                        } else {
                            String::new()
                        }
                    ),
                    format!("omega_{}_deg_per_s", names[k]),
                    w.to_degrees(),
                    reaction,
                ));
            }
            let trip_torque = (1.0 - 0.5 * crate::TORQUE_GUARD) * p.torque_limit;
            if torque[k].abs() > trip_torque {
                return Some(limit(
                    format!(
                        "{} torque {} {:.3} N m above {:.3} ({:.0} % of the limit {:.2})",
                        names[k],
                        label(),
                        torque[k],
                        trip_torque,
                        100.0 * (1.0 - 0.5 * crate::TORQUE_GUARD),
                        p.torque_limit
                    ),
                    format!("torque_{}_n_m", names[k]),
                    torque[k],
                    reaction,
                ));
            }
        }
        for (i, mu) in m.muscles().iter().enumerate() {
            let pr = state[m.pressure_index(i)];
            if pr > p.max_pressure + crate::PRESSURE_MARGIN_PA {
                return Some(limit(
                    format!(
                        "pressure of {} {} {:.4} bar above {:.2} (+{} mbar)",
                        mu.name,
                        label(),
                        pr / 1e5,
                        p.max_pressure / 1e5,
                        crate::PRESSURE_MARGIN_PA / 100.0
                    ),
                    format!("p_{}_bar_abs", mu.name),
                    pr / 1e5,
                    Reaction::VentNow,
                ));
            }
            if force[i] > DEVICE_FORCE_LIMIT_N {
                return Some(limit(
                    format!(
                        "force of {} {} {:.0} N above the device's {DEVICE_FORCE_LIMIT_N} N",
                        mu.name,
                        label(),
                        force[i]
                    ),
                    format!("force_{}_n", mu.name),
                    force[i],
                    Reaction::Vent,
                ));
            }
        }
        None
    }
}
