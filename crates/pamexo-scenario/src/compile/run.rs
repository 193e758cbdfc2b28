//! What a run starts from and how it runs: the initial state (and the angles the muscles can
//! reach), the valve schedule (mode 1, mode 2, a timeline), the output grid and the solver.

use super::*;

/// Checks `[initial]`: the state at t = 0 (pressures in bar abs, angles in degrees).
pub(super) fn initial_state(
    c: &Checker,
    init: &InitialSpec,
    plant: &PlantSpec,
    names: &[String],
    model: &Model,
) -> Result<[f64; MAX_STATE], ScenarioError> {
    let p0 = c.range(
        "initial.pressure_bar_abs",
        init.pressure_bar_abs,
        (0.0, false),
        (100.0, true),
        "bar abs (a pressure below vacuum is impossible)",
    )?;
    let mut pressures = vec![p0 * BAR; names.len()];
    for (name, p) in &init.pressures_bar_abs {
        let key = format!("initial.pressures_bar_abs.{name}");
        let i = names.iter().position(|n| n == name).ok_or_else(|| {
            c.err(
                &key,
                p,
                format!("names no muscle of the plant: {}", names.join(", ")),
            )
        })?;
        pressures[i] = c.range(
            &key,
            *p,
            (0.0, false),
            (100.0, true),
            "bar abs (a pressure below vacuum is impossible)",
        )? * BAR;
    }
    let mut angles = vec![0.0; plant.dofs.len()];
    for (name, a) in &init.angles_deg {
        let key = format!("initial.angles_deg.{name}");
        let k = plant.dofs.iter().position(|d| d == name).ok_or_else(|| {
            c.err(
                &key,
                a,
                format!("names no DOF of the plant: {}", plant.dofs.join(", ")),
            )
        })?;
        angles[k] = c
            .range(&key, *a, (-90.0, false), (90.0, false), "deg")?
            .to_radians();
    }
    reachable_angles(c, init, model, &angles)?;
    Ok(model.state(&angles, &pressures))
}

/// Refuses initial angles that no muscle can take: one stretched beyond its thread length B
/// (Eq. 7's braid would be straight) or contracted beyond B / sqrt(3) (the braid's 54.7 degrees,
/// where a McKibben muscle stops pulling). The message names the angle key and the reachable
/// range of that DOF with the others as given.
pub(super) fn reachable_angles(
    c: &Checker,
    init: &InitialSpec,
    model: &Model,
    angles: &[f64],
) -> Result<(), ScenarioError> {
    for m in model.muscles() {
        let g = &m.geometry;
        let mount = g.length(m.mount_contraction);
        let length = mount - m.arms.iter().zip(angles).map(|(a, t)| a * t).sum::<f64>();
        let shortest = g.thread_length / 3f64.sqrt();
        if length > shortest && length < g.thread_length {
            continue;
        }
        // the DOF with the largest share of the excursion names the key
        let k = (0..angles.len())
            .max_by(|&a, &b| {
                (m.arms[a] * angles[a])
                    .abs()
                    .total_cmp(&(m.arms[b] * angles[b]).abs())
            })
            .unwrap_or(0);
        let dof = &model.dof_names()[k];
        let key = format!("initial.angles_deg.{dof}");
        let value = init.angles_deg.get(dof).copied().unwrap_or(0.0);
        let what = if length >= g.thread_length {
            format!(
                "stretches {} to {length:.4} m, beyond its thread length {:.4} m",
                m.name, g.thread_length
            )
        } else {
            format!(
                "contracts {} to {length:.4} m, below {shortest:.4} m (its braid at 54.7 degrees)",
                m.name
            )
        };
        let (lo, hi) = angle_reach(model, angles, k);
        return Err(c.err(
            key,
            value,
            format!(
                "{what}: the muscles take {dof} from {:.2} to {:.2} degrees (the other angles as given)",
                lo.to_degrees(),
                hi.to_degrees()
            ),
        ));
    }
    Ok(())
}

/// The open interval of DOF `k`'s angle (rad) in which every muscle's length stays between
/// B / sqrt(3) and B, the other DOFs at `angles`.
pub(super) fn angle_reach(model: &Model, angles: &[f64], k: usize) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for m in model.muscles() {
        let a = m.arms[k];
        if a == 0.0 {
            continue;
        }
        let g = &m.geometry;
        let others: f64 = (0..angles.len())
            .filter(|&j| j != k)
            .map(|j| m.arms[j] * angles[j])
            .sum();
        let base = g.length(m.mount_contraction) - others;
        // shortest < base - a θ < B
        let (t1, t2) = (
            (base - g.thread_length) / a,
            (base - g.thread_length / 3f64.sqrt()) / a,
        );
        lo = lo.max(t1.min(t2));
        hi = hi.min(t1.max(t2));
    }
    (lo, hi)
}

/// A schedule error at `key`.
pub(super) fn schedule_err(c: &Checker, key: &str, e: pamexo_sim::ScheduleError) -> ScenarioError {
    c.err(key, "-", e.to_string())
}

/// Checks `[schedule]` and builds it, delayed by the valves' switching `delay` (s).
pub(super) fn schedule(
    c: &Checker,
    spec: &ScheduleSpec,
    names: &[String],
    delay: f64,
) -> Result<Schedule, ScenarioError> {
    let mut schedule = match spec {
        ScheduleSpec::Mode1 {
            active,
            actuation_time_s,
            hold_time_s,
        } => mode1_schedule(c, active, (*actuation_time_s, *hold_time_s), names)?,
        ScheduleSpec::Mode2 {
            first,
            second,
            frequency_hz,
            cycles,
        } => mode2_schedule(c, (first, second), *frequency_hz, *cycles, names)?,
        ScheduleSpec::Timeline { entries } => timeline_schedule(c, entries, names)?,
        ScheduleSpec::Blocked {} => Schedule::all_blocked(),
    };
    if delay > 0.0 {
        let shifted = schedule
            .switches()
            .iter()
            .map(|s| Switch {
                time: s.time + delay,
                states: s.states,
            })
            .collect();
        schedule =
            Schedule::new(shifted).map_err(|e| schedule_err(c, "valves.switching_delay_ms", e))?;
    }
    Ok(schedule)
}

/// Checks a mode-1 schedule (`docs/model.md`, Operation modes) and builds it: the `active`
/// muscles exhaust, block and charge again; `times` = (actuation, hold), s.
pub(super) fn mode1_schedule(
    c: &Checker,
    active: &[String],
    times: (f64, f64),
    names: &[String],
) -> Result<Schedule, ScenarioError> {
    let (actuation_time_s, hold_time_s) = times;
    let idx = muscle_indices(c, "schedule.active", active, names)?;
    if idx.is_empty() {
        return Err(c.err("schedule.active", "[]", "must name at least one muscle"));
    }
    let ta = c.time("schedule.actuation_time_s", actuation_time_s, false, 3600.0)?;
    let th = c.time("schedule.hold_time_s", hold_time_s, true, 3600.0)?;
    Schedule::mode1(&idx, ta, th).map_err(|e| schedule_err(c, "schedule", e))
}

/// Checks a mode-2 schedule (`docs/model.md`, Operation modes) and builds it: the two `groups`
/// swap charging and exhausting at `frequency_hz` for `cycles` periods.
pub(super) fn mode2_schedule(
    c: &Checker,
    groups: (&[String], &[String]),
    frequency_hz: f64,
    cycles: u32,
    names: &[String],
) -> Result<Schedule, ScenarioError> {
    let (first, second) = groups;
    let a = muscle_indices(c, "schedule.first", first, names)?;
    let b = muscle_indices(c, "schedule.second", second, names)?;
    for (key, group) in [("schedule.first", &a), ("schedule.second", &b)] {
        if group.is_empty() {
            return Err(c.err(
                key,
                "[]",
                "must name at least one muscle (mode 2 swaps two groups)",
            ));
        }
    }
    if let Some(x) = a.iter().find(|i| b.contains(i)) {
        return Err(c.err(
            "schedule.second",
            format!("{:?}", names[*x]),
            "a muscle cannot be in both groups",
        ));
    }
    let f = c.range(
        "schedule.frequency_hz",
        frequency_hz,
        (0.0, false),
        (1000.0, true),
        "Hz",
    )?;
    if cycles == 0 || cycles > 100_000 {
        return Err(c.err("schedule.cycles", cycles, "must lie in [1, 100000]"));
    }
    let lasts = f64::from(cycles) / f;
    if lasts > MAX_RUN_S {
        return Err(c.err(
            "schedule.frequency_hz",
            readable(frequency_hz),
            format!("gives {cycles} cycles lasting {lasts:.3e} s; at most {MAX_RUN_S:e} s are allowed: a frequency of at least {:.3e} Hz", f64::from(cycles) / MAX_RUN_S),
        ));
    }
    Schedule::mode2(&a, &b, f, cycles).map_err(|e| schedule_err(c, "schedule", e))
}

/// Checks a timeline schedule and builds it: each entry's valve states hold from its time on.
pub(super) fn timeline_schedule(
    c: &Checker,
    entries: &[TimelineEntry],
    names: &[String],
) -> Result<Schedule, ScenarioError> {
    let mut states = [ValveState::Block; MAX_MUSCLES];
    let mut switches = Vec::with_capacity(entries.len());
    let mut previous = 0.0;
    for (j, entry) in entries.iter().enumerate() {
        let key = format!("schedule.entries[{j}].time_s");
        let t = c.time(&key, entry.time_s, true, MAX_RUN_S)?;
        if t < previous {
            return Err(c.err(
                key,
                t,
                format!("must not go backwards: the previous entry is at {previous} s"),
            ));
        }
        previous = t;
        for (name, s) in &entry.valves {
            let i = names.iter().position(|n| n == name).ok_or_else(|| {
                c.err(
                    format!("schedule.entries[{j}].valves.{name}"),
                    format!("{s:?}").to_lowercase(),
                    format!("names no muscle of the plant: {}", names.join(", ")),
                )
            })?;
            states[i] = match s {
                ValveStateName::Charge => ValveState::Charge,
                ValveStateName::Block => ValveState::Block,
                ValveStateName::Exhaust => ValveState::Exhaust,
            };
        }
        switches.push(Switch { time: t, states });
    }
    Schedule::new(switches).map_err(|e| schedule_err(c, "schedule.entries", e))
}

/// Checks `[simulation]`: the run's end and output interval (s).
pub(super) fn output_grid(
    c: &Checker,
    sim: &SimulationSpec,
    schedule: &Schedule,
) -> Result<(f64, f64), ScenarioError> {
    let settle = c.time(
        "simulation.settle_time_s",
        sim.settle_time_s,
        true,
        MAX_RUN_S,
    )?;
    let end_time = match sim.end_time_s {
        Some(t) => c.time("simulation.end_time_s", t, false, MAX_RUN_S)?,
        None => {
            let t = schedule.last_switch_time() + settle;
            if t <= 0.0 {
                return Err(c.err("simulation.settle_time_s", settle, "must be > 0 when the schedule has no switch after t = 0 and no end_time_s is given"));
            }
            t
        }
    };
    let output_interval = c.range(
        "simulation.output_interval_ms",
        sim.output_interval_ms,
        (0.0, false),
        (end_time * 1e3, true),
        "ms (at most the run's length)",
    )? * 1e-3;
    let rows = end_time / output_interval;
    if rows > MAX_OUTPUT_ROWS {
        return Err(c.err(
            "simulation.output_interval_ms",
            readable(sim.output_interval_ms),
            format!(
                "gives {rows:.3e} output rows over {end_time} s; at most {MAX_OUTPUT_ROWS:.0e} are allowed (about 600 MB of CSV): choose a larger interval"
            ),
        ));
    }
    Ok((end_time, output_interval))
}

/// Checks `[solver]` for a run of `end_time` s.
pub(super) fn solver_options(
    c: &Checker,
    s: &SolverSpec,
    end_time: f64,
) -> Result<SolverOptions, ScenarioError> {
    let method = match s.method {
        MethodName::Dopri5 => Method::Dopri5,
        MethodName::Rodas4 => Method::Rodas4,
        MethodName::Auto => Method::Auto,
        MethodName::Rk4 => {
            let step = c.range(
                "solver.fixed_step_ms",
                s.fixed_step_ms,
                (0.0, false),
                (1000.0, true),
                "ms",
            )? * 1e-3;
            let steps = end_time / step;
            if steps > MAX_FIXED_STEPS {
                return Err(c.err(
                    "solver.fixed_step_ms",
                    readable(s.fixed_step_ms),
                    format!(
                        "gives {steps:.3e} steps over {end_time} s; at most {MAX_FIXED_STEPS:.0e} are allowed: choose a larger step"
                    ),
                ));
            }
            Method::Rk4 { step }
        }
    };
    c.note("solver.max_steps", 1.0, f64::INFINITY);
    Ok(SolverOptions {
        method,
        rtol: c.range("solver.rtol", s.rtol, (1e-14, true), (0.1, true), "")?,
        atol_angle: c.positive("solver.atol_angle_rad", s.atol_angle_rad, "rad")?,
        atol_rate: c.positive("solver.atol_rate_rad_per_s", s.atol_rate_rad_per_s, "rad/s")?,
        atol_pressure: c.positive("solver.atol_pressure_pa", s.atol_pressure_pa, "Pa")?,
        max_step: match s.max_step_ms {
            Some(h) => c.positive("solver.max_step_ms", h, "ms")? * 1e-3,
            None => f64::INFINITY,
        },
        max_steps: if s.max_steps == 0 {
            return Err(c.err("solver.max_steps", 0, "must be >= 1"));
        } else {
            s.max_steps
        },
    })
}
