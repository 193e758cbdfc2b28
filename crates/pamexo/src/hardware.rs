//! `pamexo session --device` and `pamexo device-sim`: the session over Modbus/TCP, and the
//! simulated plant behind a Modbus/TCP server.

use crate::Failure;
use pamexo_hil::device::parse_address;
use pamexo_hil::{Device, DeviceSim, LinkFault, SimOptions};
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

/// A failure to attach a session's device, as the program's exit.
pub fn attach_failure(e: pamexo_hil::attach::AttachError) -> Failure {
    match e {
        pamexo_hil::attach::AttachError::Input(m) => Failure::input(m),
        pamexo_hil::attach::AttachError::Run(m) => Failure::run(m),
    }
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
