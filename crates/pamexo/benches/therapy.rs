//! `cargo bench --bench therapy`: the supervisor + schedule step of a 1 kHz loop (goal: p99.9
//! under 10 % of the period; the step's model predictions grow with the period, so the share
//! is what stays constant) and planning one request (goal: under 2 s on 2 cores).
//!
//! The step is timed on the sensor samples of a real supervised session (repetitions of the top
//! plan for the example request on the passive profile), each step individually; the plant
//! integration is outside the timed region (on hardware it is the real world).

use pamexo_model::{ValveState, MAX_MUSCLES};
use pamexo_sim::schedule::Switch;
use pamexo_sim::Schedule;
use pamexo_therapy::planner::{plan, scenario_text, Request, Settings, EXAMPLE_REQUEST};
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use pamexo_therapy::supervisor::{Supervisor, SupervisorConfig};
use pamexo_therapy::Profile;
use std::time::Instant;

fn main() {
    let quick = std::env::var_os("PAMEXO_BENCH_QUICK").is_some();
    let profile = Profile::load("passive").unwrap();
    let request = Request::parse(EXAMPLE_REQUEST, "request").unwrap();

    // planning
    let mut times = Vec::new();
    for _ in 0..if quick { 2 } else { 7 } {
        let t0 = Instant::now();
        let _ = plan(&profile, &request, 5).unwrap();
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    println!("planning one request (passive, 5 degrees of flexion): median {:.1} ms, max {:.1} ms (goal < 2000 ms)", times[times.len() / 2] * 1e3, times[times.len() - 1] * 1e3);

    // supervisor + schedule step
    let settings = Settings::Mode1 {
        p_init: 6e5,
        actuation: 0.3,
        hold: 1.0,
    };
    let text = scenario_text(&profile, request.direction, &settings).unwrap();
    let model = pamexo_scenario::parse(&text, "bench")
        .unwrap()
        .simulation
        .model;
    let atm = model.environment().atmosphere;
    let safety = pamexo_scenario::parse(&text, "bench").unwrap().safety;
    let mut plant = SimulatedPlant::new(
        model.clone(),
        model.state(&[0.0, 0.0], &[atm; MAX_MUSCLES]),
        1e-4,
        vec![],
        safety,
    );
    let mut sup =
        Supervisor::new(model.clone(), profile.clone(), SupervisorConfig::default()).unwrap();
    let (ag, an) = request.direction.muscles();
    let (ia, ib) = (
        model.muscle_index(ag).unwrap(),
        model.muscle_index(an).unwrap(),
    );
    // repetitions of the top plan (mode 1, 6 bar, t_a 0.3 s), each a 2 s pre-charge of the pair
    // to P_init, the mode-1 schedule and a 0.5 s rest, as a session runs them
    let mode1 = Schedule::mode1(&[ib], 0.3, 1.0).unwrap();
    let mut pre = [ValveState::Block; MAX_MUSCLES];
    pre[ia] = ValveState::Charge;
    pre[ib] = ValveState::Charge;
    let cycle = 2.0 + mode1.last_switch_time() + 0.5;
    let mut switches = Vec::new();
    for r in 0..10 {
        let t0 = r as f64 * cycle;
        switches.push(Switch {
            time: t0,
            states: pre,
        });
        switches.extend(mode1.switches().iter().map(|s| Switch {
            time: s.time + t0 + 2.0,
            states: s.states,
        }));
    }
    let schedule = Schedule::new(switches).unwrap();
    let n = model.muscle_count();
    let steps = if quick { 5_000 } else { 20_000 };
    let mut samples = Vec::with_capacity(steps);
    let mut path_steps = Vec::with_capacity(steps);
    for k in 0..steps {
        let before = sup.stopping_work().0;
        let s = plant.sensors();
        let t0 = Instant::now();
        let cmd: [ValveState; MAX_MUSCLES] = *schedule.states_at(k as f64 * 1e-3);
        let applied = sup.step(&s, &cmd[..n]).valves;
        let dt = t0.elapsed();
        samples.push(dt.as_secs_f64());
        path_steps.push((sup.stopping_work().0 - before) as f64);
        plant.apply(&applied[..n]).unwrap();
        plant.advance(1e-3).unwrap();
    }
    assert!(
        sup.tripped().is_none(),
        "the benchmark session must not trip: {:?}",
        sup.tripped()
    );
    let mean_path = path_steps.iter().sum::<f64>() / steps as f64;
    path_steps.sort_by(f64::total_cmp);
    println!(
        "stopping check: model steps per period mean {mean_path:.1}, p50 {}, p99 {}, max {}",
        path_steps[steps / 2],
        path_steps[steps * 99 / 100],
        path_steps[steps - 1]
    );
    samples.sort_by(f64::total_cmp);
    let q = |p: f64| samples[((samples.len() as f64 - 1.0) * p) as usize] * 1e6;
    println!(
        "supervisor + schedule step over {steps} periods: p50 {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.2} µs (goal p99.9 < 100 µs, 10 % of the 1 ms period)",
        q(0.5),
        q(0.99),
        q(0.999),
        samples[samples.len() - 1] * 1e6
    );
    // outside reference in the same run: the 1 ms budget of a 1 kHz loop
    println!(
        "share of the 1 ms period used at p99.9: {:.2} %",
        q(0.999) / 1e3 * 100.0
    );
}
