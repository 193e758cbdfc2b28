//! Outflows to atmosphere that bypass the directional valves (a leak, a muscle's dump valve),
//! shared by the simulated plant and the supervisor's stopping path: an orifice (Eqs. 1-2) and
//! the isothermal pressure drop it causes (Eq. 6 with that flow).

use pamexo_model::orifice::Restriction;
use pamexo_model::{FlowLaw, Model, ValveState};

/// An orifice of `area` (m²) in the gas and at the temperature of `model`.
pub fn orifice(model: &Model, area: f64) -> Restriction {
    Restriction::new(
        &FlowLaw::Orifice {
            effective_area: area,
        },
        model.gas(),
        model.environment().temperature,
        model.regularisation(),
    )
}

/// Lowers each muscle's pressure rate in `dy` by the isothermal outflow to atmosphere through
/// the orifices `vents(i)` of muscle `i`, in state `y` under `valves` (Pa/s).
pub fn subtract_outflow<'a, I>(
    m: &Model,
    valves: &[ValveState],
    y: &[f64],
    dy: &mut [f64],
    vents: impl Fn(usize) -> I,
) where
    I: IntoIterator<Item = &'a Restriction>,
{
    let atm = m.environment().atmosphere;
    let volume = m.observe(valves, y).volume;
    for (i, v) in volume.iter().enumerate().take(m.muscle_count()) {
        let j = m.pressure_index(i);
        let out: f64 = vents(i).into_iter().map(|r| r.mass_flow(y[j], atm)).sum();
        dy[j] -= m.rt() * out / v;
    }
}
