//! The session over Modbus/TCP against the device simulator on loopback: the same results as on
//! the simulated plant, and every link fault ending in the safe state within its bound.

use pamexo_hil::{Device, DeviceSim, LinkFault, LinkFaultKind, ModbusPlant, SimOptions};
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use pamexo_therapy::record::MemoryRecorder;
use pamexo_therapy::session::{self, Protocol, SessionLog};
use pamexo_therapy::supervisor::SupervisorConfig;
use std::sync::atomic::AtomicUsize;
use std::sync::{Mutex, MutexGuard};

/// The tests run one at a time: each is a real-time loop, and on two cores several at once
/// would measure the machine's load (stale data at 3 ms) rather than the link.
fn one_at_a_time() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A short protocol: one mode-1 flexion, paced in real time.
const PROTOCOL: &str = r#"
[session]
profile = "passive"
period_ms = 1.0
pacing = "realtime"
precharge_s = 0.6
settle_s = 0.3

[[exercise]]
name = "flexion"
mode1 = { direction = "flexion", p_init_bar_abs = 6.0, actuation_time_s = 0.4, hold_time_s = 0.2 }
"#;

/// The short protocol, then the PD controller tracking a 10-degree flexion.
const WITH_TRACKING: &str = r#"
[[exercise]]
name = "tracking"
track = { direction = "flexion", p_init_bar_abs = 6.0, amplitude_deg = 10.0, duration_s = 1.0, hold_s = 0.5, bandwidth_rad_s = 30.0 }
"#;

fn protocol() -> Protocol {
    Protocol::parse(PROTOCOL, "test protocol", None).unwrap()
}

/// Starts the simulator for the protocol's plant on a free loopback port; returns it and the
/// device description pointing at it: the example device with its link bounds widened for a
/// loaded loopback (response timeout 25 ms, watchdog 100 ms). On two shared cores a 5 ms stall
/// is common, and it is not what these tests test: every bound they check is read from the
/// device, and the example's own 5 ms are for a real terminal beside a real-time host.
fn device_sim(protocol: &Protocol, options: SimOptions) -> (DeviceSim, Device) {
    let scenario = session::plant_scenario(protocol).unwrap();
    let plant = SimulatedPlant::at_rest(&scenario, vec![]);
    let mut device = Device::load_for("example", plant.model()).unwrap();
    device.response_timeout = 0.025;
    device.watchdog_timeout = 0.1;
    let sim = DeviceSim::start(
        device.clone(),
        plant,
        "127.0.0.1:0".parse().unwrap(),
        options,
    )
    .unwrap();
    device.address = sim.address();
    (sim, device)
}

fn run_on_device(protocol: &Protocol, device: Device) -> SessionLog {
    let scenario = session::plant_scenario(protocol).unwrap();
    let model = scenario.simulation.model.clone();
    let cfg = SupervisorConfig::default();
    let config = pamexo_hil::supervisor_config(protocol.period, &device);
    let mut plant =
        ModbusPlant::connect(device, model.clone(), cfg.pressure_range, cfg.angle_range).unwrap();
    let mut sup =
        pamexo_therapy::supervisor::Supervisor::new(model, protocol.profile.clone(), config)
            .unwrap();
    let mut rec = MemoryRecorder::default();
    session::run_on(
        protocol,
        &mut plant,
        &mut sup,
        &mut rec,
        &AtomicUsize::new(0),
    )
    .unwrap()
}

#[test]
fn the_session_over_the_wire_matches_the_simulated_plant() {
    let _one = one_at_a_time();
    let p = Protocol::parse(&format!("{PROTOCOL}{WITH_TRACKING}"), "test protocol", None).unwrap();
    let mut fast = p.clone();
    fast.pacing = session::Pacing::Fast;
    let sim = session::run(&fast, &mut MemoryRecorder::default(), &AtomicUsize::new(0)).unwrap();
    assert!(sim.completed, "{}", sim.verdict());
    // a shared machine can stall this process for tens of ms; the supervisor then rightly
    // stops on stale data or a late answer. Up to five tries, each stop reported.
    let Some(wire) = clean_wire_run(&p) else {
        // every try completed or stopped on a stall, but each missed more than a tenth of its
        // deadlines: no run's timing was the loop's, so none is a comparison. On a quiet
        // machine (the full tier: PAMEXO_REQUIRE_REALTIME=1) this is a failure.
        let required = std::env::var("PAMEXO_REQUIRE_REALTIME").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "no run over the wire kept 90% of its deadlines in five tries"
        );
        eprintln!(
            "NOT COMPARED: this machine stalled every run over the wire (more than 10% of the \
             deadlines missed in each of five tries); set PAMEXO_REQUIRE_REALTIME=1 to fail"
        );
        return;
    };
    let timing = wire.timing.expect("a device session is paced by the clock");
    eprintln!("wire timing: {timing:?}");
    // the same motion: range and peaks within what the latency of one period (1 ms of a move
    // at most ~50 deg/s) and the 20-bit encoders and 16-bit pressure inputs allow
    let (a, b) = (sim.peaks, wire.peaks);
    for k in 0..2 {
        let d0 = (a.range[k].0 - b.range[k].0).to_degrees().abs();
        let d1 = (a.range[k].1 - b.range[k].1).to_degrees().abs();
        assert!(
            d0 < 0.3 && d1 < 0.3,
            "range of DOF {k}: {:?} vs {:?}",
            a.range[k],
            b.range[k]
        );
    }
    assert!(
        (a.pressure - b.pressure).abs() < 0.05e5,
        "{} vs {}",
        a.pressure,
        b.pressure
    );
    assert!(
        (a.torque - b.torque).abs() < 0.05 * a.torque.max(0.1),
        "{} vs {}",
        a.torque,
        b.torque
    );
    assert!(
        a.range[0].0 < -9f64.to_radians(),
        "the wrist flexes: {:?}",
        a.range[0]
    );
    // the controller over the wire tracks as well as beside the simulated plant
    let (ta, tb) = (sim.tracking[1].unwrap(), wire.tracking[1].unwrap());
    eprintln!(
        "tracking rms: simulated {:.3} deg, over the wire {:.3} deg",
        ta.rms().to_degrees(),
        tb.rms().to_degrees()
    );
    assert!(
        (ta.rms() - tb.rms()).abs().to_degrees() < 0.1,
        "{ta:?} vs {tb:?}"
    );
}

/// Runs the protocol over the wire up to five times; returns the first run that completed
/// and kept at least 90% of its deadlines. A run stopped by anything but a stall of this
/// machine (data too old, an answer later than the response timeout) fails the test.
fn clean_wire_run(p: &Protocol) -> Option<SessionLog> {
    for attempt in 1..=5 {
        let (dev, device) = device_sim(p, SimOptions::default());
        let log = run_on_device(p, device);
        let events = dev.stop();
        // a run that missed most of its deadlines completed on a stalled machine: its timing
        // is not the loop's, so it is no comparison (measured: 3,695 of 4,000 missed, the
        // peak pressure 0.13 bar off)
        let stalled = log
            .timing
            .is_some_and(|t| t.missed as f64 > 0.1 * t.periods as f64);
        if log.completed && !stalled {
            return Some(log);
        }
        if log.completed {
            eprintln!(
                "attempt {attempt} completed on a stalled machine, retried: {:?}",
                log.timing
            );
        } else {
            eprintln!(
                "attempt {attempt} stopped: {}\ntrip: {:?}\ntiming: {:?}\ndevice: {events:?}",
                log.verdict(),
                log.trip(),
                log.timing
            );
            let stall = log
                .trip()
                .is_some_and(|t| matches!(t.kind.name(), "sensor_stale" | "communication"));
            assert!(stall, "only a stall may stop it: {}", log.verdict());
        }
        pause_after_a_stall();
    }
    None
}

/// Lets a burst of the machine's load pass before the next try.
fn pause_after_a_stall() {
    std::thread::sleep(std::time::Duration::from_secs(2));
}

/// Runs the protocol with one link fault at 0.8 s (during the pre-charge); returns the log, the
/// fault's start and when the terminal was safe, both in s after the session's start. A run
/// that a stall of this shared machine stopped before the fault (stale data or a late answer) is
/// retried, up to five times, and reported.
fn with_fault(kind: LinkFaultKind) -> (SessionLog, f64, f64, Device, f64) {
    let _one = one_at_a_time();
    let p = protocol();
    for attempt in 1..=5 {
        let options = SimOptions {
            faults: vec![LinkFault { at: 0.8, kind }],
            ..SimOptions::default()
        };
        let (dev, device) = device_sim(&p, options);
        let log = run_on_device(&p, device.clone());
        std::thread::sleep(std::time::Duration::from_secs_f64(
            device.watchdog_timeout + 0.05,
        ));
        let fault = dev.fault_since_session_start(kind);
        let safe = dev.safe_since_session_start();
        let device_stall = dev.max_stall();
        let events = dev.stop();
        match (fault, safe) {
            (Some(fault), Some(safe)) if safe >= fault => {
                eprintln!(
                    "{kind:?}: fault at {fault:.4} s, safe at {safe:.4} s; stalls: host {:.4} s, terminal {device_stall:.4} s; {}",
                    stall(&log),
                    log.verdict()
                );
                return (log, fault, safe, device, device_stall);
            }
            _ => {
                eprintln!(
                    "attempt {attempt}: stopped before the fault: {}\n{events:?}",
                    log.verdict()
                );
                // a period later than a period may also trip the pressure comparison
                let late = stall(&log) > p.period;
                let stall = log.trip().is_some_and(|t| match t.kind.name() {
                    "sensor_stale" | "communication" => true,
                    "pressure_mismatch" => late,
                    _ => false,
                });
                assert!(
                    stall,
                    "only a stall may stop it before the fault: {}",
                    log.verdict()
                );
                pause_after_a_stall();
            }
        }
    }
    panic!("five runs were stopped by stalls before the fault");
}

/// The longest the run's own loop was held up past a deadline (a stall of this shared
/// machine, measured by the scheduler): a period stretched by a stall is still one period.
fn stall(log: &SessionLog) -> f64 {
    log.timing.map_or(0.0, |t| t.max)
}

/// Asserts that the terminal was safe within `bound` (+ 1 ms of the terminal's tick, + the
/// longest stall the run measured, on the host's loop or the terminal's tick) after the fault.
fn assert_safe_within(run: &(SessionLog, f64, f64, Device, f64), bound: f64) {
    let (log, fault, safe, _, device_stall) = run;
    let measured = stall(log).max(*device_stall);
    let allowed = bound + 1e-3 + measured;
    assert!(
        safe - fault <= allowed,
        "safe {:.4} s after the fault: more than the bound {bound} s + 1 ms + the stall {measured:.4} s",
        safe - fault
    );
}

fn assert_tripped(log: &SessionLog, kind: &str) {
    let trip = log.trip().expect("the supervisor tripped");
    assert_eq!(trip.kind.name(), kind, "{}", log.verdict());
    assert!(!log.completed);
}

#[test]
fn stale_data_ends_in_the_safe_state_within_the_age_limit_and_a_period() {
    let run = with_fault(LinkFaultKind::Stale);
    assert_tripped(&run.0, "sensor_stale");
    // the age limit, the period in which it is seen, and the one that carries the command
    let age = pamexo_hil::supervisor_config(protocol().period, &run.3).max_sensor_age;
    assert_safe_within(&run, age + 2e-3);
}

#[test]
fn a_register_error_ends_in_the_safe_state_within_a_period() {
    let run = with_fault(LinkFaultKind::RegisterError);
    assert_tripped(&run.0, "communication");
    assert!(
        run.0.link_lost.as_deref().unwrap().contains("exception"),
        "{:?}",
        run.0.link_lost
    );
    // the period in which the read fails, and the coil write that follows at once
    assert_safe_within(&run, 2e-3);
}

#[test]
fn a_response_timeout_ends_in_the_safe_state_by_the_watchdog() {
    let run = with_fault(LinkFaultKind::Timeout);
    assert_tripped(&run.0, "communication");
    let watchdog = run.3.watchdog_timeout;
    assert_safe_within(&run, watchdog + 1e-3);
}

#[test]
fn a_lost_connection_ends_in_the_safe_state_by_the_watchdog() {
    let run = with_fault(LinkFaultKind::ConnectionLost);
    assert_tripped(&run.0, "communication");
    let watchdog = run.3.watchdog_timeout;
    assert_safe_within(&run, watchdog + 1e-3);
}

#[test]
fn a_device_that_does_not_answer_is_refused_before_any_valve_moves() {
    let _one = one_at_a_time();
    let p = protocol();
    let scenario = session::plant_scenario(&p).unwrap();
    let model = scenario.simulation.model.clone();
    let plant = SimulatedPlant::at_rest(&scenario, vec![]);
    let mut device = Device::load_for("example", plant.model()).unwrap();
    // nothing listens on this port
    let free = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap();
    device.address = free;
    let cfg = SupervisorConfig::default();
    let e = ModbusPlant::connect(
        device.clone(),
        model.clone(),
        cfg.pressure_range,
        cfg.angle_range,
    )
    .unwrap_err();
    assert!(e.to_string().contains("cannot connect"), "{e}");
    // a terminal that answers but never samples
    let options = SimOptions {
        faults: vec![],
        ..SimOptions::default()
    };
    let (dev, mut device) = device_sim(&p, options);
    device.pressure[0].raw_min = 7000; // atmosphere (6400) now reads as a wire break
    let e = ModbusPlant::connect(device, model, cfg.pressure_range, cfg.angle_range).unwrap_err();
    assert!(
        e.to_string().contains("refused before any valve moved"),
        "{e}"
    );
    assert!(e.to_string().contains("invalid"), "{e}");
    let events = dev.stop();
    assert!(
        !events.iter().any(|e| e.what.contains("watchdog armed")),
        "no output was written: {events:?}"
    );
}

/// Runs the short protocol against a simulator with `options` (one at a time).
fn with_options(options: SimOptions) -> SessionLog {
    let _one = one_at_a_time();
    let p = protocol();
    let (dev, device) = device_sim(&p, options);
    let log = run_on_device(&p, device);
    dev.stop();
    log
}

#[test]
fn latency_below_the_period_leaves_the_session_intact() {
    let _one = one_at_a_time();
    let p = protocol();
    // each of the three requests waits 0.1 ms: the period still fits in 1 ms, and the
    // pressure comparison takes the valves' switch from each write's answer. The link's bounds
    // are widened (a stall of this shared machine is not what this tests); a run a stall
    // stopped is reported and retried, and one must complete
    for attempt in 1..=5 {
        let options = SimOptions {
            latency: 0.1e-3,
            ..SimOptions::default()
        };
        let (dev, device) = device_sim(&p, options);
        let log = run_on_device(&p, device);
        dev.stop();
        assert!(log.unexcused().next().is_none(), "{}", log.verdict());
        if log.completed {
            return;
        }
        eprintln!("attempt {attempt}: {}; {:?}", log.verdict(), log.trip());
        let stall = log
            .trip()
            .is_some_and(|t| matches!(t.kind.name(), "sensor_stale" | "communication"));
        assert!(stall, "only a stall may stop it: {}", log.verdict());
        pause_after_a_stall();
    }
    panic!("five runs with 0.1 ms of latency were stopped by stalls");
}

#[test]
fn dropped_answers_are_timeouts_that_refuse_the_device_or_trip_the_session() {
    let _one = one_at_a_time();
    let p = protocol();
    for seed in 1..=4 {
        let (dev, device) = device_sim(
            &p,
            SimOptions {
                drop_rate: 0.05,
                seed,
                ..SimOptions::default()
            },
        );
        let scenario = session::plant_scenario(&p).unwrap();
        let model = scenario.simulation.model.clone();
        let cfg = SupervisorConfig::default();
        match ModbusPlant::connect(device, model.clone(), cfg.pressure_range, cfg.angle_range) {
            // a drop among the checks: refused before any valve moved
            Err(e) => assert!(e.to_string().contains("response timeout"), "{e}"),
            Ok(mut plant) => {
                let mut sup = session::supervisor(&p, &scenario).unwrap();
                let mut rec = MemoryRecorder::default();
                let log = session::run_on(&p, &mut plant, &mut sup, &mut rec, &AtomicUsize::new(0))
                    .unwrap();
                let t = log.trip().expect("a dropped answer trips");
                assert_eq!(t.kind.name(), "communication", "{}", log.verdict());
                assert!(t.cause.contains("response timeout"), "{}", t.cause);
                // one request in 20 is dropped, three go out every period
                assert!(t.time < 0.2, "{}", t.time);
            }
        }
        dev.stop();
    }
}

#[test]
fn noise_above_the_residual_threshold_trips_the_supervisor() {
    // 0.05 bar = 5000 Pa of noise against a 1000 Pa pressure residual threshold
    let log = with_options(SimOptions {
        pressure_noise: 0.05e5,
        ..SimOptions::default()
    });
    let t = log.trip().expect("noise this large trips");
    assert_eq!(t.kind.name(), "pressure_mismatch", "{}", log.verdict());
    // and a small noise (1 mbar) does not
    let log = with_options(SimOptions {
        pressure_noise: 0.001e5,
        ..SimOptions::default()
    });
    assert!(
        log.completed || log.trip().is_some_and(|t| t.kind.name() == "sensor_stale"),
        "{}",
        log.verdict()
    );
}

#[test]
fn a_stepper_over_the_wire_is_paced_by_the_clock() {
    use pamexo_model::ValveState::{Block, Charge, Exhaust};
    let _one = one_at_a_time();
    let p = protocol();
    let (dev, device) = device_sim(&p, SimOptions::default());
    let scenario = session::plant_scenario(&p).unwrap();
    let model = scenario.simulation.model.clone();
    let cfg = SupervisorConfig::default();
    let plant =
        ModbusPlant::connect(device, model.clone(), cfg.pressure_range, cfg.angle_range).unwrap();
    let sup = session::supervisor(&p, &scenario).unwrap();
    let mut stepper = pamexo_therapy::stepper::Stepper::new(Box::new(plant), sup, &p.profile);
    let started = std::time::Instant::now();
    // charge the flexor from atmosphere, vent the extensor
    let out = stepper.step(&[Exhaust, Charge, Block, Block], 0.3).unwrap();
    let wall = started.elapsed().as_secs_f64();
    dev.stop();
    let timing = stepper.timing().expect("paced by the clock");
    assert_eq!(timing.periods, 300);
    assert!(wall >= 0.299, "300 periods took {wall} s of wall time");
    assert!(
        out.events.is_empty() || out.events[0].kind.name() == "sensor_stale",
        "{:?}",
        out.events
    );
    if out.events.is_empty() {
        // the flexor filled (measured over the wire) and started to pull the wrist into flexion
        assert!(out.sensors.pressure[1] > 2e5, "{:?}", out.sensors.pressure);
        assert!(out.sensors.angle[0] < 0.0, "{:?}", out.sensors.angle);
    }
}
