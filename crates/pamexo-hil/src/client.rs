//! [`ModbusPlant`]: the plant behind a valve terminal over Modbus/TCP.
//!
//! One control period is three requests: the valve, shut-off and dump coils in one write, the
//! watchdog counter, and (in [`Plant::advance`]) the input block in one read. Every request
//! has the device file's response timeout; any failure (a lost connection, a timeout, an
//! exception answer) is a [`TherapyError::Device`] that names the request, and the session
//! then trips and commands the safe state. Each value's stamp is the host time at which a read
//! brought a new sample counter; a terminal whose counter stops keeps its old stamps, so the
//! supervisor sees the data age and trips.

use crate::device::Device;
use pamexo_model::{Model, ValveState, MAX_DOF, MAX_MUSCLES};
use pamexo_therapy::plant::{Plant, Sensors, Stamp, Stamps};
use pamexo_therapy::TherapyError;
use std::time::{Duration, Instant};
use tokio_modbus::client::{Context, Reader, Writer};
use tokio_modbus::Slave;

/// A blocking Modbus/TCP client: tokio-modbus's async client on a current-thread runtime of
/// its own, over a stream with `TCP_NODELAY` (small frames go out at once), every request
/// bounded by the response timeout. After a timeout or a broken stream the connection is out
/// of step (a late answer would be taken for the next request's), so the next request first
/// reconnects: the safe-state command after a timed-out period goes over a fresh connection
/// and its own answer says whether it arrived.
struct Link {
    rt: tokio::runtime::Runtime,
    ctx: Context,
    timeout: Duration,
    addr: std::net::SocketAddr,
    unit: u8,
    connect: Duration,
    out_of_step: bool,
}

impl Link {
    fn connect(
        addr: std::net::SocketAddr,
        unit: u8,
        connect: Duration,
        timeout: Duration,
    ) -> std::io::Result<Link> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let ctx = Self::attach(&rt, addr, unit, connect)?;
        Ok(Link {
            rt,
            ctx,
            timeout,
            addr,
            unit,
            connect,
            out_of_step: false,
        })
    }

    fn attach(
        rt: &tokio::runtime::Runtime,
        addr: std::net::SocketAddr,
        unit: u8,
        connect: Duration,
    ) -> std::io::Result<Context> {
        let stream = rt.block_on(async {
            tokio::time::timeout(connect, tokio::net::TcpStream::connect(addr))
                .await
                .map_err(|_| {
                    std::io::Error::new(std::io::ErrorKind::TimedOut, "connection timed out")
                })?
        })?;
        stream.set_nodelay(true)?;
        Ok(tokio_modbus::client::tcp::attach_slave(stream, Slave(unit)))
    }

    fn run<T>(
        &mut self,
        f: impl AsyncFnOnce(&mut Context) -> tokio_modbus::Result<T>,
    ) -> Result<T, String> {
        if self.out_of_step {
            self.ctx = Self::attach(&self.rt, self.addr, self.unit, self.connect)
                .map_err(|e| format!("cannot reconnect after the failed request: {e}"))?;
            self.out_of_step = false;
        }
        let timeout = self.timeout;
        let ctx = &mut self.ctx;
        let r = self
            .rt
            .block_on(async move { tokio::time::timeout(timeout, f(ctx)).await });
        match r {
            Err(_) => {
                self.out_of_step = true;
                Err(format!(
                    "no answer within {:.1} ms (response timeout)",
                    timeout.as_secs_f64() * 1e3
                ))
            }
            Ok(Ok(Ok(v))) => Ok(v),
            Ok(Ok(Err(code))) => Err(format!("exception answer {code:?}")),
            Ok(Err(e)) => {
                self.out_of_step = true;
                Err(e.to_string())
            }
        }
    }
}

/// The plant behind a Modbus/TCP valve terminal.
pub struct ModbusPlant {
    device: Device,
    model: Model,
    ctx: Link,
    start: Instant,
    coils: Vec<bool>,
    shut_off: bool,
    dumped: bool,
    watchdog: u16,
    last_seq: Option<u16>,
    clock: DeviceClock,
    sensors: Sensors,
    previous_angle: Option<(f64, [f64; MAX_DOF])>,
}

impl std::fmt::Debug for ModbusPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModbusPlant")
            .field("device", &self.device.name)
            .field("address", &self.device.address)
            .finish()
    }
}

fn link(device: &Device, what: &str, e: impl std::fmt::Display) -> TherapyError {
    TherapyError::Device(format!(
        "{} at {}: {what}: {e}",
        device.name, device.address
    ))
}

impl ModbusPlant {
    /// Connects to the terminal of `device` for a plant whose nominal model is `model`, and
    /// checks it before any valve moves: it must answer, its sample counter must advance, and
    /// every pressure must be valid and within `pressure_range` (Pa abs) and every angle within
    /// ±`angle_range` (rad). Nothing is written: the session's first period writes the valves
    /// and the watchdog, so the terminal's watchdog is armed from then on.
    pub fn connect(
        device: Device,
        model: Model,
        pressure_range: (f64, f64),
        angle_range: f64,
    ) -> Result<Self, TherapyError> {
        let ctx = Link::connect(
            device.address,
            device.unit_id,
            Duration::from_secs_f64(device.connect_timeout),
            Duration::from_secs_f64(device.response_timeout),
        )
        .map_err(|e| link(&device, "cannot connect", e))?;
        let (_, n) = device.coil_block();
        let atm = model.environment().atmosphere;
        let mut plant = ModbusPlant {
            coils: vec![false; n as usize],
            device,
            model,
            ctx,
            start: Instant::now(),
            shut_off: false,
            dumped: false,
            watchdog: 0,
            last_seq: None,
            clock: DeviceClock::default(),
            sensors: Sensors {
                time: 0.0,
                angle: [0.0; MAX_DOF],
                angle_seq: [0; MAX_DOF],
                rate: [0.0; MAX_DOF],
                pressure: [atm; MAX_MUSCLES],
                supply: atm,
                stamps: Stamps::all(f64::NEG_INFINITY),
                switched: None,
            },
            previous_angle: None,
        };
        plant.check_alive(pressure_range, angle_range)?;
        plant.start = Instant::now();
        plant.last_seq = None;
        plant.clock = DeviceClock::default();
        plant.previous_angle = None;
        // the clock's offset is the least delayed of these answers: one slow first answer
        // would otherwise stamp the session's first samples late
        for _ in 0..CLOCK_READS {
            plant.read_inputs()?;
        }
        Ok(plant)
    }

    /// Two reads 20 ms apart: answers, an advancing counter, plausible values.
    fn check_alive(
        &mut self,
        pressure_range: (f64, f64),
        angle_range: f64,
    ) -> Result<(), TherapyError> {
        self.read_inputs()?;
        let first = self.last_seq;
        std::thread::sleep(Duration::from_millis(20));
        self.read_inputs()?;
        if self.last_seq == first {
            return Err(link(&self.device, "refused before any valve moved", "its sample counter did not advance in 20 ms (the input modules deliver no new samples)"));
        }
        let s = self.sensors;
        let channels = self
            .model
            .muscles()
            .iter()
            .enumerate()
            .map(|(i, m)| (m.name.clone(), s.pressure[i], s.stamps.pressure[i].valid));
        for (name, p, valid) in channels.chain(std::iter::once((
            "supply".to_string(),
            s.supply,
            s.stamps.supply.valid,
        ))) {
            if !(valid && p >= pressure_range.0 && p <= pressure_range.1) {
                return Err(link(&self.device, "refused before any valve moved", format!(
                    "pressure {name} reads {:.3} bar abs{}: expected a valid value in [{:.2}, {:.2}] bar abs",
                    p / 1e5,
                    if valid { "" } else { " (invalid: outside the converter's range)" },
                    pressure_range.0 / 1e5,
                    pressure_range.1 / 1e5
                )));
            }
        }
        for (k, d) in self.model.dof_names().iter().enumerate() {
            if s.angle[k].is_nan() || s.angle[k].abs() > angle_range {
                return Err(link(
                    &self.device,
                    "refused before any valve moved",
                    format!(
                        "encoder {d} reads {:.2} degrees: expected within ±{:.0} degrees",
                        s.angle[k].to_degrees(),
                        angle_range.to_degrees()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The device this plant talks to.
    pub fn device(&self) -> &Device {
        &self.device
    }

    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Writes the coil block (valves, shut-off, dump) and the watchdog.
    fn write_outputs(&mut self, valves: &[ValveState]) -> Result<(), TherapyError> {
        let (lo, _) = self.device.coil_block();
        self.coils.iter_mut().for_each(|c| *c = false);
        for (i, &(charge, exhaust)) in self.device.valves.iter().enumerate() {
            let v = valves.get(i).copied().unwrap_or(ValveState::Block);
            self.coils[(charge - lo) as usize] = v == ValveState::Charge;
            self.coils[(exhaust - lo) as usize] = v == ValveState::Exhaust;
        }
        self.coils[(self.device.shutoff_coil - lo) as usize] = !self.shut_off;
        // the dump valves are normally open: energised to keep them closed
        self.coils[(self.device.dump_coil - lo) as usize] = !self.dumped;
        // disjoint fields: the coils are lent to the request, not copied
        let coils = &self.coils;
        let sent = self.now();
        self.ctx
            .run(async |c| c.write_multiple_coils(lo, coils).await)
            .map_err(|e| link(&self.device, &format!("writing coils {lo}.."), e))?;
        // the terminal switched its outputs between sending and its answer; the supervisor
        // predicts the pressures with that switch (a loaded host may send late)
        self.sensors.switched = Some((sent, self.now()));
        self.watchdog = self.watchdog.wrapping_add(1);
        let (reg, value) = (self.device.watchdog_register, self.watchdog);
        self.ctx
            .run(async |c| c.write_single_register(reg, value).await)
            .map_err(|e| link(&self.device, "writing the watchdog", e))
    }

    /// Reads the input block into the sensor sample.
    fn read_inputs(&mut self) -> Result<(), TherapyError> {
        let (lo, n) = self.device.input_block();
        let words = self
            .ctx
            .run(async |c| c.read_input_registers(lo, n).await)
            .map_err(|e| link(&self.device, &format!("reading inputs {lo}..{}", lo + n), e))?;
        if words.len() != n as usize {
            return Err(link(
                &self.device,
                "reading inputs",
                format!("{} registers for {n} asked", words.len()),
            ));
        }
        let now = self.now();
        let word = |r: u16| words[(r - lo) as usize];
        let long = |r: u16| ((u32::from(word(r)) << 16) | u32::from(word(r + 1))) as i32;
        let seq = word(self.device.sequence_register);
        let fresh = self.last_seq != Some(seq);
        self.last_seq = Some(seq);
        let sampled = match self.device.time_register {
            Some(r) => self
                .clock
                .map(u32::from(word(r)) << 16 | u32::from(word(r + 1)), now),
            None => now,
        };
        let s = &mut self.sensors;
        s.time = now;
        if !fresh {
            return Ok(());
        }
        let now = sampled;
        let atm = self.model.environment().atmosphere;
        for (i, a) in self.device.pressure.iter().enumerate() {
            let (gauge, valid) = a.decode(word(a.register));
            s.pressure[i] = gauge + atm;
            s.stamps.pressure[i] = Stamp { time: now, valid };
        }
        let (gauge, valid) = self.device.supply.decode(word(self.device.supply.register));
        s.supply = gauge + atm;
        s.stamps.supply = Stamp { time: now, valid };
        let mut angle = [0.0; MAX_DOF];
        for (k, e) in self.device.encoders.iter().enumerate() {
            let counts = i64::from(long(e.register)) - e.zero_counts;
            angle[k] = counts as f64 * e.rad_per_count();
            s.angle[k] = angle[k];
            s.angle_seq[k] = s.angle_seq[k].wrapping_add(1);
            s.stamps.angle[k] = Stamp::fresh(now);
            s.rate[k] = match (e.rate_register, self.previous_angle) {
                (Some(r), _) => f64::from(long(r)) * e.rad_per_count(),
                (None, Some((t0, a0))) if now > t0 => (angle[k] - a0[k]) / (now - t0),
                (None, _) => 0.0,
            };
        }
        self.previous_angle = Some((now, angle));
        Ok(())
    }
}

/// Reads of the inputs that start the clock mapping when a plant connects.
const CLOCK_READS: usize = 8;

/// The terminal's sample clock mapped onto the host's: a sample taken at device time d µs was
/// taken at host time d + offset, where offset is the smallest (arrival - device time) seen,
/// the answer with the least delay, let rise by 100 ppm of elapsed time to follow a drift of the
/// two clocks. Jitter in the answers' delays then does not enter the sample times.
#[derive(Debug, Clone, Copy, Default)]
struct DeviceClock {
    /// Unwrapped device time of the last sample, s, and its raw value.
    last: Option<(f64, u32)>,
    offset: Option<(f64, f64)>,
}

impl DeviceClock {
    fn map(&mut self, raw: u32, arrival: f64) -> f64 {
        let device = match self.last {
            Some((t, r)) => t + f64::from(raw.wrapping_sub(r)) * 1e-6,
            None => f64::from(raw) * 1e-6,
        };
        self.last = Some((device, raw));
        let seen = arrival - device;
        let offset = match self.offset {
            Some((o, at)) => (o + 1e-4 * (arrival - at)).min(seen),
            None => seen,
        };
        self.offset = Some((offset, arrival));
        device + offset
    }
}

impl Plant for ModbusPlant {
    fn model(&self) -> &Model {
        &self.model
    }

    fn apply(&mut self, valves: &[ValveState]) -> Result<(), TherapyError> {
        self.write_outputs(valves)
    }

    fn set_supply(&mut self, supply: f64) -> Result<(), TherapyError> {
        self.model = self
            .model
            .with_supply(supply)
            .map_err(|e| TherapyError::Run(e.to_string()))?;
        if let Some((register, bar_per_count)) = self.device.regulator {
            let gauge = (supply - self.model.environment().atmosphere) / 1e5;
            let count = (gauge / bar_per_count).round().clamp(0.0, 65535.0) as u16;
            self.ctx
                .run(async |c| c.write_single_register(register, count).await)
                .map_err(|e| link(&self.device, "writing the regulator setpoint", e))?;
        }
        Ok(())
    }

    fn shut_off_supply(&mut self) -> Result<(), TherapyError> {
        self.shut_off = true;
        Ok(())
    }

    fn dump_muscles(&mut self) -> Result<(), TherapyError> {
        self.dumped = true;
        Ok(())
    }

    fn advance(&mut self, _dt: f64) -> Result<(), TherapyError> {
        self.read_inputs()
    }

    fn sensors(&self) -> Sensors {
        self.sensors
    }

    fn realtime(&self) -> bool {
        true
    }
}
