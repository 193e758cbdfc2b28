//! `pamexo session --device` and `pamexo device-sim`: the session over Modbus/TCP, and the
//! simulated plant behind a Modbus/TCP server.

use crate::Failure;
use pamexo_hil::device::parse_address;
use pamexo_hil::{Device, DeviceSim, LinkFault, ModbusPlant, SimOptions};
use pamexo_therapy::plant::SimulatedPlant;
use pamexo_therapy::session::{self, Protocol};
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Arguments of `pamexo device-sim`.
#[derive(Debug, clap::Args)]
pub struct DeviceSimArgs {
    /// The plant: a scenario file or preset (at rest, muscles at atmosphere). Ignored with
    /// --protocol.
    #[arg(default_value = "wrist-paper")]
    pub scenario: String,
    /// Simulate the plant a protocol's session would (its patient's wrist, and its faults):
    /// what `pamexo session PROTOCOL --device` expects to meet.
    #[arg(long)]
    pub protocol: Option<String>,
    /// The register map to serve: a device file, or `example`.
    #[arg(long, default_value = "example")]
    pub device: String,
    /// Where to listen, HOST:PORT (port 0: any free port, printed).
    #[arg(long, default_value = "127.0.0.1:5020")]
    pub listen: String,
    /// Standard deviation of the noise on the pressure readings, bar.
    #[arg(long, default_value_t = 0.0)]
    pub noise_bar: f64,
    /// Delay before every answer, ms.
    #[arg(long, default_value_t = 0.0)]
    pub latency_ms: f64,
    /// Share of requests left unanswered, in [0, 1).
    #[arg(long, default_value_t = 0.0)]
    pub drop_rate: f64,
    /// A link fault, KIND@SECONDS after the session's first period (connection_lost, timeout,
    /// stale, register_error); repeatable.
    #[arg(long)]
    pub fault: Vec<String>,
    /// Seed of the noise and the drops.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
}

fn address(arg: &str, what: &str) -> Result<SocketAddr, Failure> {
    parse_address(arg).map_err(|m| Failure::input(format!("{what} {m}")))
}

/// A session's device: its file checked against the protocol's plant, at `--address` when
/// given, with the plant's nominal model.
pub struct SessionDevice {
    device: Device,
    model: pamexo_model::Model,
    safety: pamexo_scenario::SafetyValves,
}

/// The device file of a session, checked against the protocol's plant, with `--address`.
pub fn load_device(
    protocol: &Protocol,
    arg: &str,
    addr: Option<&str>,
) -> Result<SessionDevice, Failure> {
    let scenario = session::plant_scenario(protocol).map_err(Failure::run)?;
    let model = scenario.simulation.model;
    let mut device = Device::load_for(arg, &model).map_err(Failure::input)?;
    if let Some(a) = addr {
        device.address = address(a, "--address")?;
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
) -> Result<(), Failure> {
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
    Err(Failure::input(format!(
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
/// answers or answers garbage leaves an earlier session's folder as it was.
pub fn connect(
    protocol: &Protocol,
    d: SessionDevice,
) -> Result<(ModbusPlant, pamexo_therapy::supervisor::Supervisor), Failure> {
    if !protocol.faults.is_empty() {
        crate::console::note!(
            "note: the protocol's {} fault(s) are not injected on a device (a simulated plant's faults; `pamexo device-sim --protocol` injects them)",
            protocol.faults.len()
        );
    }
    let config = pamexo_hil::supervisor_config(protocol.period, &d.device).with_safety(&d.safety);
    crate::console::note!(
        "connecting to {} at {} ...",
        d.device.name,
        d.device.address
    );
    let plant = ModbusPlant::connect(
        d.device,
        d.model.clone(),
        config.pressure_range,
        config.angle_range,
    )
    .map_err(Failure::run)?;
    let sup =
        pamexo_therapy::supervisor::Supervisor::new(d.model, protocol.profile.clone(), config)
            .map_err(Failure::run)?;
    Ok((plant, sup))
}

fn options(args: &DeviceSimArgs) -> Result<SimOptions, Failure> {
    let finite = |v: f64, lo: f64, hi: f64, what: &str| {
        if v.is_finite() && v >= lo && v < hi {
            Ok(v)
        } else {
            Err(Failure::input(format!(
                "{what} = {v}: must lie in [{lo}, {hi})"
            )))
        }
    };
    Ok(SimOptions {
        pressure_noise: finite(args.noise_bar, 0.0, 10.0, "--noise-bar")? * 1e5,
        latency: finite(args.latency_ms, 0.0, 10_000.0, "--latency-ms")? * 1e-3,
        drop_rate: finite(args.drop_rate, 0.0, 1.0, "--drop-rate")?,
        seed: args.seed,
        faults: args
            .fault
            .iter()
            .map(|f| LinkFault::parse(f).map_err(Failure::input))
            .collect::<Result<_, _>>()?,
    })
}

/// Runs `pamexo device-sim` until its duration ends or a signal arrives; the terminal's events
/// are printed on stderr as they happen.
pub fn device_sim(args: &DeviceSimArgs) -> Result<(), Failure> {
    let options = options(args)?;
    let listen = address(&args.listen, "--listen")?;
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(Failure::input(format!(
                "--duration = {d}: must be a positive number of seconds"
            )));
        }
    }
    let plant = match &args.protocol {
        Some(p) => {
            let protocol = Protocol::load(p).map_err(Failure::input)?;
            let scenario = session::plant_scenario(&protocol).map_err(Failure::run)?;
            SimulatedPlant::at_rest(&scenario, protocol.faults.clone())
        }
        None => {
            let (scenario, _) = pamexo_scenario::load(&args.scenario).map_err(Failure::input)?;
            SimulatedPlant::at_rest(&scenario, vec![])
        }
    };
    let device = Device::load_for(&args.device, pamexo_therapy::plant::Plant::model(&plant))
        .map_err(Failure::input)?;
    let stop = crate::cleanup::stop_flag()?;
    let name = device.name.clone();
    let sim = DeviceSim::start(device, plant, listen, options)
        .map_err(|e| Failure::run(format!("--listen {listen}: cannot listen: {e}")))?;
    crate::console::note!("{name}: simulated, listening on {}", sim.address());
    let started = Instant::now();
    let mut printed = 0;
    loop {
        let events = sim.events();
        for e in &events[printed..] {
            crate::console::note!("{:.4} s: {}", e.time, e.what);
        }
        printed = events.len();
        let done = args
            .duration
            .is_some_and(|d| started.elapsed().as_secs_f64() >= d);
        if done || stop.load(Ordering::SeqCst) != 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let events = sim.stop();
    for e in &events[printed..] {
        crate::console::note!("{:.4} s: {}", e.time, e.what);
    }
    Ok(())
}
