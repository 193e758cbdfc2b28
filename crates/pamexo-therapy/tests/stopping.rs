//! The stopping check: its coarse path against a fine one, and its cost in model steps.

use pamexo_model::ValveState;
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use pamexo_therapy::supervisor::{Reaction, Supervisor, SupervisorConfig};
use pamexo_therapy::Profile;

fn setup(profile: &str) -> (SimulatedPlant, Supervisor) {
    let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
    let plant = SimulatedPlant::at_rest(&scenario, vec![]);
    let profile = Profile::load(profile).unwrap();
    let sup = Supervisor::new(
        plant.model().clone(),
        profile,
        SupervisorConfig::for_period(1e-3),
    )
    .unwrap();
    (plant, sup)
}

#[test]
fn work_per_period() {
    let (mut plant, mut sup) = setup("passive");
    let mut cmd = [ValveState::Block; 4];
    let t0 = std::time::Instant::now();
    for i in 0..3000 {
        if i == 0 {
            cmd = [
                ValveState::Charge,
                ValveState::Charge,
                ValveState::Block,
                ValveState::Block,
            ];
        }
        if i == 1000 {
            cmd = [
                ValveState::Exhaust,
                ValveState::Block,
                ValveState::Block,
                ValveState::Block,
            ];
        }
        if i == 1500 {
            cmd = [ValveState::Block; 4];
        }
        let s = plant.sensors();
        let out = sup.step(&s, &cmd);
        plant.apply(&out.valves[..4]).unwrap();
        plant.advance(1e-3).unwrap();
        if i % 100 == 0 {
            eprintln!(
                "{i}: {:?} {:?} {:?}",
                sup.stopping_work(),
                s.angle,
                sup.tripped().map(|t| t.cause.clone())
            );
        }
    }
    eprintln!("{:?} in {:?}", sup.stopping_work(), t0.elapsed());
    let _ = Reaction::Hold;
}

#[test]
fn accuracy_of_steps() {
    let (mut plant, sup0) = setup("passive");
    // drive the wrist: charge the pair, then vent one muscle for 80 ms (moving)
    let mut cmd = [
        ValveState::Charge,
        ValveState::Charge,
        ValveState::Block,
        ValveState::Block,
    ];
    for i in 0..1080 {
        if i == 1000 {
            cmd = [
                ValveState::Exhaust,
                ValveState::Block,
                ValveState::Block,
                ValveState::Block,
            ];
        }
        plant.apply(&cmd).unwrap();
        plant.advance(1e-3).unwrap();
    }
    let s = plant.sensors();
    let m = plant.model().clone();
    let mut y = [0.0; pamexo_model::MAX_STATE];
    let st = m.state(&s.angle, &s.pressure);
    y[..st.len()].copy_from_slice(&st);
    for k in 0..m.dofs() {
        y[m.rate_index(k)] = s.rate[k];
    }
    for r in [Reaction::Hold, Reaction::Vent] {
        for step in [1e-4, 1e-3, 2e-3, 4e-3, 5e-3] {
            let cfg = SupervisorConfig {
                stop_step: step,
                stop_horizon: 0.4,
                ..SupervisorConfig::for_period(1e-3)
            };
            let sup = Supervisor::new(m.clone(), Profile::load("passive").unwrap(), cfg).unwrap();
            let (path, f) = sup.stopping_path(r, &y);
            let max_w = path
                .iter()
                .map(|(_, y)| y[m.rate_index(0)].abs())
                .fold(0.0f64, f64::max)
                .to_degrees();
            let max_a = path
                .iter()
                .map(|(_, y)| y[m.angle_index(0)].abs())
                .fold(0.0f64, f64::max)
                .to_degrees();
            let end = path.last().unwrap();
            eprintln!("{r:?} step {step}: steps {} max w {max_w:.4} max a {max_a:.4} end t {:.3} a {:.4} {f:?}", path.len(), end.0, end.1[m.angle_index(0)].to_degrees());
        }
    }
    let _ = sup0;
}

#[test]
fn eval_cost() {
    let (plant, _) = setup("passive");
    let m = plant.model().clone();
    let atm = m.environment().atmosphere;
    let y = m.state(&[0.01, 0.0], &[6e5, 3e5, atm, atm]);
    let mut dy = vec![0.0; y.len()];
    let valves = [ValveState::Exhaust; 4];
    let t0 = std::time::Instant::now();
    for _ in 0..100_000 {
        m.rhs(&valves, std::hint::black_box(&y), &mut dy);
    }
    eprintln!("rhs exhaust {:?}", t0.elapsed() / 100_000);
    let valves = [ValveState::Block; 4];
    let t0 = std::time::Instant::now();
    for _ in 0..100_000 {
        m.rhs(&valves, std::hint::black_box(&y), &mut dy);
    }
    eprintln!("rhs block {:?}", t0.elapsed() / 100_000);
    let t0 = std::time::Instant::now();
    for _ in 0..100_000 {
        std::hint::black_box(m.observe(&valves, std::hint::black_box(&y)));
    }
    eprintln!("observe {:?}", t0.elapsed() / 100_000);
}

#[test]
fn passive_tension_table() {
    let (plant, _) = setup("passive");
    let m = plant.model().clone();
    let atm = m.environment().atmosphere;
    let valves = [ValveState::Exhaust; 4];
    for k in 0..2 {
        for sign in [-1.0, 1.0] {
            let mut out = vec![];
            for i in 0..=900 {
                let a = sign * (i as f64 * 0.1f64).to_radians();
                let mut ang = [0.0, 0.0];
                ang[k] = a;
                let y = m.state(&ang, &[atm; 4]);
                let o = m.observe(&valves, &y);
                out.push((a.to_degrees(), o.torque[k]));
            }
            for lim in [0.5, 1.0, 2.0, 3.0, 4.0] {
                let first = out.iter().find(|(_, t)| t.abs() > lim).map(|x| x.0);
                eprintln!("dof {k} sign {sign} limit {lim}: {first:?}");
            }
        }
    }
}
