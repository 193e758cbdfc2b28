//! The supervisor's settings ([`SupervisorConfig`]): its period, the residual thresholds and window,
//! the sensor bounds, the stopping check's steps and the safety valves it commands, and the
//! detection bound they imply.

use super::*;

/// Settings of the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// Period, s, within [`PERIOD_RANGE`].
    pub period: f64,
    /// Length of a residual window, s.
    pub window: f64,
    /// Largest pressure deviation from the model over a window, Pa.
    pub pressure_residual: f64,
    /// Largest external torque the joint residuals may show, N·m: a DOF trips when the impulses
    /// of its rate residuals ([`external_impulse`]) summed over a window exceed this torque times
    /// the window. A torque, not a rate, so a light joint is not more sensitive than a heavy one.
    pub external_torque: f64,
    /// Largest deviation of the supply line from the regulator's setpoint, Pa.
    pub supply_tolerance: f64,
    /// Time the supply line may take to reach atmosphere after the shut-off command, s.
    pub shutoff_timeout: f64,
    /// Physically possible pressure readings, Pa abs.
    pub pressure_range: (f64, f64),
    /// Physically possible angle readings, rad (absolute).
    pub angle_range: f64,
    /// Share of the speed limit above which the staged vent brakes a joint.
    pub brake_speed_fraction: f64,
    /// Net muscle torque on a DOF above which the staged vent keeps the counterweight, N·m.
    pub balance_torque: f64,
    /// The staged vent also brakes a joint that would reach the end of its range within this
    /// time at its present rate, s.
    pub range_lookahead: f64,
    /// Step of the stopping check's RK4, s ([`STOP_STEP`]).
    pub stop_step: f64,
    /// Longest reaction the stopping check follows, s ([`STOP_HORIZON`]).
    pub stop_horizon: f64,
    /// Oldest a sensor value may be when it is used, s (its [`crate::sensors::Stamp`] against
    /// the sample's time); at least one period.
    pub max_sensor_age: f64,
    /// The muscles' dump valves that [`Reaction::VentNow`] opens: (effective area m², time
    /// from the command until they are open s), from the plant's `[safety]`; `None`: the plant
    /// has none, and the reaction vents through the directional valves alone.
    /// [`Supervisor::stopping_path`] follows that reaction with them; the stopping check does
    /// not follow the dump yet (docs/therapy.md).
    pub muscle_dump: Option<(f64, f64)>,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        SupervisorConfig {
            period: 1e-3,
            window: 20e-3,
            pressure_residual: 1000.0,
            external_torque: EXTERNAL_TORQUE_N_M,
            supply_tolerance: 0.2e5,
            shutoff_timeout: 50e-3,
            pressure_range: (0.5e5, 12e5),
            angle_range: 90f64.to_radians(),
            brake_speed_fraction: 0.5,
            balance_torque: 0.05,
            range_lookahead: 0.25,
            max_sensor_age: 3e-3,
            stop_step: STOP_STEP,
            stop_horizon: STOP_HORIZON,
            muscle_dump: None,
        }
    }
}

impl SupervisorConfig {
    /// The defaults at another period: values may be [`MAX_SENSOR_AGE_PERIODS`] periods old
    /// (at least the default's 3 ms).
    pub fn for_period(period: f64) -> Self {
        let d = SupervisorConfig::default();
        SupervisorConfig {
            period,
            max_sensor_age: d.max_sensor_age.max(MAX_SENSOR_AGE_PERIODS * period),
            ..d
        }
    }

    /// These settings with the dump valves of a plant's `[safety]` (none when its area is 0).
    pub fn with_safety(self, safety: &pamexo_scenario::SafetyValves) -> Self {
        SupervisorConfig {
            muscle_dump: (safety.muscle_dump_area > 0.0)
                .then_some((safety.muscle_dump_area, safety.muscle_dump_response)),
            ..self
        }
    }

    /// Checks the settings; the message names the field, its value and the range.
    pub fn check(&self) -> Result<(), String> {
        let (lo, hi) = PERIOD_RANGE;
        if !(self.period >= lo && self.period <= hi) {
            return Err(format!(
                "supervisor period = {} ms: must lie in [{}, {}] ms",
                self.period * 1e3,
                lo * 1e3,
                hi * 1e3
            ));
        }
        for (name, v) in [
            ("window", self.window),
            ("pressure_residual", self.pressure_residual),
            ("external_torque", self.external_torque),
            ("supply_tolerance", self.supply_tolerance),
            ("shutoff_timeout", self.shutoff_timeout),
            ("balance_torque", self.balance_torque),
            ("max_sensor_age", self.max_sensor_age),
            ("stop_step", self.stop_step),
            ("stop_horizon", self.stop_horizon),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "supervisor {name} = {v}: must be finite and positive"
                ));
            }
        }
        if self.max_sensor_age < self.period {
            return Err(format!(
                "supervisor max_sensor_age = {} ms: must be at least the period ({} ms)",
                self.max_sensor_age * 1e3,
                self.period * 1e3
            ));
        }
        if let Some((area, response)) = self.muscle_dump {
            if !(area.is_finite() && area > 0.0 && response.is_finite() && response >= 0.0) {
                return Err(format!(
                    "supervisor muscle_dump = ({area} m², {response} s): the area must be finite and positive, the response finite and not negative"
                ));
            }
        }
        if self.window < self.period {
            return Err(format!(
                "supervisor window = {} ms: must be at least the period ({} ms)",
                self.window * 1e3,
                self.period * 1e3
            ));
        }
        Ok(())
    }

    /// The longest time from the onset of a fault whose residual grows at `rate` (Pa/s for a
    /// pressure, rad/s² for a rate) to its detection, s: the rest of the running window, one
    /// full window's growth to the threshold, and one period of sampling. `None` when the
    /// residual cannot reach the threshold within a window (below the detection floor).
    pub fn detection_bound(&self, threshold: f64, rate: f64) -> Option<f64> {
        let growth = threshold / rate.abs();
        (growth <= self.window).then_some(self.window + growth + self.period)
    }
}
