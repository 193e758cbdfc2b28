//! The spasm envelope: which spasms venting can contain. After a spasm is detected every muscle
//! vents, so the device adds no torque but the passive tension of a muscle stretched past its
//! rest length (the force law at zero gauge pressure, Eqs. 3/4 at p = p_atm). The torque limit
//! holds while the wrist stays inside the **containment range** of its DOF: the angles at which
//! the vented muscles' torque stays within the limit ([`containment`]).
//!
//! How far a spasm of torque T (N·m) lasting d (s) drives a wrist of inertia J, damping B
//! (bearing plus wrist, N·m·s/rad) and stiffness k (N·m/rad) from where it is, ignoring the
//! muscles' own resistance (so an upper bound), from J θ'' + B θ' + k θ = T:
//! - while it acts, |θ'| ≤ |T| / B, so it moves at most |T| d / B; after it ends, the wrist
//!   coasts J |θ'| / B ≤ |T| d / B more: at most 2 |T| d / B in all;
//! - with k > 0 a step of T overshoots its static deflection |T| / k at most twice: 2 |T| / k.
//!   For a passive wrist over both angles k is its least stiffness
//!   ([`pamexo_model::PassiveWrist::least_stiffness`]): its potential is at least ½ k |θ|², so
//!   the energy T·θ that a constant torque puts in bounds |θ| by 2 |T| / k just the same.
//!
//! [`excursion`] is the smaller of the two. A spasm is inside the envelope when the wrist's
//! angle at its onset plus that excursion stays inside the containment range, and |T| plus the
//! device's torque at its onset |τ₀| is at most the patient's torque limit ([`contained`]).
//! The second rule is the muscles' own: until they have vented, a charged antagonist pair
//! resists the spasm like a spring, so the device's torque heads for τ₀ plus the spasm's; and
//! the dump vents the pair unevenly (the stretched muscle, at the lower pressure, has the larger
//! force gain and loses its force first), which releases the holding torque in the direction it
//! already pulls. Neither is bounded in closed form; the rule is the measured one
//! (docs/therapy.md, "Venting against a spasm"). A wrist with little damping and no stiffness
//! (a spasm of 0.48 N·m for 0.1 s on radial/ulnar with B = 0.019 N·m·s/rad moves it up to 5 rad)
//! has a small envelope: no valve can stop a spasm that drives the wrist beyond it; end stops
//! at the range of motion can.

use crate::profile::Profile;
use pamexo_model::{Model, ValveState, MAX_MUSCLES};

/// Angular step of the containment search, rad (0.05 degrees).
const SEARCH_STEP: f64 = 0.05 * std::f64::consts::PI / 180.0;

/// The containment range of DOF `dof` for a torque limit (N·m): the angles (negative, positive,
/// rad) out to which the vented muscles' torque on that DOF stays within the limit, the other
/// DOF at zero. Searched out to ±90 degrees.
pub fn containment(model: &Model, dof: usize, torque_limit: f64) -> (f64, f64) {
    let atm = model.environment().atmosphere;
    let vent = [ValveState::Exhaust; MAX_MUSCLES];
    let n_m = model.muscle_count();
    let reach = |sign: f64| {
        let mut last = 0.0;
        let mut a = 0.0f64;
        while a <= std::f64::consts::FRAC_PI_2 {
            let mut angles = vec![0.0; model.dofs()];
            angles[dof] = sign * a;
            let y = model.state(&angles, &vec![atm; n_m]);
            let t = model.observe(&vent[..n_m], &y).torque[dof];
            if t.abs() > torque_limit {
                return last;
            }
            last = sign * a;
            a += SEARCH_STEP;
        }
        last
    };
    (reach(-1.0), reach(1.0))
}

/// The upper bound of the module docs on how far a spasm of `torque` (N·m) lasting
/// `duration` (s) moves DOF `dof` of `model` (a session's plant: its joints carry the
/// patient's wrist stiffness and damping), rad.
pub fn excursion(model: &Model, dof: usize, torque: f64, duration: f64) -> f64 {
    let j = &model.joints()[dof];
    let by_damping = 2.0 * torque.abs() * duration / (j.damping + j.wrist_damping);
    let stiffness = j.wrist_stiffness + model.passive().map_or(0.0, |p| p.least_stiffness());
    if stiffness > 0.0 {
        by_damping.min(2.0 * torque.abs() / stiffness)
    } else {
        by_damping
    }
}

/// Whether a spasm of `torque` (N·m, signed) lasting `duration` (s) on DOF `dof` of a session's
/// plant `model`, starting with the joint at `onset` (rad) and the device's torque at
/// `onset_torque` (N·m; the largest of the exercise where the onset is not known), is inside
/// the envelope of `profile`'s torque limit (module docs).
pub fn contained(
    model: &Model,
    profile: &Profile,
    dof: usize,
    torque: f64,
    duration: f64,
    onset: f64,
    onset_torque: f64,
) -> bool {
    if torque.abs() + onset_torque.abs() > profile.torque_limit {
        return false;
    }
    let (lo, hi) = containment(model, dof, profile.torque_limit);
    let reach = onset + torque.signum() * excursion(model, dof, torque, duration);
    reach >= lo && reach <= hi
}
