//! The valves of a reaction: hold (every valve blocked, a muscle at the pressure limit exhausts),
//! the staged vent (a counterweight or a brake stays blocked, every other muscle exhausts) and
//! the dump's directional valves (the counterweights only).

use super::*;

impl Supervisor {
    /// The valves of the reaction in force for the measured sample.
    pub(super) fn safe_valves(&self, s: &Sensors) -> [ValveState; MAX_MUSCLES] {
        match self.reaction {
            None => [ValveState::Block; MAX_MUSCLES],
            Some(r) => self.valves_for(r, &self.state_of(s)),
        }
    }

    /// The valves of reaction `r` in state `y` (module docs: the staged vent); the stopping
    /// check follows the reaction with the same rule.
    #[allow(clippy::needless_range_loop)] // k indexes several per-DOF arrays
    pub(super) fn valves_for(
        &self,
        r: Reaction,
        y: &[f64; MAX_STATE],
    ) -> [ValveState; MAX_MUSCLES] {
        let m = &self.model;
        let n_m = m.muscle_count();
        let p = &self.profile;
        let pressure = |i: usize| y[m.pressure_index(i)];
        // a muscle at the pressure limit never holds its air
        let at_limit = |i: usize| pressure(i) >= p.max_pressure || pressure(i).is_nan();
        let mut valves = [ValveState::Block; MAX_MUSCLES];
        match r {
            Reaction::Hold => {
                for (i, v) in valves.iter_mut().enumerate().take(n_m) {
                    if at_limit(i) {
                        *v = ValveState::Exhaust;
                    }
                }
                return valves;
            }
            Reaction::Vent | Reaction::VentNow => {}
        }
        let exhaust = [ValveState::Exhaust; MAX_MUSCLES];
        let torque = if y[..m.state_len()].iter().all(|v| v.is_finite()) {
            m.observe(&exhaust[..n_m], &y[..m.state_len()]).torque
        } else {
            [0.0; MAX_DOF]
        };
        self.staged_vent(y, &torque, r == Reaction::Vent)
    }

    /// The staged vent's valves in state `y` with muscle torques `torque` (module docs); with
    /// `brakes` false only the counterweights stay blocked (the directional valves under
    /// [`Reaction::VentNow`], while the dump valves open).
    #[allow(clippy::needless_range_loop)] // k indexes several per-DOF arrays
    pub(super) fn staged_vent(
        &self,
        y: &[f64; MAX_STATE],
        torque: &[f64; MAX_DOF],
        brakes: bool,
    ) -> [ValveState; MAX_MUSCLES] {
        let m = &self.model;
        let p = &self.profile;
        let pressure = |i: usize| y[m.pressure_index(i)];
        let at_limit = |i: usize| pressure(i) >= p.max_pressure || pressure(i).is_nan();
        let mut valves = [ValveState::Block; MAX_MUSCLES];
        let brake = self.config.brake_speed_fraction * p.max_speed;
        for (i, mu) in m.muscles().iter().enumerate() {
            let mut hold = false;
            for k in 0..m.dofs() {
                let (angle, rate) = (y[m.angle_index(k)], y[m.rate_index(k)]);
                let a = mu.arms[k];
                let counterweight =
                    torque[k] * a < 0.0 && torque[k].abs() > self.config.balance_torque;
                let ahead = angle + rate * self.config.range_lookahead;
                let heading_out = ahead < p.range[k].0 || ahead > p.range[k].1;
                let braking = brakes
                    && rate * a < 0.0
                    && (rate.abs() > brake || heading_out)
                    && torque[k].abs() < 0.8 * p.torque_limit;
                hold |= counterweight || braking;
            }
            valves[i] = if hold && !at_limit(i) {
                ValveState::Block
            } else {
                ValveState::Exhaust
            };
        }
        valves
    }
}
