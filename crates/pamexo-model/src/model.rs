//! The compiled, immutable model of a PAM-driven joint system and its right-hand side.
//!
//! A [`Model`] holds 1 or 2 rotational degrees of freedom ([`Joint`], Eqs. 8/11) and up to 4
//! muscles. Muscle i has the length (`docs/model.md`, Mechanics)
//!
//! L_i = L_mount,i - sum_k a_ik theta_k,   a_ik = s_ik r_k (signed moment arm, m),
//!
//! with L_mount,i = L0 (1 - eps_mount,i), and by virtual work it adds
//! tau_k += count_i · a_ik · F_i to every DOF. The paper-faithful antagonistic pair per DOF is the
//! special case where each muscle has one non-zero arm; the coupled 2-DOF wrist gives each of its
//! four muscles an arm on both DOFs. A patient's passive wrist ([`crate::passive`]) adds its
//! moment to tau_k before Eq. (11) ([`Model::with_passive`]).
//!
//! # State layout
//! `y = [theta_0, omega_0, (theta_1, omega_1), P_0, ..., P_{m-1}]`: angles in rad, rates in
//! rad/s, absolute chamber pressures in Pa. [`Model::angle_index`], [`Model::rate_index`] and
//! [`Model::pressure_index`] name the slots.

use crate::chamber::{pressure_rate, PolytropicIndices};
use crate::error::{non_negative, positive, ModelError};
use crate::gas::Gas;
use crate::joint::Joint;
use crate::muscle::{ForceLaw, Geometry};
use crate::orifice::{Regularisation, Restriction};
use crate::passive::PassiveWrist;
use crate::relief::{CompiledRelief, ReliefValve};
use crate::valve::{FlowControlValve, ValveState};

/// Most degrees of freedom a model may have.
pub const MAX_DOF: usize = 2;
/// Most muscles a model may have.
pub const MAX_MUSCLES: usize = 4;
/// Largest state dimension: two slots per DOF and one per muscle.
pub const MAX_STATE: usize = 2 * MAX_DOF + MAX_MUSCLES;

/// Guard against a vanishing chamber volume (an over-stretched muscle, L -> B): the volume
/// used in Eq. (5)-(6) is never below this fraction of the muscle's rest volume.
pub const MIN_VOLUME_FRACTION: f64 = 1e-3;

/// Polytropic indices of the chambers (re-exported from [`crate::chamber`]).
pub type Polytropic = PolytropicIndices;

/// The pneumatic environment shared by all muscles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Environment {
    /// Atmospheric pressure, Pa abs (1.0 bar in the paper).
    pub atmosphere: f64,
    /// Regulated supply pressure, Pa abs.
    pub supply: f64,
    /// Air temperature, K, constant (supply, chambers and exhaust).
    pub temperature: f64,
}

impl Default for Environment {
    fn default() -> Self {
        Environment {
            atmosphere: 1.0e5,
            supply: 6.0e5,
            temperature: 293.15,
        }
    }
}

/// One muscle (or a bank of `count` identical muscles driven alike) as it is attached.
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleSpec {
    /// Name used in traces (`fe_ext`, `upper_ulnar`, ...).
    pub name: String,
    /// Geometry for volume (Eq. 7) and the geometric force law.
    pub geometry: Geometry,
    /// Static force law.
    pub force_law: ForceLaw,
    /// Force-law scale s, dimensionless: the muscle pulls s · F(eps, P) of its law. An unknown
    /// of the device when the law was identified on another muscle (1 = the law as given).
    pub force_scale: f64,
    /// Contraction eps_mount at theta = 0, fraction (0 <= eps_mount < 1).
    pub mount_contraction: f64,
    /// Signed moment arm a_k = s_k r_k on each DOF, m (positive: the muscle pulls theta_k positive).
    pub arms: [f64; MAX_DOF],
    /// Number of identical muscles in parallel that this one stands for (each with its own valve).
    pub count: f64,
    /// Its flow control valve.
    pub valve: FlowControlValve,
}

/// Per-muscle constants computed once at compile time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CompiledMuscle {
    mount_length: f64,
    volume_floor: f64,
    charge: Restriction,
    discharge: Restriction,
}

/// Everything derived from a state at one instant (for traces and controllers).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// Torque tau_k of the muscles on each DOF, N·m.
    pub torque: [f64; MAX_DOF],
    /// Tensile force of each muscle (one of a bank), N.
    pub force: [f64; MAX_MUSCLES],
    /// Contraction of each muscle, fraction.
    pub contraction: [f64; MAX_MUSCLES],
    /// Chamber volume of each muscle (with dead volume), m³.
    pub volume: [f64; MAX_MUSCLES],
    /// Mass flow into each muscle, kg/s.
    pub mass_flow: [f64; MAX_MUSCLES],
    /// True where the volume guard [`MIN_VOLUME_FRACTION`] was active.
    pub volume_guarded: [bool; MAX_MUSCLES],
}

/// Terms of one muscle at one state.
#[derive(Debug, Clone, Copy)]
struct MuscleTerms {
    contraction: f64,
    volume: f64,
    volume_rate: f64,
    mass_flow: f64,
    force: f64,
    guarded: bool,
}

/// A compiled model: immutable after [`Model::new`]; the state lives outside it.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    gas: Gas,
    environment: Environment,
    polytropic: Polytropic,
    regularisation: Regularisation,
    dof_names: Vec<String>,
    joints: Vec<Joint>,
    muscles: Vec<MuscleSpec>,
    compiled: Vec<CompiledMuscle>,
    relief: Option<CompiledRelief>,
    passive: Option<CompiledPassive>,
    rt: f64,
}

/// The passive wrist with the model DOF of its `fe` and `ru` angles (`None`: the model lacks
/// that DOF, whose angle is then 0).
#[derive(Debug, Clone, Copy, PartialEq)]
struct CompiledPassive {
    wrist: PassiveWrist,
    dofs: [Option<usize>; 2],
}

impl Model {
    /// Compiles a model after checking every parameter's physical range.
    pub fn new(
        gas: Gas,
        environment: Environment,
        polytropic: Polytropic,
        regularisation: Regularisation,
        joints: Vec<(String, Joint)>,
        muscles: Vec<MuscleSpec>,
    ) -> Result<Model, ModelError> {
        check_structure(
            &gas,
            &environment,
            &polytropic,
            regularisation,
            &joints,
            muscles.len(),
        )?;
        let mut compiled = Vec::with_capacity(muscles.len());
        for m in &muscles {
            check_muscle(m, joints.len())?;
            compiled.push(compile_muscle(m, &gas, &environment, regularisation));
        }
        let (dof_names, joints) = joints.into_iter().unzip();
        Ok(Model {
            gas,
            environment,
            polytropic,
            regularisation,
            dof_names,
            joints,
            muscles,
            compiled,
            relief: None,
            passive: None,
            rt: gas.gas_constant * environment.temperature,
        })
    }

    /// The same model with another supply pressure (Pa abs, at least the atmosphere), e.g. for a
    /// regulator fault; everything else is unchanged.
    pub fn with_supply(&self, supply: f64) -> Result<Model, ModelError> {
        if !(supply.is_finite() && supply >= self.environment.atmosphere) {
            return Err(ModelError::range(
                "environment.supply",
                supply,
                format!(
                    "must be >= the atmosphere ({} Pa)",
                    self.environment.atmosphere
                ),
            ));
        }
        let mut m = self.clone();
        m.environment.supply = supply;
        Ok(m)
    }

    /// The same model with a relief valve on every muscle (`None`: without), see
    /// [`crate::relief`].
    pub fn with_relief(&self, relief: Option<ReliefValve>) -> Result<Model, ModelError> {
        let mut m = self.clone();
        m.relief = match relief {
            Some(r) => {
                r.check(self.environment.atmosphere)?;
                Some(CompiledRelief::new(
                    r,
                    &self.gas,
                    self.environment.temperature,
                    self.regularisation,
                ))
            }
            None => None,
        };
        Ok(m)
    }

    /// The same model with the patient's passive wrist (`None`: Eq. 11's linear spring alone),
    /// see [`crate::passive`]. It acts on the DOFs named `fe` and `ru`; the model needs at
    /// least one of them.
    pub fn with_passive(&self, passive: Option<PassiveWrist>) -> Result<Model, ModelError> {
        let mut m = self.clone();
        m.passive = match passive {
            Some(wrist) => {
                wrist.check()?;
                let dofs = [self.dof_index("fe"), self.dof_index("ru")];
                if dofs == [None, None] {
                    return Err(ModelError::Structure(format!(
                        "the passive wrist acts on the DOFs fe and ru; this model has {}",
                        self.dof_names.join(", ")
                    )));
                }
                Some(CompiledPassive { wrist, dofs })
            }
            None => None,
        };
        Ok(m)
    }

    /// The patient's passive wrist, if the model has one.
    pub fn passive(&self) -> Option<&PassiveWrist> {
        self.passive.as_ref().map(|p| &p.wrist)
    }

    /// The passive wrist's moment on each model DOF at state `y`, N·m (zeros without one).
    #[inline]
    pub fn passive_moment(&self, y: &[f64]) -> [f64; MAX_DOF] {
        let mut out = [0.0; MAX_DOF];
        if let Some(p) = &self.passive {
            let angle = |d: Option<usize>| d.map_or(0.0, |k| y[2 * k]);
            let m = p.wrist.moment(angle(p.dofs[0]), angle(p.dofs[1]));
            for (d, mk) in p.dofs.iter().zip(m) {
                if let Some(k) = d {
                    out[*k] = mk;
                }
            }
        }
        out
    }

    /// The relief valve setting, if the muscles have one.
    pub fn relief(&self) -> Option<ReliefValve> {
        self.relief.map(|r| r.valve)
    }

    /// R·T of the gas at the model's temperature, J/kg.
    pub fn rt(&self) -> f64 {
        self.rt
    }

    /// Number of degrees of freedom.
    pub fn dofs(&self) -> usize {
        self.joints.len()
    }

    /// Number of muscles.
    pub fn muscle_count(&self) -> usize {
        self.muscles.len()
    }

    /// State dimension: 2 per DOF plus 1 per muscle.
    pub fn state_len(&self) -> usize {
        2 * self.joints.len() + self.muscles.len()
    }

    /// Slot of theta_k in the state.
    pub fn angle_index(&self, dof: usize) -> usize {
        2 * dof
    }

    /// Slot of omega_k in the state.
    pub fn rate_index(&self, dof: usize) -> usize {
        2 * dof + 1
    }

    /// Slot of P_i in the state.
    pub fn pressure_index(&self, muscle: usize) -> usize {
        2 * self.joints.len() + muscle
    }

    /// Names of the DOFs.
    pub fn dof_names(&self) -> &[String] {
        &self.dof_names
    }

    /// The joints, in DOF order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The muscles as given.
    pub fn muscles(&self) -> &[MuscleSpec] {
        &self.muscles
    }

    /// The environment.
    pub fn environment(&self) -> &Environment {
        &self.environment
    }

    /// The gas.
    pub fn gas(&self) -> &Gas {
        &self.gas
    }

    /// The polytropic indices.
    pub fn polytropic(&self) -> &Polytropic {
        &self.polytropic
    }

    /// The flow regularisation.
    pub fn regularisation(&self) -> Regularisation {
        self.regularisation
    }

    /// Index of the DOF called `name`.
    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dof_names.iter().position(|n| n == name)
    }

    /// Index of the muscle called `name`.
    pub fn muscle_index(&self, name: &str) -> Option<usize> {
        self.muscles.iter().position(|m| m.name == name)
    }

    /// A state with the given angles (rad), zero rates and the given pressures (Pa abs).
    pub fn state(&self, angles: &[f64], pressures: &[f64]) -> [f64; MAX_STATE] {
        let mut y = [0.0; MAX_STATE];
        for (k, a) in angles.iter().take(self.dofs()).enumerate() {
            y[self.angle_index(k)] = *a;
        }
        for (i, p) in pressures.iter().take(self.muscle_count()).enumerate() {
            y[self.pressure_index(i)] = *p;
        }
        y
    }

    /// Length of muscle `i` (m) and its rate (m/s) at state `y`.
    #[inline]
    fn muscle_length(&self, i: usize, y: &[f64]) -> (f64, f64) {
        let m = &self.muscles[i];
        let mut length = self.compiled[i].mount_length;
        let mut rate = 0.0;
        for k in 0..self.joints.len() {
            length -= m.arms[k] * y[2 * k];
            rate -= m.arms[k] * y[2 * k + 1];
        }
        (length, rate)
    }

    /// Muscle i's contraction, volume, flows and force at state `y` under valve `state`.
    #[inline]
    fn muscle_terms(&self, i: usize, state: ValveState, y: &[f64]) -> MuscleTerms {
        let m = &self.muscles[i];
        let c = &self.compiled[i];
        let g = &m.geometry;
        let (length, length_rate) = self.muscle_length(i, y);
        let pressure = y[2 * self.joints.len() + i];
        let raw_volume = g.volume(length);
        let guarded = raw_volume < c.volume_floor;
        let volume = if guarded { c.volume_floor } else { raw_volume };
        let volume_rate = if guarded {
            0.0
        } else {
            g.volume_slope(length) * length_rate
        };
        let mass_flow = match state {
            ValveState::Charge => c.charge.mass_flow(self.environment.supply, pressure),
            ValveState::Block => 0.0,
            ValveState::Exhaust => -c.discharge.mass_flow(pressure, self.environment.atmosphere),
        } - self
            .relief
            .map_or(0.0, |r| r.outflow(pressure, self.environment.atmosphere));
        let contraction = g.contraction(length);
        let force = m.force_scale
            * m.force_law
                .force(g, contraction, pressure - self.environment.atmosphere);
        MuscleTerms {
            contraction,
            volume,
            volume_rate,
            mass_flow,
            force,
            guarded,
        }
    }

    /// The right-hand side dy/dt = f(y) with every valve held in `valves` (one per muscle).
    /// `y` and `dy` have at least [`Model::state_len`] slots. Allocates nothing.
    #[inline]
    pub fn rhs(&self, valves: &[ValveState], y: &[f64], dy: &mut [f64]) {
        let n_dof = self.joints.len();
        let mut torque = [0.0; MAX_DOF];
        for (i, &state) in valves.iter().enumerate().take(self.muscles.len()) {
            let t = self.muscle_terms(i, state, y);
            let pressure = y[2 * n_dof + i];
            let k = self.polytropic.select(state, t.mass_flow);
            dy[2 * n_dof + i] =
                pressure_rate(k, self.rt, t.volume, t.mass_flow, pressure, t.volume_rate);
            let m = &self.muscles[i];
            for (tk, arm) in torque.iter_mut().zip(m.arms.iter()).take(n_dof) {
                *tk += m.count * arm * t.force;
            }
        }
        let passive = self.passive_moment(y);
        for (k, joint) in self.joints.iter().enumerate() {
            let angle = y[2 * k];
            let rate = y[2 * k + 1];
            dy[2 * k] = rate;
            dy[2 * k + 1] = joint.angular_acceleration(torque[k] + passive[k], angle, rate);
        }
    }

    /// The joint torques (N·m) at state `y`: the muscle forces (Eqs. 3, 7) times their moment
    /// arms, summed per DOF (Eq. 8, or the coupled sum), without the flows. The same numbers as
    /// [`Model::observe`]'s `torque`, for what needs only those.
    pub fn torques(&self, y: &[f64]) -> [f64; MAX_DOF] {
        let mut torque = [0.0; MAX_DOF];
        for (i, m) in self.muscles.iter().enumerate() {
            let g = &m.geometry;
            let (length, _) = self.muscle_length(i, y);
            let pressure = y[2 * self.joints.len() + i];
            let force = m.force_scale
                * m.force_law.force(
                    g,
                    g.contraction(length),
                    pressure - self.environment.atmosphere,
                );
            for (k, tk) in torque.iter_mut().enumerate().take(self.joints.len()) {
                *tk += m.count * m.arms[k] * force;
            }
        }
        torque
    }

    /// Whether the volume guard [`MIN_VOLUME_FRACTION`] holds any muscle's chamber at state
    /// `y`: Eq. (7)'s volume at the muscle's length alone, without the flows and forces of
    /// [`Model::observe`].
    pub fn volume_guarded(&self, y: &[f64]) -> bool {
        (0..self.muscles.len()).any(|i| {
            let (length, _) = self.muscle_length(i, y);
            self.muscles[i].geometry.volume(length) < self.compiled[i].volume_floor
        })
    }

    /// Whether the volume guard holds any muscle at any of the states `ys` (each laid out as
    /// [`Model::state_len`]). Eq. (7)'s V(L) is concave for L > 0 (V'' = -6 L / (4 pi n²)), so
    /// over a set of states each muscle's least volume is at its shortest or its longest
    /// length: two volumes per muscle decide, however many the states.
    pub fn volume_guarded_anywhere<'a, I>(&self, ys: I) -> bool
    where
        I: Iterator<Item = &'a [f64]> + Clone,
    {
        (0..self.muscles.len()).any(|i| {
            let (lo, hi) = ys
                .clone()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
                    let l = self.muscle_length(i, y).0;
                    (lo.min(l), hi.max(l))
                });
            if lo > hi {
                return false; // no state
            }
            if lo <= 0.0 || hi.is_nan() {
                // outside the concave branch: state by state
                return ys.clone().any(|y| self.volume_guarded(y));
            }
            let (g, floor) = (&self.muscles[i].geometry, self.compiled[i].volume_floor);
            g.volume(lo) < floor || g.volume(hi) < floor
        })
    }

    /// Everything derived from state `y` under `valves`, for traces and controllers.
    pub fn observe(&self, valves: &[ValveState], y: &[f64]) -> Observation {
        let mut o = Observation::default();
        let n_dof = self.joints.len();
        for (i, &state) in valves.iter().enumerate().take(self.muscles.len()) {
            let t = self.muscle_terms(i, state, y);
            o.force[i] = t.force;
            o.contraction[i] = t.contraction;
            o.volume[i] = t.volume;
            o.mass_flow[i] = t.mass_flow;
            o.volume_guarded[i] = t.guarded;
            let m = &self.muscles[i];
            for k in 0..n_dof {
                o.torque[k] += m.count * m.arms[k] * t.force;
            }
        }
        o
    }
}

fn check_flow_law(path: &str, law: &crate::orifice::FlowLaw) -> Result<(), ModelError> {
    match *law {
        crate::orifice::FlowLaw::Orifice { effective_area } => {
            positive(&format!("{path}.effective_area"), effective_area)
        }
        crate::orifice::FlowLaw::Iso6358 {
            sonic_conductance,
            critical_ratio,
        } => {
            positive(&format!("{path}.sonic_conductance"), sonic_conductance)?;
            if critical_ratio.is_finite() && (0.0..1.0).contains(&critical_ratio) {
                Ok(())
            } else {
                Err(ModelError::range(
                    format!("{path}.critical_ratio"),
                    critical_ratio,
                    "must lie in [0, 1)",
                ))
            }
        }
    }
}

/// The checks of [`Model::new`] on everything but the muscles (`muscles`: how many).
fn check_structure(
    gas: &Gas,
    environment: &Environment,
    polytropic: &Polytropic,
    regularisation: Regularisation,
    joints: &[(String, Joint)],
    muscles: usize,
) -> Result<(), ModelError> {
    if joints.is_empty() || joints.len() > MAX_DOF {
        return Err(ModelError::Structure(format!(
            "a model has 1 to {MAX_DOF} degrees of freedom, not {}",
            joints.len()
        )));
    }
    if muscles == 0 || muscles > MAX_MUSCLES {
        return Err(ModelError::Structure(format!(
            "a model has 1 to {MAX_MUSCLES} muscles, not {muscles}"
        )));
    }
    positive("gas.gas_constant", gas.gas_constant)?;
    if !(gas.gamma > 1.0 && gas.gamma.is_finite()) {
        return Err(ModelError::range("gas.gamma", gas.gamma, "must be > 1"));
    }
    positive("environment.atmosphere", environment.atmosphere)?;
    positive("environment.temperature", environment.temperature)?;
    if !(environment.supply >= environment.atmosphere && environment.supply.is_finite()) {
        return Err(ModelError::range(
            "environment.supply",
            environment.supply,
            format!("must be >= the atmosphere ({} Pa)", environment.atmosphere),
        ));
    }
    for (name, k) in [
        ("polytropic.charging", polytropic.charging),
        ("polytropic.discharging", polytropic.discharging),
        ("polytropic.blocked", polytropic.blocked),
    ] {
        if !(k.is_finite() && (1.0..=gas.gamma).contains(&k)) {
            return Err(ModelError::range(
                name,
                k,
                format!("must lie in [1, gamma = {}]", gas.gamma),
            ));
        }
    }
    if let Regularisation::Linear { ratio } = regularisation {
        if !(ratio > 0.5 && ratio < 1.0) {
            return Err(ModelError::range(
                "regularisation.ratio",
                ratio,
                "must lie in (0.5, 1)",
            ));
        }
    }
    for (name, j) in joints {
        positive(&format!("joints.{name}.inertia"), j.inertia)?;
        non_negative(&format!("joints.{name}.damping"), j.damping)?;
        non_negative(&format!("joints.{name}.wrist_damping"), j.wrist_damping)?;
        non_negative(&format!("joints.{name}.wrist_stiffness"), j.wrist_stiffness)?;
        positive(&format!("joints.{name}.radius"), j.radius)?;
    }
    Ok(())
}

/// The checks of [`Model::new`] on one muscle of a model of `dofs` DOFs.
fn check_muscle(m: &MuscleSpec, dofs: usize) -> Result<(), ModelError> {
    let p = |f: &str| format!("muscles.{}.{f}", m.name);
    let g = &m.geometry;
    positive(&p("geometry.rest_length"), g.rest_length)?;
    positive(&p("geometry.turns"), g.turns)?;
    non_negative(&p("geometry.dead_volume"), g.dead_volume)?;
    if !(g.thread_length > g.rest_length && g.thread_length.is_finite()) {
        return Err(ModelError::range(
            p("geometry.thread_length"),
            g.thread_length,
            format!("must exceed the rest length ({} m)", g.rest_length),
        ));
    }
    if !(m.mount_contraction.is_finite() && (0.0..1.0).contains(&m.mount_contraction)) {
        return Err(ModelError::range(
            p("mount_contraction"),
            m.mount_contraction,
            "must lie in [0, 1)",
        ));
    }
    if !(m.force_scale.is_finite() && m.force_scale > 0.0) {
        return Err(ModelError::range(
            p("force_scale"),
            m.force_scale,
            "must be finite and positive",
        ));
    }
    if !(m.count.is_finite() && m.count >= 1.0) {
        return Err(ModelError::range(p("count"), m.count, "must be >= 1"));
    }
    for (k, a) in m.arms.iter().enumerate() {
        if !a.is_finite() || (k >= dofs && *a != 0.0) {
            return Err(ModelError::range(
                p(&format!("arms[{k}]")),
                *a,
                "must be finite, and zero on a DOF the model does not have",
            ));
        }
    }
    if m.arms.iter().all(|a| *a == 0.0) {
        return Err(ModelError::range(
            p("arms"),
            0.0,
            "a muscle must act on at least one DOF",
        ));
    }
    for (path, law) in [
        ("valve.charge", &m.valve.charge),
        ("valve.discharge", &m.valve.discharge),
    ] {
        check_flow_law(&p(path), law)?;
    }
    Ok(())
}

/// What a muscle's equations need precomputed: its mount length, volume floor and orifices.
fn compile_muscle(
    m: &MuscleSpec,
    gas: &Gas,
    environment: &Environment,
    regularisation: Regularisation,
) -> CompiledMuscle {
    let g = &m.geometry;
    CompiledMuscle {
        mount_length: g.length(m.mount_contraction),
        volume_floor: MIN_VOLUME_FRACTION * (g.volume(g.rest_length) - g.dead_volume)
            + g.dead_volume,
        charge: Restriction::new(
            &m.valve.charge,
            gas,
            environment.temperature,
            regularisation,
        ),
        discharge: Restriction::new(
            &m.valve.discharge,
            gas,
            environment.temperature,
            regularisation,
        ),
    }
}
