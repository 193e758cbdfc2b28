//! Hardware in the loop: the wrist's valve terminal over Modbus/TCP.
//!
//! - [`device`]: the device file, the register map of a terminal (valves, supply shut-off and
//!   dump, pressure inputs with their scaling, encoders, watchdog).
//! - [`client`]: [`client::ModbusPlant`], a [`pamexo_therapy::plant::Plant`] over the wire, so
//!   the session, the supervisor and the controller run on hardware unchanged.
//! - [`server`]: the device simulator, the simulated plant behind a real Modbus/TCP server
//!   with the same register map, sensor noise, latency, dropped answers and link faults.

pub mod client;
pub mod device;
pub mod server;

pub use client::ModbusPlant;
pub use device::{Device, DeviceError};
pub use server::{DeviceSim, LinkFault, LinkFaultKind, SimOptions};
