//! The supervisor's pressure prediction when the valves switch later than the sample (a
//! terminal over a loaded link): with the switch's interval reported ([`Sensors::switched`])
//! the model still matches the plant; without it the late switch reads as a valve fault.

use pamexo_model::ValveState;
use pamexo_therapy::plant::{Plant, Sensors, SimulatedPlant};
use pamexo_therapy::supervisor::{Event, Supervisor, SupervisorConfig};
use pamexo_therapy::Profile;

const PERIOD: f64 = 4e-3;

/// Both fe muscles charge, hold and exhaust together (no net torque), in turns of 24 ms.
fn command(k: usize) -> [ValveState; 4] {
    let v = match (k / 6) % 3 {
        0 => ValveState::Charge,
        1 => ValveState::Block,
        _ => ValveState::Exhaust,
    };
    [v, v, ValveState::Block, ValveState::Block]
}

/// Runs 60 periods in which every command takes effect `delay` s after its sample; the plant
/// reports the switch within `reported` (from, to; s after the sample) when given.
fn run(delay: f64, reported: Option<(f64, f64)>) -> Option<Event> {
    let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
    let mut plant = SimulatedPlant::at_rest(&scenario, vec![]);
    let profile = Profile::load("passive").unwrap();
    let config = SupervisorConfig::for_period(PERIOD);
    let mut sup = Supervisor::new(plant.model().clone(), profile, config).unwrap();
    let mut switched = None;
    for k in 0..60 {
        let s = Sensors {
            switched,
            ..plant.sensors()
        };
        let out = sup.step(&s, &command(k));
        plant.advance(delay).unwrap();
        plant.apply(&out.valves[..4]).unwrap();
        plant.advance(PERIOD - delay).unwrap();
        switched = reported.map(|(a, b)| (s.time + a, s.time + b));
        if let Some(t) = sup.tripped() {
            return Some(t.clone());
        }
    }
    None
}

#[test]
fn a_late_switch_reported_by_the_plant_is_no_fault() {
    let late = run(3e-3, Some((2.95e-3, 3.05e-3)));
    assert!(late.is_none(), "{late:?}");
}

#[test]
fn a_late_switch_reported_only_within_a_wide_interval_is_no_fault() {
    // the switch is known only to lie somewhere in the period, 1.8 ms off the interval's middle:
    // the allowance for the unknown moment covers it
    let wide = run(3.8e-3, Some((0.0, PERIOD)));
    assert!(wide.is_none(), "{wide:?}");
}

#[test]
fn an_unreported_late_switch_reads_as_a_valve_fault() {
    let t = run(3e-3, None).expect("the model switches 3 ms early and departs from the plant");
    assert_eq!(t.kind.name(), "pressure_mismatch", "{}", t.cause);
}

#[test]
fn a_switch_at_the_sample_passes_unreported() {
    let on_time = run(0.0, None);
    assert!(on_time.is_none(), "{on_time:?}");
}
