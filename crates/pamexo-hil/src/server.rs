//! The device simulator: a [`SimulatedPlant`] behind a real Modbus/TCP server that serves the
//! register map of a [`Device`] file.
//!
//! The plant runs on the wall clock from the session's first period (the first watchdog
//! write; it rests before): before every request, and every millisecond from a tick thread, it
//! is integrated up to the present with the valves as last written (a terminal's
//! outputs hold between writes, so this is exact for the commands it got). Every request and
//! every tick is a new sample: the sample counter advances. The terminal's own watchdog is armed by the
//! first watchdog write; when no write arrives for the device file's timeout it switches every
//! output off by itself, as a terminal does: the closed-centre valves block, the shut-off valve
//! closes and vents the supply line, and the normally open dump valves vent every muscle. Every change of the supply coil, and the watchdog's action, is logged
//! with its plant time ([`DeviceSim::events`]).
//!
//! Options add what a real link does: Gaussian noise on the pressures, a fixed latency before
//! each answer, answers dropped at random, and scheduled link faults ([`LinkFaultKind`]).

use crate::device::Device;
use pamexo_model::{ValveState, MAX_MUSCLES};
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::future::Future;
use std::net::{SocketAddr, TcpStream as StdStream};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio_modbus::server::tcp::Server;
use tokio_modbus::{ExceptionCode, Request, Response};

/// A link fault the simulator injects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkFaultKind {
    /// Every connection closes and new ones are refused.
    ConnectionLost,
    /// The terminal stops answering (requests are neither answered nor acted on).
    Timeout,
    /// The input modules stop sampling: the counter and the values freeze, answers go on.
    Stale,
    /// Reads of the input block are answered with an exception (server device failure).
    RegisterError,
}

impl LinkFaultKind {
    /// Parses a name (`connection_lost`, `timeout`, `stale`, `register_error`).
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "connection_lost" => LinkFaultKind::ConnectionLost,
            "timeout" => LinkFaultKind::Timeout,
            "stale" => LinkFaultKind::Stale,
            "register_error" => LinkFaultKind::RegisterError,
            _ => return None,
        })
    }

    /// snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            LinkFaultKind::ConnectionLost => "connection_lost",
            LinkFaultKind::Timeout => "timeout",
            LinkFaultKind::Stale => "stale",
            LinkFaultKind::RegisterError => "register_error",
        }
    }
}

/// A link fault and when it starts: seconds after the first watchdog write (the session's
/// start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFault {
    /// Start, s after the first watchdog write.
    pub at: f64,
    /// What.
    pub kind: LinkFaultKind,
}

impl LinkFault {
    /// Parses `kind@seconds`, as on the command line.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (k, t) = s
            .split_once('@')
            .ok_or_else(|| format!("--fault {s:?}: expected KIND@SECONDS, like timeout@1.5"))?;
        let kind = LinkFaultKind::parse(k).ok_or_else(|| {
            format!("--fault {s:?}: kind {k:?} must be connection_lost, timeout, stale or register_error")
        })?;
        let at: f64 = t
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| format!("--fault {s:?}: time {t:?} must be a number of seconds ≥ 0"))?;
        Ok(LinkFault { at, kind })
    }
}

/// What the simulator adds to the plant.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Standard deviation of the pressure readings' noise, Pa.
    pub pressure_noise: f64,
    /// Delay before each answer, s.
    pub latency: f64,
    /// Probability that a request goes unanswered.
    pub drop_rate: f64,
    /// Seed of the noise and the drops.
    pub seed: u64,
    /// Scheduled link faults.
    pub faults: Vec<LinkFault>,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            pressure_noise: 0.0,
            latency: 0.0,
            drop_rate: 0.0,
            seed: 1,
            faults: Vec::new(),
        }
    }
}

/// Something the simulated terminal did, at plant time `time` s.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceEvent {
    /// Plant time, s.
    pub time: f64,
    /// Seconds after the first watchdog write, if there was one.
    pub session_time: Option<f64>,
    /// What, in words (`supply shut off by the host`, `watchdog: safe state`, a link fault).
    pub what: String,
}

struct State {
    device: Device,
    plant: SimulatedPlant,
    coils: Vec<bool>,
    holding: std::collections::BTreeMap<u16, u16>,
    watchdog_last: Option<Instant>,
    armed_at: Option<Instant>,
    /// The terminal's own clock runs from power-up, free of the session: the sample times it
    /// reports (`time_register`) are on it.
    powered: Instant,
    /// The terminal's clock at the latest sample, s.
    sampled_at: f64,
    tripped: bool,
    seq: u16,
    frozen: Option<Vec<u16>>,
    active: Vec<bool>,
    events: Vec<DeviceEvent>,
    rng: ChaCha8Rng,
    options: SimOptions,
    supply_open: bool,
    /// The longest the tick thread overslept its 1 ms, s: how long the machine held the
    /// terminal up (the watchdog and the faults wait for the tick).
    max_stall: f64,
}

impl State {
    /// The plant's clock starts with the session: at the first watchdog write (the host's first
    /// period). Until then the plant rests, so its own scheduled faults (`--protocol`) fall at
    /// the session times the protocol gives.
    fn plant_time(&self) -> f64 {
        self.armed_at.map_or(0.0, |a| a.elapsed().as_secs_f64())
    }

    fn log(&mut self, what: String) {
        let time = self.plant_time();
        let session_time = self.armed_at.map(|a| a.elapsed().as_secs_f64());
        self.events.push(DeviceEvent {
            time,
            session_time,
            what,
        });
    }

    /// Integrates the plant to the present and checks the watchdog; a new sample.
    fn catch_up(&mut self) -> Result<(), String> {
        // one instant for the plant's state and the sample's time stamp: the thread may be
        // held up between the two
        let wall = Instant::now();
        let now = self
            .armed_at
            .map_or(0.0, |a| wall.duration_since(a).as_secs_f64());
        let t = self.plant.sensors().time;
        if now > t + 1e-6 {
            self.plant.advance(now - t).map_err(|e| e.to_string())?;
        }
        // the input modules sample continuously, also while the plant rests before the session
        if self.frozen.is_none() {
            self.seq = self.seq.wrapping_add(1);
            self.sampled_at = wall.duration_since(self.powered).as_secs_f64();
        }
        self.check_faults();
        if let (Some(last), false) = (self.watchdog_last, self.tripped) {
            if last.elapsed().as_secs_f64() > self.device.watchdog_timeout {
                self.safe_state()?;
                self.tripped = true;
                self.log(format!(
                    "watchdog: no write for {:.1} ms: every output off (valves blocked, supply shut off and vented, dump valves open: every muscle vents)",
                    self.device.watchdog_timeout * 1e3
                ));
            }
        }
        Ok(())
    }

    /// The terminal's fail-safe state: every output off, as on a watchdog timeout or a loss
    /// of power (closed-centre valves blocked, the shut-off valve closed and venting, the
    /// normally open dump valves open).
    fn safe_state(&mut self) -> Result<(), String> {
        self.coils.iter_mut().for_each(|c| *c = false);
        self.apply_coils("its own watchdog")
    }

    fn check_faults(&mut self) {
        let Some(armed) = self.armed_at else { return };
        let since = armed.elapsed().as_secs_f64();
        for j in 0..self.options.faults.len() {
            let f = self.options.faults[j];
            if !self.active[j] && since >= f.at {
                self.active[j] = true;
                if f.kind == LinkFaultKind::Stale {
                    self.frozen = Some(self.inputs_now());
                }
                self.log(format!("link fault injected: {}", f.kind.name()));
            }
        }
    }

    fn fault_active(&self, kind: LinkFaultKind) -> bool {
        self.options
            .faults
            .iter()
            .zip(&self.active)
            .any(|(f, a)| *a && f.kind == kind)
    }

    /// The input block as the terminal would answer now.
    fn inputs_now(&mut self) -> Vec<u16> {
        // the noise first: it needs the generator mutably, the rest only reads
        let mut noise = [0.0; MAX_MUSCLES];
        for x in noise.iter_mut().take(self.device.pressure.len()) {
            *x = self.noise();
        }
        let d = &self.device;
        let (lo, n) = d.input_block();
        let mut w = vec![0u16; n as usize];
        let s = self.plant.sensors();
        let atm = self.plant.model().environment().atmosphere;
        let mut put = |r: u16, v: u16| w[(r - lo) as usize] = v;
        put(d.sequence_register, self.seq);
        if let Some(r) = d.time_register {
            let us = (self.sampled_at * 1e6).round() as u64 as u32;
            put(r, (us >> 16) as u16);
            put(r + 1, us as u16);
        }
        for (i, a) in d.pressure.iter().enumerate() {
            put(a.register, a.encode(s.pressure[i] - atm + noise[i]));
        }
        put(d.supply.register, d.supply.encode(s.supply - atm));
        let mut long = |r: u16, v: i64| {
            let v = v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32 as u32;
            w[(r - lo) as usize] = (v >> 16) as u16;
            w[(r + 1 - lo) as usize] = v as u16;
        };
        for (k, e) in d.encoders.iter().enumerate() {
            let counts = (s.angle[k] / e.rad_per_count()).round() as i64 + e.zero_counts;
            long(e.register, counts);
            if let Some(r) = e.rate_register {
                long(r, (s.rate[k] / e.rad_per_count()).round() as i64);
            }
        }
        w
    }

    fn noise(&mut self) -> f64 {
        let sd = self.options.pressure_noise;
        if sd <= 0.0 {
            return 0.0;
        }
        // Box-Muller
        let u1: f64 = self.rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = self.rng.gen();
        sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// The valves and safety valves as the coils command them; `by` names who set the coils
    /// (the host, or the terminal's own watchdog) for the log.
    fn apply_coils(&mut self, by: &str) -> Result<(), String> {
        if self.tripped {
            return Ok(());
        }
        let (lo, _) = self.device.coil_block();
        let coil = |a: u16| self.coils[(a - lo) as usize];
        let mut valves = [ValveState::Block; MAX_MUSCLES];
        for (i, &(charge, exhaust)) in self.device.valves.iter().enumerate() {
            valves[i] = match (coil(charge), coil(exhaust)) {
                (true, false) => ValveState::Charge,
                (false, true) => ValveState::Exhaust,
                // both solenoids: a 5/3 valve keeps its centre (closed) position
                _ => ValveState::Block,
            };
        }
        let open = coil(self.device.shutoff_coil);
        // the dump valves are normally open: energised, they stay closed
        let dump = !coil(self.device.dump_coil);
        let n = self.plant.model().muscle_count();
        self.plant.apply(&valves[..n]).map_err(|e| e.to_string())?;
        if self.supply_open && !open {
            self.plant.shut_off_supply().map_err(|e| e.to_string())?;
            self.log(format!("supply shut off by {by}"));
        }
        self.supply_open &= open;
        if dump {
            self.plant.dump_muscles().map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn handle(&mut self, req: Request<'static>) -> Result<Option<Response>, ExceptionCode> {
        self.catch_up()
            .map_err(|_| ExceptionCode::ServerDeviceFailure)?;
        if self.fault_active(LinkFaultKind::Timeout) {
            return Ok(None);
        }
        if self.options.drop_rate > 0.0 && self.rng.gen::<f64>() < self.options.drop_rate {
            return Ok(None);
        }
        match req {
            Request::ReadInputRegisters(addr, cnt) => {
                if self.fault_active(LinkFaultKind::RegisterError) {
                    return Err(ExceptionCode::ServerDeviceFailure);
                }
                let (lo, n) = self.device.input_block();
                if addr < lo || addr + cnt > lo + n {
                    return Err(ExceptionCode::IllegalDataAddress);
                }
                let block = match &self.frozen {
                    Some(f) => f.clone(),
                    None => self.inputs_now(),
                };
                let from = (addr - lo) as usize;
                Ok(Some(Response::ReadInputRegisters(
                    block[from..from + cnt as usize].to_vec(),
                )))
            }
            Request::WriteMultipleCoils(addr, coils) => {
                let (lo, n) = self.device.coil_block();
                if addr < lo || addr as usize + coils.len() > (lo + n) as usize {
                    return Err(ExceptionCode::IllegalDataAddress);
                }
                let from = (addr - lo) as usize;
                self.coils[from..from + coils.len()].copy_from_slice(&coils);
                self.apply_coils("the host")
                    .map_err(|_| ExceptionCode::ServerDeviceFailure)?;
                Ok(Some(Response::WriteMultipleCoils(addr, coils.len() as u16)))
            }
            Request::WriteSingleRegister(addr, value) => {
                if addr == self.device.watchdog_register {
                    let now = Instant::now();
                    self.watchdog_last = Some(now);
                    if self.armed_at.is_none() {
                        self.armed_at = Some(now);
                        self.log("watchdog armed (first write)".into());
                    }
                } else if self.device.regulator.map(|r| r.0) == Some(addr) {
                    let (_, bpc) = self.device.regulator.expect("checked");
                    let atm = self.plant.model().environment().atmosphere;
                    self.plant
                        .set_supply(atm + f64::from(value) * bpc * 1e5)
                        .map_err(|_| ExceptionCode::IllegalDataValue)?;
                } else {
                    return Err(ExceptionCode::IllegalDataAddress);
                }
                self.holding.insert(addr, value);
                Ok(Some(Response::WriteSingleRegister(addr, value)))
            }
            Request::ReadHoldingRegisters(addr, cnt) => Ok(Some(Response::ReadHoldingRegisters(
                (addr..addr.saturating_add(cnt))
                    .map(|a| self.holding.get(&a).copied().unwrap_or(0))
                    .collect(),
            ))),
            _ => Err(ExceptionCode::IllegalFunction),
        }
    }
}

#[derive(Clone)]
struct Service {
    state: Arc<Mutex<State>>,
}

impl tokio_modbus::server::Service for Service {
    type Request = Request<'static>;
    type Response = Option<Response>;
    type Exception = ExceptionCode;
    type Future = Pin<Box<dyn Future<Output = Result<Option<Response>, ExceptionCode>> + Send>>;

    fn call(&self, req: Self::Request) -> Self::Future {
        let (answer, latency) = {
            let mut s = self.state.lock().expect("device state");
            (s.handle(req), s.options.latency)
        };
        Box::pin(async move {
            if latency > 0.0 {
                // tokio's timers count whole milliseconds (0.1 ms would wait 1-2 ms); the
                // thread's sleep keeps a sub-millisecond latency what it says
                let wait = Duration::from_secs_f64(latency);
                let _ = tokio::task::spawn_blocking(move || std::thread::sleep(wait)).await;
            }
            answer
        })
    }
}

/// A running device simulator.
pub struct DeviceSim {
    address: SocketAddr,
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl std::fmt::Debug for DeviceSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DeviceSim")
            .field("address", &self.address)
            .finish()
    }
}

impl DeviceSim {
    /// Starts serving `plant` with the register map of `device` on `listen` (port 0: any free
    /// port; [`DeviceSim::address`] tells which).
    pub fn start(
        device: Device,
        plant: SimulatedPlant,
        listen: SocketAddr,
        options: SimOptions,
    ) -> std::io::Result<DeviceSim> {
        let (_, n) = device.coil_block();
        let std_listener = std::net::TcpListener::bind(listen)?;
        std_listener.set_nonblocking(true)?;
        let address = std_listener.local_addr()?;
        let state = Arc::new(Mutex::new(State {
            active: vec![false; options.faults.len()],
            rng: ChaCha8Rng::seed_from_u64(options.seed),
            device,
            plant,
            coils: vec![false; n as usize],
            holding: Default::default(),
            watchdog_last: None,
            armed_at: None,
            powered: Instant::now(),
            sampled_at: 0.0,
            tripped: false,
            seq: 0,
            frozen: None,
            events: Vec::new(),
            options,
            supply_open: true,
            max_stall: 0.0,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let streams: Arc<Mutex<Vec<StdStream>>> = Arc::default();
        let tick = {
            let (state, stop, streams) = (state.clone(), stop.clone(), streams.clone());
            std::thread::spawn(move || tick(&state, &stop, &streams))
        };
        let serve = {
            let (state, stop) = (state.clone(), stop.clone());
            std::thread::spawn(move || serve(std_listener, state, stop, streams))
        };
        Ok(DeviceSim {
            address,
            state,
            stop,
            threads: vec![tick, serve],
        })
    }

    /// Where it listens.
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// What the terminal did so far.
    pub fn events(&self) -> Vec<DeviceEvent> {
        self.state.lock().expect("device state").events.clone()
    }

    /// Seconds after the first watchdog write at which the supply was first shut off (by the
    /// host or by the watchdog), if it was.
    pub fn safe_since_session_start(&self) -> Option<f64> {
        self.events()
            .iter()
            .find(|e| e.what.starts_with("supply shut off") || e.what.starts_with("watchdog:"))
            .and_then(|e| e.session_time)
    }

    /// Seconds after the first watchdog write at which link fault `kind` began, if it did.
    pub fn fault_since_session_start(&self, kind: LinkFaultKind) -> Option<f64> {
        let what = format!("link fault injected: {}", kind.name());
        self.events()
            .iter()
            .find(|e| e.what == what)
            .and_then(|e| e.session_time)
    }

    /// The longest the simulator's 1 ms tick was held up so far, s (a stall of the machine).
    pub fn max_stall(&self) -> f64 {
        self.state.lock().expect("device state").max_stall
    }

    /// Stops serving; returns the events.
    pub fn stop(mut self) -> Vec<DeviceEvent> {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        self.events()
    }
}

impl Drop for DeviceSim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Every millisecond: integrate to the present, check the watchdog and the scheduled faults;
/// a lost connection closes every socket.
fn tick(state: &Mutex<State>, stop: &AtomicBool, streams: &Mutex<Vec<StdStream>>) {
    let mut last = Instant::now();
    while !stop.load(Ordering::SeqCst) {
        {
            let mut s = state.lock().expect("device state");
            let late = last.elapsed().as_secs_f64() - 1e-3;
            s.max_stall = s.max_stall.max(late);
            if let Err(e) = s.catch_up() {
                s.log(format!("plant failed: {e}"));
            }
            if s.fault_active(LinkFaultKind::ConnectionLost) {
                for c in streams.lock().expect("streams").drain(..) {
                    let _ = c.shutdown(std::net::Shutdown::Both);
                }
            }
        }
        last = Instant::now();
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn serve(
    listener: std::net::TcpListener,
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    streams: Arc<Mutex<Vec<StdStream>>>,
) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("tokio runtime");
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::from_std(listener).expect("listener");
        let server = Server::new(listener);
        let on_connected = |stream: tokio::net::TcpStream, _addr: SocketAddr| {
            let state = state.clone();
            let streams = streams.clone();
            async move {
                let lost = state
                    .lock()
                    .expect("device state")
                    .fault_active(LinkFaultKind::ConnectionLost);
                if lost {
                    return Ok(None);
                }
                let _ = stream.set_nodelay(true);
                let std = stream.into_std()?;
                streams.lock().expect("streams").push(std.try_clone()?);
                let stream = tokio::net::TcpStream::from_std(std)?;
                Ok(Some((Service { state }, stream)))
            }
        };
        let stopped = async move {
            while !stop.load(Ordering::SeqCst) {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        };
        let _ = server.serve_until(&on_connected, |_e| {}, stopped).await;
    });
}
