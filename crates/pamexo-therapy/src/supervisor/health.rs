//! Steps 1 and 2 of the supervisor (module docs of `supervisor`): sensor health (stamps, non-finite,
//! stale and impossible readings; a failed angle sensor keeps its last good angle) and the supply
//! line against the regulator's setpoint, and against atmosphere after a shut-off.

use super::*;

impl Supervisor {
    /// Marks the angle sensors that failed this period (kept failed) and, when a failure is
    /// not an angle sensor's, the whole sensor set.
    pub(super) fn note_failed_sensors(&mut self, s: &Sensors, failed: bool) {
        if !failed {
            self.last_angle = s.angle;
            return;
        }
        let mut any_angle = false;
        for k in 0..self.model.dofs() {
            let stale = self.frozen(s, k);
            let stamp = s.stamps.angle[k];
            let bad = !s.angle[k].is_finite()
                || !s.rate[k].is_finite()
                || !self.usable(s, stamp)
                || s.angle[k].abs() > self.config.angle_range
                || stale;
            if bad && self.angle_failed[k].is_none() {
                self.angle_failed[k] = Some(self.last_angle[k]);
            }
            any_angle |= bad;
        }
        self.sensor_failed |= !any_angle;
    }

    /// A value its source vouches for, no older than `max_sensor_age` (NaN times are not).
    pub(super) fn usable(&self, s: &Sensors, stamp: crate::sensors::Stamp) -> bool {
        let age = s.time - stamp.time;
        stamp.valid && age <= self.config.max_sensor_age
    }

    /// Every value's validity and age: an invalid value, or one older than `max_sensor_age`,
    /// trips (the angles with the profile's reaction, a pressure or the supply with a vent).
    pub(super) fn check_stamps(&self, s: &Sensors) -> Option<Finding> {
        let m = &self.model;
        let (n_d, n_m) = (m.dofs(), m.muscle_count());
        // channel j: the angles, then the pressures, then the supply; named only on a finding,
        // so a healthy period allocates nothing
        let stamp = |j: usize| match j {
            j if j < n_d => s.stamps.angle[j],
            j if j < n_d + n_m => s.stamps.pressure[j - n_d],
            _ => s.stamps.supply,
        };
        let bad = (0..=n_d + n_m).find(|&j| !self.usable(s, stamp(j)))?;
        let (what, reaction) = match bad {
            j if j < n_d => (
                format!("{} angle", m.dof_names()[j]),
                self.profile_reaction(),
            ),
            j if j < n_d + n_m => (
                format!("pressure of {}", m.muscles()[j - n_d].name),
                Reaction::Vent,
            ),
            _ => ("supply pressure".to_string(), Reaction::Vent),
        };
        let st = stamp(bad);
        let age = s.time - st.time;
        Some(if !st.valid {
            Finding {
                kind: EventKind::SensorInvalid,
                cause: format!("{what}: the source reports the value invalid"),
                values: vec![(what, f64::NAN)],
                reaction,
            }
        } else {
            Finding {
                kind: EventKind::SensorStale,
                cause: format!(
                    "{what}: the value is {:.1} ms old (at most {:.1} ms allowed)",
                    age * 1e3,
                    self.config.max_sensor_age * 1e3
                ),
                values: vec![(what, age * 1e3)],
                reaction,
            }
        })
    }

    #[allow(clippy::needless_range_loop)] // k indexes several per-DOF arrays
    pub(super) fn check_health(&self, s: &Sensors) -> Option<Finding> {
        if let Some(f) = self.check_stamps(s) {
            return Some(f);
        }
        let m = &self.model;
        let names = m.dof_names();
        let reaction = self.profile_reaction();
        for k in 0..m.dofs() {
            if !s.angle[k].is_finite() || !s.rate[k].is_finite() {
                return Some(Finding {
                    kind: EventKind::SensorNonFinite,
                    cause: format!("{} angle or rate sensor reads a non-finite value", names[k]),
                    values: vec![
                        (format!("theta_{}_rad", names[k]), s.angle[k]),
                        (format!("omega_{}_rad_per_s", names[k]), s.rate[k]),
                    ],
                    reaction,
                });
            }
            if s.angle[k].abs() > self.config.angle_range {
                return Some(Finding {
                    kind: EventKind::SensorOutOfRange,
                    cause: format!(
                        "{} angle reading outside ±{:.0} degrees",
                        names[k],
                        self.config.angle_range.to_degrees()
                    ),
                    values: vec![(format!("theta_{}_deg", names[k]), s.angle[k].to_degrees())],
                    reaction,
                });
            }
            if self.previous.is_some() && self.frozen(s, k) {
                return Some(Finding {
                        kind: EventKind::SensorStale,
                        cause: format!(
                            "{} angle sensor delivered no new sample for {:.1} ms (frozen; at most {:.1} ms allowed)",
                            names[k],
                            (s.time - self.seq_since[k].1) * 1e3,
                            self.config.max_sensor_age * 1e3
                        ),
                        values: vec![
                            (format!("theta_{}_deg", names[k]), s.angle[k].to_degrees()),
                            ("sample".into(), s.angle_seq[k] as f64),
                        ],
                        reaction,
                    });
            }
        }
        for (i, mu) in m.muscles().iter().enumerate() {
            let p = s.pressure[i];
            if !p.is_finite()
                || p < self.config.pressure_range.0
                || p > self.config.pressure_range.1
            {
                return Some(Finding {
                    kind: if p.is_finite() {
                        EventKind::SensorOutOfRange
                    } else {
                        EventKind::SensorNonFinite
                    },
                    cause: format!("pressure sensor of {} reads an impossible value", mu.name),
                    values: vec![(format!("p_{}_bar_abs", mu.name), p / 1e5)],
                    reaction: Reaction::Vent,
                });
            }
        }
        None
    }

    /// The supply line against the setpoint (before the shut-off) or against atmosphere (once
    /// the shut-off valve should have vented it).
    /// A stale or invalid supply reading is not judged (its stamp check reports it).
    pub(super) fn check_supply(&self, s: &Sensors) -> Option<Finding> {
        let st = s.stamps.supply;
        if !self.usable(s, st) {
            return None;
        }
        let tol = self.config.supply_tolerance;
        match self.shut_off_at {
            None => {
                let set = self.model.environment().supply;
                ((s.supply - set).abs() > tol || !s.supply.is_finite()).then(|| Finding {
                    kind: EventKind::Supply,
                    cause: format!(
                        "supply line at {:.3} bar abs, setpoint {:.3} (regulator fault)",
                        s.supply / 1e5,
                        set / 1e5
                    ),
                    values: vec![
                        ("supply_bar_abs".into(), s.supply / 1e5),
                        ("setpoint_bar_abs".into(), set / 1e5),
                    ],
                    reaction: Reaction::Vent,
                })
            }
            Some(at) => {
                let atm = self.model.environment().atmosphere;
                let late = s.time - at > self.config.shutoff_timeout;
                (late && s.supply - atm > tol).then(|| Finding {
                    kind: EventKind::Supply,
                    cause: format!(
                        "supply line still at {:.3} bar abs {:.0} ms after the shut-off command (shut-off valve failed); a directional valve stuck in charge would now feed its muscle, so the dump valves open",
                        s.supply / 1e5,
                        (s.time - at) * 1e3
                    ),
                    values: vec![("supply_after_shutoff_bar_abs".into(), s.supply / 1e5)],
                    // the second fault weakens the reaction: escalate to the strongest one
                    reaction: Reaction::VentNow,
                })
            }
        }
    }
}
