//! One FMU instance: the scenario compiled with the parameters the importer set, its state,
//! and the co-simulation step.
//!
//! A step from t to t + h holds the valve inputs as set and integrates the model (the
//! orifice Eqs. 1-2, chamber Eqs. 5-6, muscle Eq. 3 and joint Eqs. 8/11) with the scenario's
//! own solver (`[solver]`: method, tolerances), restarted at every communication point, where
//! the inputs may switch. The importer's tolerance (`fmi2SetupExperiment`) replaces the
//! scenario's `rtol` when it gives one.

use crate::description::guid;
use crate::vars::{variables, Kind, Output, Variable};
use pamexo_model::{Observation, ValveState, MAX_MUSCLES, MAX_STATE};
use pamexo_scenario::keys;
use pamexo_scenario::spec::ScenarioSpec;
use pamexo_scenario::Scenario;
use pamexo_sim::schedule::{Schedule, Switch};
use pamexo_sim::Simulation;
use std::collections::HashMap;

/// The part of an instance that `fmi2GetFMUstate` saves.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    y: [f64; MAX_STATE],
    valves: [ValveState; MAX_MUSCLES],
    time: f64,
}

/// An FMU instance.
#[derive(Debug, Clone)]
pub struct Instance {
    text: String,
    base: ScenarioSpec,
    vars: Vec<Variable>,
    by_vr: HashMap<u32, usize>,
    overrides: Vec<(String, toml::Value)>,
    scenario: Scenario,
    tolerance: Option<f64>,
    now: Snapshot,
    initial: Snapshot,
    /// Initialisation has ended: the parameters (variability fixed) are set.
    initialised: bool,
}

fn code_state(code: i32) -> Option<ValveState> {
    match code {
        1 => Some(ValveState::Charge),
        0 => Some(ValveState::Block),
        -1 => Some(ValveState::Exhaust),
        _ => None,
    }
}

impl Instance {
    /// An instance of the scenario `text`; `guid` must be the one its description carries.
    pub fn new(text: &str, expected_guid: &str) -> Result<Self, String> {
        if expected_guid != guid(text) {
            return Err(format!(
                "GUID {expected_guid} does not match this FMU's scenario ({}): the model description and the resources are from different exports",
                guid(text)
            ));
        }
        let scenario =
            pamexo_scenario::parse(text, "resources/scenario.toml").map_err(|e| e.to_string())?;
        let vars = variables(&scenario)?;
        let by_vr = vars.iter().enumerate().map(|(i, v)| (v.vr, i)).collect();
        let start = Self::start_of(&scenario);
        Ok(Instance {
            text: text.to_string(),
            base: scenario.spec.clone(),
            vars,
            by_vr,
            overrides: Vec::new(),
            scenario,
            tolerance: None,
            now: start.clone(),
            initial: start,
            initialised: false,
        })
    }

    fn start_of(s: &Scenario) -> Snapshot {
        Snapshot {
            y: s.simulation.initial_state,
            valves: *s.simulation.schedule.states_at(0.0),
            time: 0.0,
        }
    }

    /// The importer's relative tolerance and start time.
    pub fn setup(&mut self, tolerance: Option<f64>, start: f64) -> Result<(), String> {
        if let Some(t) = tolerance {
            if !(t.is_finite() && t > 0.0 && t < 1.0) {
                return Err(format!("tolerance {t}: must lie in (0, 1)"));
            }
        }
        self.tolerance = tolerance;
        self.now.time = start;
        Ok(())
    }

    fn variable(&self, vr: u32) -> Result<&Variable, String> {
        self.by_vr
            .get(&vr)
            .map(|&i| &self.vars[i])
            .ok_or_else(|| format!("no variable with value reference {vr}"))
    }

    /// Refuses to set the fixed parameter `name` once initialisation has ended (FMI 2.0:
    /// a fixed parameter may not change after fmi2ExitInitializationMode).
    fn check_settable(&self, name: &str) -> Result<(), String> {
        if self.initialised {
            return Err(format!(
                "{name} is a fixed parameter: set it before fmi2ExitInitializationMode (fmi2Reset to change it now); the value was not taken"
            ));
        }
        Ok(())
    }

    /// Sets a Real parameter (before initialisation ends).
    pub fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        let v = self.variable(vr)?;
        match &v.kind {
            Kind::Real(key) => {
                let key = key.clone();
                let name = v.name.clone();
                self.check_settable(&name)?;
                self.overrides.push((key, toml::Value::Float(value)));
                Ok(())
            }
            _ => Err(format!(
                "value reference {vr} ({}) is not a Real parameter",
                self.variable(vr)?.name
            )),
        }
    }

    /// Sets an Integer: a valve input (any time) or an Integer parameter.
    pub fn set_integer(&mut self, vr: u32, value: i32) -> Result<(), String> {
        let v = self.variable(vr)?.clone();
        match v.kind {
            Kind::Input(i) => {
                self.now.valves[i] = code_state(value).ok_or_else(|| {
                    format!(
                        "{} = {value}: must be +1 (charge), 0 (block) or -1 (exhaust)",
                        v.name
                    )
                })?;
                Ok(())
            }
            Kind::Integer(key) => {
                self.check_settable(&v.name)?;
                self.overrides
                    .push((key, toml::Value::Integer(i64::from(value))));
                Ok(())
            }
            _ => Err(format!(
                "value reference {vr} ({}) is not an Integer input or parameter",
                v.name
            )),
        }
    }

    /// Applies the parameters set so far: the scenario is recompiled with them (each checked
    /// as in a scenario file) and the state starts from its initial state.
    pub fn exit_initialization(&mut self) -> Result<(), String> {
        let mut spec = self.base.clone();
        for (key, value) in &self.overrides {
            spec = keys::set(&spec, key, value.clone())
                .map_err(|e| format!("parameter {key}: {e}"))?;
        }
        let scenario =
            pamexo_scenario::compile(spec, "FMU parameters").map_err(|e| e.to_string())?;
        let valves = self.now.valves;
        let time = self.now.time;
        self.now = Self::start_of(&scenario);
        self.now.valves = valves;
        self.now.time = time;
        self.initial = self.now.clone();
        self.scenario = scenario;
        self.initialised = true;
        Ok(())
    }

    /// Back to the state after instantiation (parameters and inputs as exported).
    pub fn reset(&mut self) -> Result<(), String> {
        *self = Instance::new(&self.text.clone(), &guid(&self.text))?;
        Ok(())
    }

    /// Integrates from the current communication point over `h` s.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        if !(h.is_finite() && h > 0.0) {
            return Err(format!(
                "communication step {h} s: must be finite and positive"
            ));
        }
        if (t - self.now.time).abs() > 1e-9 * t.abs().max(1.0) {
            return Err(format!(
                "communication point {t} s, but the FMU is at {} s (no rollback: use fmi2SetFMUstate)",
                self.now.time
            ));
        }
        let schedule = Schedule::new(vec![Switch {
            time: 0.0,
            states: self.now.valves,
        }])
        .map_err(|e| e.to_string())?;
        let sim = Simulation {
            model: self.scenario.simulation.model.clone(),
            schedule,
            initial_state: self.now.y,
            end_time: h,
            output_interval: h,
        };
        let mut options = self.scenario.solver;
        if let Some(tol) = self.tolerance {
            options.rtol = tol;
        }
        let trace =
            pamexo_sim::simulate(&sim, &options).map_err(|e| format!("step at t = {t} s: {e}"))?;
        let n = sim.model.state_len();
        self.now.y[..n].copy_from_slice(&trace.state(trace.len() - 1)[..n]);
        self.now.time = t + h;
        Ok(())
    }

    fn observation(&self) -> Observation {
        let m = &self.scenario.simulation.model;
        m.observe(
            &self.now.valves[..m.muscle_count()],
            &self.now.y[..m.state_len()],
        )
    }

    /// The value of a Real variable: an output or a parameter.
    pub fn get_real(&self, vr: u32) -> Result<f64, String> {
        let mut v = [0.0];
        self.get_reals(&[vr], &mut v)?;
        Ok(v[0])
    }

    /// The values of Real variables, in order (`fmi2GetReal`): the torques and forces of one
    /// observation of the model, computed once for the whole call.
    pub fn get_reals(&self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        let m = &self.scenario.simulation.model;
        let mut obs = None;
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            let mut observed = || *obs.get_or_insert_with(|| self.observation());
            *o = match &self.variable(vr)?.kind {
                Kind::Output(out) => match *out {
                    Output::Angle(k) => self.now.y[m.angle_index(k)],
                    Output::Rate(k) => self.now.y[m.rate_index(k)],
                    Output::Pressure(i) => self.now.y[m.pressure_index(i)],
                    Output::Torque(k) => observed().torque[k],
                    Output::Force(i) => observed().force[i],
                },
                Kind::Real(key) => keys::get_f64(&self.scenario.spec, key)?,
                _ => return Err(format!("value reference {vr} is not Real")),
            };
        }
        Ok(())
    }

    /// The value of an Integer variable: a valve input or an Integer parameter.
    pub fn get_integer(&self, vr: u32) -> Result<i32, String> {
        Ok(match &self.variable(vr)?.kind {
            Kind::Input(i) => i32::from(self.now.valves[*i].code()),
            Kind::Integer(key) => match keys::get(&self.scenario.spec, key)? {
                toml::Value::Integer(i) => i32::try_from(i)
                    .map_err(|_| format!("{key} = {i} does not fit an fmi2Integer"))?,
                other => return Err(format!("{key} = {other}: not an integer")),
            },
            _ => return Err(format!("value reference {vr} is not Integer")),
        })
    }

    /// The state to save.
    pub fn snapshot(&self) -> Snapshot {
        self.now.clone()
    }

    /// Restores a saved state.
    pub fn restore(&mut self, s: &Snapshot) {
        self.now = s.clone();
    }

    /// The current time, s.
    pub fn time(&self) -> f64 {
        self.now.time
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn instance() -> Instance {
        let text = pamexo_scenario::presets::text("wrist-paper").unwrap();
        Instance::new(&text, &guid(&text)).unwrap()
    }

    #[test]
    fn a_wrong_guid_is_refused() {
        let text = pamexo_scenario::presets::text("wrist-paper").unwrap();
        let e = Instance::new(&text, "{0}").unwrap_err();
        assert!(e.contains("GUID"), "{e}");
    }

    #[test]
    fn parameters_are_checked_like_a_scenario_and_applied() {
        let mut i = instance();
        let inertia = i
            .vars
            .iter()
            .find(|v| v.name == "joints.fe.inertia_kg_m2")
            .expect("the inertia is a parameter")
            .vr;
        i.set_real(inertia, -1.0).unwrap();
        let e = i.exit_initialization().unwrap_err();
        assert!(e.contains("inertia_kg_m2"), "{e}");
        let mut i = instance();
        i.set_real(inertia, 0.02).unwrap();
        i.exit_initialization().unwrap();
        assert_eq!(i.get_real(inertia).unwrap(), 0.02);
    }

    #[test]
    fn a_fixed_parameter_is_refused_after_initialisation_and_kept() {
        let mut i = instance();
        let inertia = i
            .vars
            .iter()
            .find(|v| v.name == "joints.fe.inertia_kg_m2")
            .unwrap()
            .vr;
        i.set_real(inertia, 0.02).unwrap();
        i.exit_initialization().unwrap();
        let e = i.set_real(inertia, 0.05).unwrap_err();
        assert!(
            e.contains("joints.fe.inertia_kg_m2") && e.contains("fixed"),
            "{e}"
        );
        assert_eq!(i.get_real(inertia).unwrap(), 0.02);
        // inputs still change at any time
        i.set_integer(crate::vars::INPUT_VR, 1).unwrap();
        // after a reset the parameter takes a value again
        i.reset().unwrap();
        i.set_real(inertia, 0.05).unwrap();
    }

    #[test]
    fn valve_inputs_take_only_the_three_codes() {
        let mut i = instance();
        let e = i.set_integer(crate::vars::INPUT_VR, 2).unwrap_err();
        assert!(e.contains("+1 (charge)"), "{e}");
        i.set_integer(crate::vars::INPUT_VR, -1).unwrap();
        assert_eq!(i.get_integer(crate::vars::INPUT_VR).unwrap(), -1);
    }
}
