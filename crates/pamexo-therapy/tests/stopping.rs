//! The stopping check's path: its coarse steps against a 0.1 ms run of the same reaction, and
//! its sensitivity to the start (what lets a nearby start reuse a passed path); the
//! containment ranges of the spasm envelope quoted in docs/therapy.md.

use pamexo_model::{Model, ValveState, MAX_STATE};
use pamexo_therapy::envelope;
use pamexo_therapy::plant::{Plant, SimulatedPlant};
use pamexo_therapy::supervisor::{Reaction, Supervisor, SupervisorConfig, SAME_START, SLACK};
use pamexo_therapy::Profile;
use rand::{Rng, SeedableRng};

fn plant() -> SimulatedPlant {
    let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
    SimulatedPlant::at_rest(&scenario, vec![])
}

fn supervisor(model: &Model, config: SupervisorConfig) -> Supervisor {
    Supervisor::new(model.clone(), Profile::load("passive").unwrap(), config).unwrap()
}

/// The plant's state after `periods` ms of `cmd`, from the pair charged to 6 bar.
fn state_after(cmd: [ValveState; 4], periods: usize) -> (Model, [f64; MAX_STATE]) {
    let mut plant = plant();
    let charge = [
        ValveState::Charge,
        ValveState::Charge,
        ValveState::Block,
        ValveState::Block,
    ];
    for i in 0..1000 + periods {
        plant.apply(if i < 1000 { &charge } else { &cmd }).unwrap();
        plant.advance(1e-3).unwrap();
    }
    let s = plant.sensors();
    let m = plant.model().clone();
    let mut y = [0.0; MAX_STATE];
    let st = m.state(&s.angle, &s.pressure);
    y[..st.len()].copy_from_slice(&st);
    for k in 0..m.dofs() {
        y[m.rate_index(k)] = s.rate[k];
    }
    (m, y)
}

const MOVING: [ValveState; 4] = [
    ValveState::Exhaust,
    ValveState::Block,
    ValveState::Block,
    ValveState::Block,
];

fn peaks(m: &Model, path: &[(f64, [f64; MAX_STATE])]) -> (f64, f64) {
    let a = path
        .iter()
        .map(|(_, y)| y[m.angle_index(0)].abs())
        .fold(0.0f64, f64::max);
    let w = path
        .iter()
        .map(|(_, y)| y[m.rate_index(0)].abs())
        .fold(0.0f64, f64::max);
    (a, w)
}

#[test]
fn stopping_path_agrees_with_a_fine_step() {
    for at in [40, 80, 200] {
        let (m, y) = state_after(MOVING, at);
        for r in [Reaction::Hold, Reaction::Vent] {
            let coarse = supervisor(&m, SupervisorConfig::for_period(1e-3))
                .stopping_path(r, &y)
                .0;
            let fine_cfg = SupervisorConfig {
                stop_step: 1e-4,
                ..SupervisorConfig::for_period(1e-3)
            };
            let fine = supervisor(&m, fine_cfg).stopping_path(r, &y).0;
            let (ac, wc) = peaks(&m, &coarse);
            let (af, wf) = peaks(&m, &fine);
            eprintln!(
                "{at} ms into the move, {r:?}: largest angle {:.4} vs {:.4} deg, speed {:.3} vs {:.3} deg/s, {} vs {} steps",
                ac.to_degrees(),
                af.to_degrees(),
                wc.to_degrees(),
                wf.to_degrees(),
                coarse.len(),
                fine.len()
            );
            // the coarse path decides the staged vent's valves once a step, the supervisor once a
            // period: within 2 % and 0.02 degrees
            assert!((ac - af).abs() <= 0.02 * af + 3.5e-4, "angle {ac} vs {af}");
            assert!((wc - wf).abs() <= 0.01 * wf + 1e-3, "speed {wc} vs {wf}");
        }
    }
}

#[test]
fn a_start_within_the_reuse_tolerance_moves_the_path_by_less_than_half_the_slack() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut worst = [0.0f64; 3];
    let exhaust = [ValveState::Exhaust; 4];
    for at in [0, 20, 60, 120, 300, 600] {
        let (m, y) = state_after(MOVING, at);
        let sup = supervisor(&m, SupervisorConfig::for_period(1e-3));
        for r in [Reaction::Hold, Reaction::Vent] {
            let base = sup.stopping_path(r, &y).0;
            for _ in 0..6 {
                let mut z = y;
                for k in 0..m.dofs() {
                    z[m.angle_index(k)] += SAME_START[0] * rng.gen_range(-1.0..=1.0);
                    z[m.rate_index(k)] += SAME_START[1] * rng.gen_range(-1.0..=1.0);
                }
                for i in 0..m.muscle_count() {
                    z[m.pressure_index(i)] += SAME_START[2] * rng.gen_range(-1.0..=1.0);
                }
                let other = sup.stopping_path(r, &z).0;
                for ((_, a), (_, b)) in base.iter().zip(&other) {
                    let (ta, tb) = (
                        m.observe(&exhaust, &a[..m.state_len()]),
                        m.observe(&exhaust, &b[..m.state_len()]),
                    );
                    for k in 0..m.dofs() {
                        worst[0] = worst[0].max((a[m.angle_index(k)] - b[m.angle_index(k)]).abs());
                        worst[1] = worst[1].max((a[m.rate_index(k)] - b[m.rate_index(k)]).abs());
                        worst[2] = worst[2].max((ta.torque[k] - tb.torque[k]).abs());
                    }
                }
            }
        }
    }
    eprintln!(
        "largest path change from a start within the tolerance: {:.4} deg, {:.3} deg/s, {:.4} N m",
        worst[0].to_degrees(),
        worst[1].to_degrees(),
        worst[2]
    );
    for j in 0..3 {
        assert!(
            worst[j] < 0.5 * SLACK[j],
            "component {j}: {} against {}",
            worst[j],
            SLACK[j]
        );
    }
}

#[test]
fn containment_ranges_are_those_of_the_docs() {
    // the table of docs/therapy.md ("The spasm envelope"), read from the docs themselves
    let docs = include_str!("../../../docs/therapy.md");
    let limits = [0.5, 1.0, 2.0, 3.0, 4.0];
    let m = plant().model().clone();
    for (dof, row) in [
        (0, "| flexion/extension, ± degrees |"),
        (1, "| radial/ulnar, ± degrees |"),
    ] {
        let line = docs
            .lines()
            .find(|l| l.starts_with(row))
            .unwrap_or_else(|| panic!("docs/therapy.md has no row {row}"));
        let quoted: Vec<f64> = line[row.len()..]
            .split('|')
            .filter_map(|c| c.trim().parse().ok())
            .collect();
        let computed: Vec<f64> = limits
            .iter()
            .map(|&limit| {
                let (lo, hi) = envelope::containment(&m, dof, limit);
                assert!((lo + hi).to_degrees().abs() < 0.1, "symmetric in sign");
                hi.to_degrees()
            })
            .collect();
        assert_eq!(quoted.len(), limits.len(), "{line}");
        for (q, c) in quoted.iter().zip(&computed) {
            assert!(
                (q - c).abs() < 0.1,
                "dof {dof}: docs quote {quoted:?}, computed {computed:?}"
            );
        }
    }
}

/// The largest pressure difference, Pa, between `path` and the simulated plant started in `y`
/// with its dump valves commanded at the start, at the path's times. The plant's directional
/// valves follow the dump reaction's rule, decided here from the plant's own state once a period
/// (1 ms): every muscle exhausts but the counterweight of a net muscle torque above 0.05 N m.
fn against_dumping_plant(
    m: &Model,
    y: [f64; MAX_STATE],
    safety: pamexo_scenario::SafetyValves,
    path: &[(f64, [f64; MAX_STATE])],
) -> f64 {
    let mut plant = SimulatedPlant::new(m.clone(), y, 1e-4, vec![], safety);
    plant.dump_muscles().unwrap();
    let counterweights = |plant: &SimulatedPlant| {
        let s = plant.sensors();
        let mut z = m.state(&s.angle, &s.pressure);
        for k in 0..m.dofs() {
            z[m.rate_index(k)] = s.rate[k];
        }
        let torque = m
            .observe(&[ValveState::Exhaust; 4], &z[..m.state_len()])
            .torque;
        let mut valves = [ValveState::Exhaust; 4];
        for (i, mu) in m.muscles().iter().enumerate() {
            if (0..m.dofs()).any(|k| torque[k] * mu.arms[k] < 0.0 && torque[k].abs() > 0.05) {
                valves[i] = ValveState::Block;
            }
        }
        valves
    };
    let (mut now, mut decide_at) = (0.0, 0.0);
    let mut valves = [ValveState::Exhaust; 4];
    let mut worst = 0.0f64;
    for (t, z) in path {
        while *t > now + 1e-12 {
            if now >= decide_at - 1e-12 {
                valves = counterweights(&plant);
                decide_at += 1e-3;
            }
            let to = t.min(decide_at);
            plant.apply(&valves).unwrap();
            plant.advance(to - now).unwrap();
            now = to;
        }
        let s = plant.sensors();
        for i in 0..m.muscle_count() {
            worst = worst.max((z[m.pressure_index(i)] - s.pressure[i]).abs());
        }
    }
    worst
}

#[test]
fn the_dump_path_agrees_with_the_plants_dump_valves() {
    // 120 ms into a move from the pair charged to 6 bar: the check's dump reaction (every
    // muscle but a counterweight exhausting, the dump valves open after their response) against the simulated
    // plant with its dump valves commanded at the same instant; without the dump valves the
    // check would be far off
    let (m, y) = state_after(MOVING, 120);
    let (scenario, _) = pamexo_scenario::load("wrist-paper").unwrap();
    let with = SupervisorConfig::for_period(1e-3).with_safety(&scenario.safety);
    let path = supervisor(&m, with).stopping_path(Reaction::VentNow, &y).0;
    let without = supervisor(&m, SupervisorConfig::for_period(1e-3))
        .stopping_path(Reaction::VentNow, &y)
        .0;
    let worst = against_dumping_plant(&m, y, scenario.safety, &path);
    let dump_matters = against_dumping_plant(&m, y, scenario.safety, &without);
    eprintln!(
        "dump reaction over {:.0} ms: largest pressure difference to the plant {:.1} mbar (without the dump valves {:.0} mbar)",
        path.last().unwrap().0 * 1e3,
        worst / 100.0,
        dump_matters / 100.0
    );
    assert!(path.last().unwrap().0 >= 0.03);
    assert!(worst < 20.0 * 100.0, "{worst} Pa");
    assert!(
        dump_matters > 10.0 * worst,
        "{dump_matters} against {worst}"
    );
}
