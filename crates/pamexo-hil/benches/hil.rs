//! `cargo bench -p pamexo-hil --bench hil`: the hardware loop on loopback.
//!
//! 1. The round trip of one control period over Modbus/TCP against the device simulator: the
//!    coil write, the watchdog write and the input read (what `ModbusPlant::apply` and
//!    `advance` send every period), against the outside baseline of three bare TCP round trips
//!    of the same sizes to an echo server on the same loopback (the floor any Modbus stack
//!    sits on). Interleaved rounds; per round p50 and p99.9; medians and spread of the rounds.
//! 2. The jitter of a 1 kHz loop: the wake-up lateness of [`Scheduler`] (sleep, then spin the
//!    last 200 µs) against the outside baseline of a plain `thread::sleep` to each deadline
//!    (what sessions did before), interleaved.
//!
//! Both run twice: with the threads placed by the kernel, and with the process pinned to one
//! CPU. On a virtual machine a wake-up across vCPUs costs tens of µs (an inter-processor
//! interrupt through the hypervisor), and every Modbus request wakes the simulator's thread
//! and then the client's; pinned, the two sides take turns on one CPU as a host and its
//! terminal do on their own processors.
//!
//! The machine is shared: the absolute figures are this run's, the ratios are what to quote.
//! `PAMEXO_BENCH_QUICK=1` runs fewer periods.

use pamexo_hil::{Device, DeviceSim, ModbusPlant, SimOptions};
use pamexo_model::ValveState;
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use pamexo_therapy::realtime::{quantile, Scheduler};
use pamexo_therapy::supervisor::SupervisorConfig;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

fn device() -> (DeviceSim, ModbusPlant) {
    let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
    let plant = SimulatedPlant::at_rest(&scenario, vec![]);
    let m = plant.model().clone();
    let mut dev = Device::load_for("example", &m).unwrap();
    // the bench pauses between rounds: a long watchdog keeps the terminal out of its safe state
    dev.watchdog_timeout = 10.0;
    let sim = DeviceSim::start(
        dev.clone(),
        plant,
        "127.0.0.1:0".parse().unwrap(),
        SimOptions::default(),
    )
    .unwrap();
    dev.address = sim.address();
    let c = SupervisorConfig::default();
    let client = ModbusPlant::connect(dev, m, c.pressure_range, c.angle_range).unwrap();
    (sim, client)
}

/// An echo server: answers every request of `n` bytes with `reply` bytes.
fn echo() -> TcpStream {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    std::thread::spawn(move || {
        let (mut s, _) = l.accept().unwrap();
        s.set_nodelay(true).unwrap();
        let mut buf = [0u8; 512];
        loop {
            // request: 1 byte length of the reply, then padding to 12 bytes
            if s.read_exact(&mut buf[..12]).is_err() {
                return;
            }
            let n = buf[0] as usize;
            if s.write_all(&buf[..n]).is_err() {
                return;
            }
        }
    });
    let s = TcpStream::connect(addr).unwrap();
    s.set_nodelay(true).unwrap();
    s
}

/// One period's three bare round trips, sized like the Modbus frames (coil write 12 B answer,
/// register write 12 B, input read 9 + 2·16 B).
fn bare_period(s: &mut TcpStream) {
    let mut buf = [0u8; 64];
    for reply in [12u8, 12, 41] {
        let mut req = [0u8; 12];
        req[0] = reply;
        s.write_all(&req).unwrap();
        s.read_exact(&mut buf[..reply as usize]).unwrap();
    }
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (quantile(&v, 0.5), quantile(&v, 0.999), *v.last().unwrap())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn spread(v: &[f64]) -> String {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(0.0, f64::max);
    format!("{:.1}-{:.1}", lo * 1e6, hi * 1e6)
}

fn round_trips(rounds: usize, periods: usize) {
    let (sim, mut plant) = device();
    let mut bare = echo();
    let valves = [ValveState::Block; 4];
    let (mut ours50, mut ours999, mut base50, mut base999) = (vec![], vec![], vec![], vec![]);
    for r in 0..rounds {
        let mut a = Vec::with_capacity(periods);
        let mut b = Vec::with_capacity(periods);
        // interleaved: one Modbus period, one bare period, alternating which goes first
        for i in 0..periods {
            let modbus = |v: &mut Vec<f64>, p: &mut ModbusPlant| {
                let t = Instant::now();
                p.apply(&valves).unwrap();
                p.advance(1e-3).unwrap();
                v.push(t.elapsed().as_secs_f64());
            };
            let tcp = |v: &mut Vec<f64>, s: &mut TcpStream| {
                let t = Instant::now();
                bare_period(s);
                v.push(t.elapsed().as_secs_f64());
            };
            if (i + r) % 2 == 0 {
                modbus(&mut a, &mut plant);
                tcp(&mut b, &mut bare);
            } else {
                tcp(&mut b, &mut bare);
                modbus(&mut a, &mut plant);
            }
        }
        let (a50, a999, amax) = stats(a);
        let (b50, b999, bmax) = stats(b);
        println!(
            "round {r}: Modbus period p50 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs | bare TCP p50 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
            a50 * 1e6, a999 * 1e6, amax * 1e6, b50 * 1e6, b999 * 1e6, bmax * 1e6
        );
        ours50.push(a50);
        ours999.push(a999);
        base50.push(b50);
        base999.push(b999);
    }
    let (m50, m999) = (median(ours50.clone()), median(ours999.clone()));
    println!(
        "\nround trip of one control period over loopback Modbus/TCP ({rounds} rounds of {periods}):\n  p50 median {:.1} µs (rounds {}), p99.9 median {:.1} µs (rounds {})\n  bare TCP, same frames: p50 median {:.1} µs (rounds {}), p99.9 median {:.1} µs (rounds {})\n  ratio Modbus / bare: p50 {:.2}, p99.9 {:.2}\n  goal p99.9 < 1 ms: {}",
        m50 * 1e6,
        spread(&ours50),
        m999 * 1e6,
        spread(&ours999),
        median(base50.clone()) * 1e6,
        spread(&base50),
        median(base999.clone()) * 1e6,
        spread(&base999),
        m50 / median(base50),
        m999 / median(base999),
        if m999 < 1e-3 { "met" } else { "NOT met" }
    );
    drop(plant);
    sim.stop();
}

/// Lateness of a plain sleep to each 1 ms deadline.
fn sleep_loop(periods: usize) -> Vec<f64> {
    let start = Instant::now();
    let period = Duration::from_millis(1);
    let mut late = Vec::with_capacity(periods);
    for k in 1..=periods as u32 {
        let deadline = start + period * k;
        if let Some(w) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
        late.push((Instant::now() - deadline).as_secs_f64());
    }
    late
}

fn scheduler_loop(periods: usize) -> Vec<f64> {
    let mut s = Scheduler::new(1e-3);
    (0..periods).map(|_| s.wait()).collect()
}

fn jitter(rounds: usize, periods: usize) {
    let (mut ours, mut base) = (vec![], vec![]);
    for r in 0..rounds {
        let (a, b) = if r % 2 == 0 {
            let a = scheduler_loop(periods);
            (a, sleep_loop(periods))
        } else {
            let b = sleep_loop(periods);
            (scheduler_loop(periods), b)
        };
        let q = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            [
                quantile(&v, 0.5),
                quantile(&v, 0.99),
                quantile(&v, 0.999),
                *v.last().unwrap(),
            ]
        };
        let (qa, qb) = (q(a), q(b));
        println!(
            "round {r}: Scheduler lateness p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} µs | thread::sleep p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} µs",
            qa[0] * 1e6, qa[1] * 1e6, qa[2] * 1e6, qa[3] * 1e6, qb[0] * 1e6, qb[1] * 1e6, qb[2] * 1e6, qb[3] * 1e6
        );
        ours.push(qa);
        base.push(qb);
    }
    let col = |v: &[[f64; 4]], i: usize| v.iter().map(|x| x[i]).collect::<Vec<_>>();
    println!("\nwake-up lateness of a 1 kHz loop ({rounds} rounds of {periods} periods), medians of the rounds (spread):");
    for (i, name) in ["p50", "p99", "p99.9", "max"].iter().enumerate() {
        let (a, b) = (col(&ours, i), col(&base, i));
        println!(
            "  {name:<6} Scheduler {:.1} µs ({}), thread::sleep {:.1} µs ({}), ratio sleep / Scheduler {:.1}",
            median(a.clone()) * 1e6,
            spread(&a),
            median(b.clone()) * 1e6,
            spread(&b),
            median(b) / median(a).max(1e-9)
        );
    }
}

/// Pins this thread, and every thread it starts later, to CPU 0.
fn pin_to_one_cpu() -> bool {
    // SAFETY: a zeroed cpu_set_t with one bit set, passed by pointer with its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(0, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let (rounds, periods) = if quick { (3, 1000) } else { (7, 5000) };
    let jitter_periods = if quick { 1000 } else { 3000 };
    println!("== threads placed by the kernel");
    round_trips(rounds, periods);
    println!();
    jitter(rounds, jitter_periods);
    println!();
    if pin_to_one_cpu() {
        println!("== the process pinned to CPU 0");
        round_trips(rounds, periods);
        println!();
        jitter(rounds, jitter_periods);
    } else {
        println!(
            "== pinning to CPU 0 refused: {}",
            std::io::Error::last_os_error()
        );
    }
}
