//! How a supervisor's output reaches a plant: the safety valves latched once, the valves every
//! period, and the safe state sent again after a failed link. Above both the plant and the
//! supervisor, which do not import each other.

use crate::error::TherapyError;
use crate::plant::{Latched, Plant, Sensors};
use crate::supervisor::{Output, Supervisor};
use pamexo_model::{ValveState, MAX_MUSCLES};

/// Applies a supervisor's output to a plant, as every supervised period does: the shut-off and
/// the dump valves once when first asked for, then the valves of the first `muscles`.
/// The first failure is returned once every command has been tried, so a failed shut-off
/// still leaves the valves commanded.
pub fn apply_output(
    plant: &mut dyn Plant,
    out: &Output,
    muscles: usize,
    latched: &mut Latched,
) -> Result<(), TherapyError> {
    let mut first = Ok(());
    if out.shut_off && !latched.shut_off {
        first = first.and(plant.shut_off_supply());
        latched.shut_off = true;
    }
    if out.dump_muscles && !latched.dumped {
        first = first.and(plant.dump_muscles());
        latched.dumped = true;
    }
    first.and(plant.apply(&out.valves[..muscles]))
}

/// After a failed link to `plant`: `sup` trips (`communication`, at `time`) and the safe state
/// it then commands for the last sample `last` is sent once more, every safety command again
/// whatever was latched before. Returns what was latched, or why it did not get through (the
/// device's watchdog must then vent).
pub fn command_after_link_failure(
    plant: &mut dyn Plant,
    sup: &mut Supervisor,
    last: &Sensors,
    time: f64,
    cause: &str,
) -> Result<(Latched, [ValveState; MAX_MUSCLES]), TherapyError> {
    sup.communication_lost(time, cause);
    let n_m = plant.model().muscle_count();
    let out = sup.step(last, &[ValveState::Block; MAX_MUSCLES][..n_m]);
    let mut fresh = Latched::default();
    apply_output(plant, &out, n_m, &mut fresh)?;
    Ok((fresh, out.valves))
}
