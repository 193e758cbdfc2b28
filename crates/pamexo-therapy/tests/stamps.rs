//! The supervisor against each sensor value's stamp: an invalid value or one older than
//! `max_sensor_age` goes to the safe state; a stale supply reading is not judged as a fault of
//! the shut-off valve.

use pamexo_model::ValveState;
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use pamexo_therapy::supervisor::{Supervisor, SupervisorConfig};
use pamexo_therapy::Profile;

fn setup() -> (SimulatedPlant, Supervisor) {
    let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
    let plant = SimulatedPlant::at_rest(&scenario, vec![]);
    let profile = Profile::load("passive").unwrap();
    let sup = Supervisor::new(
        plant.model().clone(),
        profile,
        SupervisorConfig::for_period(1e-3),
    )
    .unwrap();
    (plant, sup)
}

const BLOCK: [ValveState; 4] = [ValveState::Block; 4];

#[test]
fn fresh_valid_values_pass() {
    let (mut plant, mut sup) = setup();
    for _ in 0..50 {
        let s = plant.sensors();
        let out = sup.step(&s, &BLOCK);
        plant.apply(&out.valves[..4]).unwrap();
        plant.advance(1e-3).unwrap();
    }
    assert!(sup.tripped().is_none(), "{:?}", sup.tripped());
}

#[test]
fn an_invalid_pressure_trips_at_once() {
    let (plant, mut sup) = setup();
    let mut s = plant.sensors();
    s.stamps.pressure[2].valid = false;
    let out = sup.step(&s, &BLOCK);
    let t = sup.tripped().expect("tripped");
    assert_eq!(t.kind.name(), "sensor_invalid");
    assert!(t.cause.contains("ru_uln"), "{}", t.cause);
    assert!(out.shut_off);
}

#[test]
fn a_value_older_than_the_limit_trips_and_one_just_within_does_not() {
    let (plant, mut sup) = setup();
    let mut s = plant.sensors();
    s.time += 2.9e-3; // the angle was sampled 2.9 ms ago: within 3 ms
    for p in &mut s.stamps.pressure {
        p.time = s.time;
    }
    s.stamps.supply.time = s.time;
    sup.step(&s, &BLOCK);
    assert!(sup.tripped().is_none(), "{:?}", sup.tripped());
    let mut s2 = s;
    s2.time += 0.2e-3; // now 3.1 ms
    for p in &mut s2.stamps.pressure {
        p.time = s2.time;
    }
    s2.stamps.supply.time = s2.time;
    s2.angle_seq[0] += 1;
    s2.angle_seq[1] += 1;
    sup.step(&s2, &BLOCK);
    let t = sup.tripped().expect("tripped");
    assert_eq!(t.kind.name(), "sensor_stale", "{}", t.cause);
    assert!(t.cause.contains("3.1 ms old"), "{}", t.cause);
}

#[test]
fn a_stale_supply_reading_is_not_taken_for_a_failed_shut_off() {
    let (plant, mut sup) = setup();
    let s0 = plant.sensors();
    let mut s = s0;
    // every value frozen at t = 0, read on for 100 ms: the shut-off's 50 ms check must not
    // judge the frozen supply line
    for k in 1..=100 {
        s.time = s0.time + k as f64 * 1e-3;
        sup.step(&s, &BLOCK);
    }
    let kinds: Vec<&str> = sup.events.iter().map(|e| e.kind.name()).collect();
    assert_eq!(kinds.first(), Some(&"sensor_stale"), "{kinds:?}");
    assert!(!kinds.contains(&"supply"), "{kinds:?}");
}
