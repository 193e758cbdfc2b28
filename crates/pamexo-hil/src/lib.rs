//! Hardware in the loop: the wrist's valve terminal over Modbus/TCP.
//!
//! - [`attach`]: a session's device, checked against the protocol, then connected and
//!   supervised (the command line's and the console's sessions on hardware).
//! - [`device`]: the device file, the register map of a terminal (valves, supply shut-off and
//!   dump, pressure inputs with their scaling, encoders, watchdog).
//! - [`client`]: [`client::ModbusPlant`], a [`pamexo_therapy::plant::Plant`] over the wire, so
//!   the session, the supervisor and the controller run on hardware unchanged.
//! - [`server`]: the device simulator, the simulated plant behind a real Modbus/TCP server
//!   with the same register map, sensor noise, latency, dropped answers and link faults.
//!
//! # Example
//!
//! The simulated wrist behind a Modbus/TCP server on a free loopback port, and the plant that
//! talks to it, checked before anything moves:
//!
//! ```
//! use pamexo_hil::{Device, DeviceSim, ModbusPlant, SimOptions};
//! use pamexo_therapy::plant::{Plant, SimulatedPlant};
//!
//! let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
//! let plant = SimulatedPlant::at_rest(&scenario, vec![]);
//! let model = plant.model().clone();
//! let atm = model.environment().atmosphere;
//! let mut device = Device::load_for("example", &model).unwrap();
//! let sim = DeviceSim::start(device.clone(), plant, "127.0.0.1:0".parse().unwrap(), SimOptions::default()).unwrap();
//! device.address = sim.address();
//! let mut wire = ModbusPlant::connect(device, model, (0.5e5, 12e5), 1.5).unwrap();
//! wire.advance(1e-3).unwrap();
//! let s = wire.sensors();
//! // at rest, every muscle at atmosphere (within the 16-bit converter's 39 Pa step)
//! assert!(s.stamps.pressure[0].valid && (s.pressure[0] - atm).abs() < 40.0);
//! sim.stop();
//! ```

pub mod attach;
pub mod client;
pub mod device;
pub mod server;

pub use client::ModbusPlant;
pub use device::{Device, DeviceError};
pub use server::{DeviceSim, LinkFault, LinkFaultKind, SimOptions};

/// The supervisor's settings over the link to `device` at `period` s: a value may be as old as
/// one request may take (the response timeout) plus two periods (the terminal's sample may be a
/// period old when read, and the read lands a period after the one it serves). An older value
/// means the terminal's sample counter stopped, which no healthy link shows; a tighter bound
/// trips on the host's own scheduling delays.
pub fn supervisor_config(
    period: f64,
    device: &Device,
) -> pamexo_therapy::supervisor::SupervisorConfig {
    let c = pamexo_therapy::supervisor::SupervisorConfig::for_period(period);
    pamexo_therapy::supervisor::SupervisorConfig {
        max_sensor_age: c.max_sensor_age.max(device.response_timeout + 2.0 * period),
        ..c
    }
}

/// A [`pamexo_therapy::stepper::Stepper`] over the terminal of `device` (connected and checked,
/// [`ModbusPlant::connect`]) whose nominal model is `model`, supervised every `period` s against
/// `profile`'s limits and paced by the clock: a controller of one's own (Python's
/// `pamexo.Plant.over_device`) on hardware. `safety` gives the dump valves the supervisor's
/// stopping check follows (the plant scenario's `[safety]`).
pub fn supervised(
    device: Device,
    model: pamexo_model::Model,
    safety: &pamexo_scenario::SafetyValves,
    profile: &pamexo_therapy::Profile,
    period: f64,
) -> Result<pamexo_therapy::stepper::Stepper, pamexo_therapy::TherapyError> {
    let config = supervisor_config(period, &device).with_safety(safety);
    config.check().map_err(pamexo_therapy::TherapyError::Run)?;
    let plant = ModbusPlant::connect(
        device,
        model.clone(),
        config.pressure_range,
        config.angle_range,
    )?;
    let sup = pamexo_therapy::supervisor::Supervisor::new(model, profile.clone(), config)
        .map_err(pamexo_therapy::TherapyError::Run)?;
    Ok(pamexo_therapy::stepper::Stepper::new(
        Box::new(plant),
        sup,
        profile,
    ))
}
