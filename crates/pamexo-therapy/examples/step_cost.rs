//! What one 1 ms environment step of the simulated, supervised wrist costs, part by part, on
//! one core: one right-hand side of the model, the plant's own 1 ms (RK4 steps of 0.1 ms) with
//! every valve blocked, and the whole supervised step (`Stepper::step`, as `pamexo.gym` takes
//! it). Best of 7 rounds of 2,000 steps each, so the figures are a floor for this machine.
//!
//!     cargo run --release -p pamexo-therapy --example step_cost
//!
//! The bounds it prints: two cores that scaled perfectly could not take more supervised steps
//! per second than 2 / (one supervised step), nor more unsupervised ones than 2 / (the plant's
//! own 1 ms).

use pamexo_model::ValveState;
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use pamexo_therapy::stepper::Stepper;
use std::hint::black_box;
use std::time::Instant;

fn best_of(rounds: usize, n: usize, mut f: impl FnMut()) -> f64 {
    (0..rounds)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..n {
                f();
            }
            t.elapsed().as_secs_f64() / n as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let scenario = pamexo_scenario::load("wrist-paper").expect("preset").0;
    let model = scenario.simulation.model.clone();
    let n_m = model.muscle_count();
    let blocked = vec![ValveState::Block; n_m];
    let y = scenario.simulation.initial_state[..model.state_len()].to_vec();
    let mut dy = vec![0.0; y.len()];
    let rhs = best_of(7, 200_000, || {
        model.rhs(black_box(&blocked), black_box(&y), &mut dy);
        black_box(&dy);
    });
    // the plant as `Stepper::simulated` builds it: the scenario's initial state, 0.1 ms steps
    let mut y0 = [0.0; pamexo_model::MAX_STATE];
    y0[..y.len()].copy_from_slice(&y);
    let mut plant = SimulatedPlant::new(model.clone(), y0, 1e-4, Vec::new(), scenario.safety);
    plant.apply(&blocked).expect("valves");
    let plant_ms = best_of(7, 2_000, || plant.advance(1e-3).expect("advance"));
    let profile = pamexo_therapy::Profile::load("passive").expect("profile");
    let mut stepper = Stepper::simulated(&scenario, profile, 1e-3).expect("stepper");
    let supervised = best_of(7, 2_000, || {
        black_box(stepper.step(&blocked, 1e-3).expect("step"));
    });
    println!(
        "one right-hand side of the wrist-paper model: {:.3} µs",
        rhs * 1e6
    );
    println!(
        "the plant's own 1 ms (ten RK4 steps of 0.1 ms, forty right-hand sides): {:.2} µs ({:.0} right-hand sides' worth)",
        plant_ms * 1e6,
        plant_ms / rhs
    );
    println!(
        "one supervised 1 ms step (plant + supervisor): {:.2} µs ({:.0} right-hand sides' worth)",
        supervised * 1e6,
        supervised / rhs
    );
    println!(
        "bound on 2 cores: at most {:.0} supervised steps/s ({:.0} with a supervisor that cost nothing)",
        2.0 / supervised,
        2.0 / plant_ms
    );
}
