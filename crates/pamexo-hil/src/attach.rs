//! A session's device: its file checked against the protocol's plant (with an address that
//! overrides the file's), then the connection and the supervisor. Used by `pamexo session
//! --device` and by the console, so both check the same things in the same order.

use crate::device::parse_address;
use crate::{Device, ModbusPlant};
use pamexo_therapy::session::{self, Protocol};
use pamexo_therapy::supervisor::Supervisor;

/// Why a session's device could not be used: bad input (a device file, an address, a protocol
/// the device cannot run) or a failure (a device that does not answer).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttachError {
    /// A file or value that cannot be used; the message names it.
    #[error("{0}")]
    Input(String),
    /// The device or the supervisor could not be started.
    #[error("{0}")]
    Run(String),
}

/// A session's device: its file checked against the protocol's plant, at the given address
/// when one was given, with the plant's nominal model.
pub struct SessionDevice {
    /// The checked device file.
    pub device: Device,
    model: pamexo_model::Model,
    safety: pamexo_scenario::SafetyValves,
}

/// The device file `arg` (or `example`) of a session running `protocol`, checked against the
/// protocol's plant, at `addr` (`HOST:PORT`, named `--address` in messages) when given.
pub fn load_device(
    protocol: &Protocol,
    arg: &str,
    addr: Option<&str>,
) -> Result<SessionDevice, AttachError> {
    let scenario =
        session::plant_scenario(protocol).map_err(|e| AttachError::Run(e.to_string()))?;
    let model = scenario.simulation.model;
    let mut device =
        Device::load_for(arg, &model).map_err(|e| AttachError::Input(e.to_string()))?;
    if let Some(a) = addr {
        device.address =
            parse_address(a).map_err(|m| AttachError::Input(format!("--address {m}")))?;
    }
    one_supply_without_regulator(protocol, &device, arg)?;
    Ok(SessionDevice {
        device,
        model,
        safety: scenario.safety,
    })
}

/// A device without a regulator keeps the supply where it was set by hand: a protocol whose
/// exercises start at different pressures cannot run on it (the second would trip on the
/// supply check), so it is refused before anything starts, naming the exercise and the key.
fn one_supply_without_regulator(
    protocol: &Protocol,
    device: &Device,
    arg: &str,
) -> Result<(), AttachError> {
    if device.regulator.is_some() {
        return Ok(());
    }
    let first = protocol.exercises[0].settings.p_init();
    let Some((j, other)) = protocol
        .exercises
        .iter()
        .enumerate()
        .find(|(_, e)| (e.settings.p_init() - first).abs() > 1.0)
    else {
        return Ok(());
    };
    Err(AttachError::Input(format!(
        "the protocol's exercise[{j}] ({:?}) starts at P_init {:.2} bar abs and exercise[0] ({:?}) at {:.2}: the device {arg} ({}) has no regulator (supply.regulator_register is not set), so its supply stays where it is set by hand and one protocol runs at one P_init; give every exercise the same P_init, or use a device with a regulator",
        other.name,
        other.settings.p_init() / 1e5,
        protocol.exercises[0].name,
        first / 1e5,
        device.name,
    )))
}

/// Connects to the device of `protocol` and checks it (nothing moves before): the plant and
/// its supervisor. Nothing is written until this succeeds, so a device that is not there, never
/// answers or answers garbage leaves an earlier session's folder as it was. `note` receives
/// what the operator should read (the faults a device does not inject; the address).
pub fn connect(
    protocol: &Protocol,
    d: SessionDevice,
    note: &dyn Fn(&str),
) -> Result<(ModbusPlant, Supervisor), AttachError> {
    if !protocol.faults.is_empty() {
        note(&format!(
            "note: the protocol's {} fault(s) are not injected on a device (a simulated plant's faults; `pamexo device-sim --protocol` injects them)",
            protocol.faults.len()
        ));
    }
    let config = crate::supervisor_config(protocol.period, &d.device).with_safety(&d.safety);
    note(&format!(
        "connecting to {} at {} ...",
        d.device.name, d.device.address
    ));
    let plant = ModbusPlant::connect(
        d.device,
        d.model.clone(),
        config.pressure_range,
        config.angle_range,
    )
    .map_err(|e| AttachError::Run(e.to_string()))?;
    let sup = Supervisor::new(d.model, protocol.profile.clone(), config)
        .map_err(|e| AttachError::Run(e.to_string()))?;
    Ok((plant, sup))
}
