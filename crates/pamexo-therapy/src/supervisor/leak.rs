//! The reaction to air leaving a muscle where its valve cannot let it out: a pressure below its
//! prediction (a leak, a hose off its fitting).
//!
//! Such a muscle is no counterweight: it empties whatever its directional valve does, and its
//! antagonist, left to exhaust through its flow-control valve (a fraction of a mm²), drives the
//! wrist. So the supervisor estimates the leak's effective area from how fast the pressure
//! falls below its prediction (Eq. 6 solved for the outflow, then Eqs. 1-2 for the area, in
//! m²) and follows both venting reactions from the measured state with that leak on the
//! nominal model (the stopping check's path, `Supervisor::follow`): the dump
//! ([`Reaction::VentNow`]: every muscle's dump valve opens, so the antagonist empties as fast as
//! the leak) while its path keeps a tenth of every limit free, otherwise whichever of the two
//! goes less far beyond the limits (`Supervisor::excess`). The estimate
//! comes from the last period alone, so a leak that began inside it is underestimated; the
//! dump is preferred for that reason, and the estimate never goes below [`LEAK_FLOOR`].

use super::stopping::STOP_SPEED_GUARD;
use super::{Reaction, Supervisor};
use pamexo_model::{ValveState, MAX_DOF, MAX_MUSCLES, MAX_STATE};

/// The smallest leak the choice assumes, m² (0.05 mm²: the detection floor of a muscle at
/// 6 bar, docs/therapy.md).
pub const LEAK_FLOOR: f64 = 0.05e-6;

impl Supervisor {
    /// The effective area (m²) of a leak from muscle `i` that lowers its pressure below the
    /// prediction at `rate` Pa/s in state `y`: ṁ = -rate · V / (R T) (Eq. 6) through an
    /// orifice to atmosphere (Eqs. 1-2, linear in the area). Zero when the pressure does not
    /// fall below the prediction.
    pub(super) fn leak_area(&self, i: usize, y: &[f64; MAX_STATE], rate: f64) -> f64 {
        let m = &self.predict;
        let atm = m.environment().atmosphere;
        let p = y[m.pressure_index(i)];
        let per_mm2 = crate::vent::orifice(m, 1e-6).mass_flow(p, atm);
        if !(per_mm2 > 0.0 && rate < 0.0) {
            return 0.0;
        }
        let blocked = [ValveState::Block; MAX_MUSCLES];
        let volume = m
            .observe(&blocked[..m.muscle_count()], &y[..m.state_len()])
            .volume[i];
        -rate * volume / (m.rt() * per_mm2) * 1e-6
    }

    /// The reaction to a leak of `area` m² from muscle `i`, chosen by following both venting
    /// reactions from `start` with that leak (module docs): the dump while its path keeps
    /// [`STOP_SPEED_GUARD`] of every limit free, otherwise whichever path goes less far
    /// ([`Supervisor::excess`]). Chosen once, at the first leak found; later findings keep it.
    pub(super) fn leak_reaction(&self, i: usize, area: f64, start: &[f64; MAX_STATE]) -> Reaction {
        if let Some(r) = self.leak_choice.get() {
            return r;
        }
        let r = self.choose_for_leak(i, area, start);
        self.leak_choice.set(Some(r));
        r
    }

    fn choose_for_leak(&self, i: usize, area: f64, start: &[f64; MAX_STATE]) -> Reaction {
        let orifice = crate::vent::orifice(&self.predict, area.max(LEAK_FLOOR));
        let worst = |r: Reaction| {
            let mut worst = f64::NEG_INFINITY;
            self.follow(r, start, (Some((i, &orifice)), true), |_, y, torque| {
                worst = worst.max(self.excess(y, torque));
            });
            worst
        };
        let dump = worst(Reaction::VentNow);
        // the dump while it keeps the guard; otherwise whichever goes less far
        if dump > -STOP_SPEED_GUARD && worst(Reaction::Vent) < dump {
            Reaction::Vent
        } else {
            Reaction::VentNow
        }
    }

    /// How far state `y` (muscle torques `torque`) goes beyond the profile's limits, the worst
    /// over every DOF as a share of each limit: speed over its limit, torque over its limit, the
    /// angle beyond its range over the range's width (negative while inside them all).
    pub(super) fn excess(&self, y: &[f64; MAX_STATE], torque: &[f64; MAX_DOF]) -> f64 {
        let m = &self.predict;
        let p = &self.profile;
        let mut worst = f64::NEG_INFINITY;
        for k in 0..m.dofs() {
            let (lo, hi) = p.range[k];
            let a = y[m.angle_index(k)];
            let range = (lo - a).max(a - hi) / (hi - lo).max(1e-9);
            let speed = y[m.rate_index(k)].abs() / p.max_speed - 1.0;
            let torque = torque[k].abs() / p.torque_limit - 1.0;
            worst = worst.max(range).max(speed).max(torque);
        }
        worst
    }
}
