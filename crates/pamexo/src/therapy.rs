//! `pamexo plan` and `pamexo session`.

use crate::output::{stage_dir, Outputs};
use crate::Failure;
use pamexo_therapy::planner::{plan, Answer, Plan, Request};
use pamexo_therapy::session::{run, LogEvent, Protocol, SessionLog};
use pamexo_therapy::Profile;
use serde_json::json;
use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `pamexo plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Patient profile: a file, or a built-in (passive, stiff, healthy).
    #[arg(long, default_value = "passive")]
    pub patient: String,
    /// Request: a file with a `[request]` table, or `example` (5 degrees of flexion).
    #[arg(long, default_value = "example")]
    pub target: String,
    /// How many ranked plans to return.
    #[arg(long, default_value_t = 5)]
    pub plans: usize,
    /// Also write the plans as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file.
    #[arg(long)]
    pub force: bool,
}

/// Arguments of `pamexo session`.
#[derive(Debug, clap::Args)]
pub struct SessionArgs {
    /// Protocol file, or `example` (the shipped protocol with an injected leak).
    #[arg(default_value = "example")]
    pub protocol: String,
    /// Output directory: trace.csv, events.jsonl, summary.json.
    #[arg(long, default_value = "pamexo-session")]
    pub out: PathBuf,
    /// Write into an existing, non-empty output directory.
    #[arg(long)]
    pub force: bool,
}

fn plan_json(p: &Plan) -> serde_json::Value {
    let q = &p.prediction;
    json!({
        "settings": p.settings.describe(),
        "p_init_bar_abs": p.settings.p_init() / 1e5,
        "peak_angle_deg": q.peak_angle.to_degrees(),
        "peak_torque_n_m": q.peak_torque,
        "hold_torque_n_m": q.hold_torque,
        "peak_pressure_bar_abs": q.peak_pressure / 1e5,
        "peak_force_n": q.peak_force,
        "peak_speed_deg_per_s": q.peak_speed.to_degrees(),
        "time_to_target_s": q.time_to_target,
        "air_used_g": q.air_used,
        "score": p.score,
    })
}

/// Runs `pamexo plan`.
pub fn plan_command(args: &PlanArgs) -> Result<(), Failure> {
    if let Some(o) = &args.out {
        Outputs::check_target(o, args.force)?;
    }
    if args.plans == 0 || args.plans > 100 {
        return Err(Failure::input(format!(
            "--plans {}: expected 1 to 100",
            args.plans
        )));
    }
    let profile = Profile::load(&args.patient).map_err(Failure::input)?;
    let request = Request::load(&args.target).map_err(Failure::input)?;
    let answer = plan(&profile, &request, args.plans).map_err(|e| match e {
        pamexo_therapy::TherapyError::Run(m) => Failure::run(m),
        other => Failure::input(other),
    })?;
    let mut s = String::new();
    writeln!(
        s,
        "# Plans for {} ({}): {:.1} ± {:.1} degrees of {}{}\n",
        profile.name,
        profile.description,
        request.angle.to_degrees(),
        request.tolerance.to_degrees(),
        request.direction.name(),
        request
            .hold_torque
            .map_or(String::new(), |h| format!(", holding {h:.2} N m"))
    )
    .unwrap();
    let json = match &answer {
        Answer::Plans(plans) => {
            writeln!(s, "| rank | settings | peak angle (deg) | peak torque (N m) | hold torque (N m) | peak pressure (bar abs) | peak force (N) | peak speed (deg/s) | time to target (s) | air (g) |").unwrap();
            writeln!(s, "|---|---|---|---|---|---|---|---|---|---|").unwrap();
            for (i, p) in plans.iter().enumerate() {
                let q = &p.prediction;
                writeln!(
                    s,
                    "| {} | {} | {:.2} | {:.3} | {:.3} | {:.2} | {:.0} | {:.1} | {} | {:.3} |",
                    i + 1,
                    p.settings.describe(),
                    q.peak_angle.to_degrees(),
                    q.peak_torque,
                    q.hold_torque,
                    q.peak_pressure / 1e5,
                    q.peak_force,
                    q.peak_speed.to_degrees(),
                    q.time_to_target.map_or("-".into(), |t| format!("{t:.3}")),
                    q.air_used
                )
                .unwrap();
            }
            writeln!(s, "\nEvery plan was simulated on the calibrated wrist-paper plant with this patient's wrist (Eq. 11) and stays inside: torque {:.2} N m, range, speed {:.0} deg/s, pressure {:.1} bar abs, 300 N per muscle.", profile.torque_limit, profile.max_speed.to_degrees(), profile.max_pressure / 1e5).unwrap();
            json!({"patient": profile.name, "feasible": true, "plans": plans.iter().map(plan_json).collect::<Vec<_>>()})
        }
        Answer::Infeasible { reason, closest } => {
            writeln!(s, "INFEASIBLE: {reason}").unwrap();
            json!({"patient": profile.name, "feasible": false, "reason": reason, "closest": closest.as_ref().map(plan_json)})
        }
    };
    if let Some(o) = &args.out {
        let mut out = Outputs::default();
        out.stage(o, |w| {
            serde_json::to_writer_pretty(&mut *w, &json)?;
            writeln!(w)
        })?;
        out.commit()?;
    }
    print!("{s}");
    match answer {
        Answer::Plans(_) => Ok(()),
        Answer::Infeasible { .. } => Err(Failure::run(
            "the request is infeasible for this patient (reason above)",
        )),
    }
}

fn states(v: &[pamexo_model::ValveState]) -> String {
    v.iter()
        .map(|s| s.code().to_string())
        .collect::<Vec<_>>()
        .join(",")
}

fn write_trace(w: &mut dyn Write, log: &SessionLog) -> std::io::Result<()> {
    let m = ["fe_ext", "fe_flex", "ru_uln", "ru_rad"];
    write!(w, "time_s,exercise,repetition,theta_fe_deg,theta_ru_deg,omega_fe_deg_per_s,omega_ru_deg_per_s,torque_fe_n_m,torque_ru_n_m")?;
    for n in m {
        write!(w, ",p_{n}_bar_abs")?;
    }
    for n in m {
        write!(w, ",command_{n}_state")?;
    }
    for n in m {
        write!(w, ",valve_{n}_state")?;
    }
    writeln!(w, ",tripped")?;
    for r in &log.rows {
        write!(
            w,
            "{},{},{},{},{},{},{},{},{}",
            r.time,
            r.exercise,
            r.repetition,
            r.angle[0].to_degrees(),
            r.angle[1].to_degrees(),
            r.rate[0].to_degrees(),
            r.rate[1].to_degrees(),
            r.torque[0],
            r.torque[1]
        )?;
        for p in r.pressure {
            write!(w, ",{}", p / 1e5)?;
        }
        writeln!(
            w,
            ",{},{},{}",
            states(&r.command),
            states(&r.applied),
            r.tripped as u8
        )?;
    }
    Ok(())
}

fn event_json(e: &LogEvent) -> serde_json::Value {
    match e {
        LogEvent::RepetitionStart {
            time,
            exercise,
            repetition,
            settings,
        } => {
            json!({"time_s": time, "event": "repetition_start", "exercise": exercise, "repetition": repetition, "settings": settings})
        }
        LogEvent::Fault { time, what } => {
            json!({"time_s": time, "event": "fault_injected", "fault": what})
        }
        LogEvent::Trip(t) => {
            json!({"time_s": t.time, "event": "trip", "kind": t.kind.name(), "cause": t.cause, "values": t.values.iter().map(|(k, v)| (k.clone(), if v.is_finite() { json!(v) } else { json!(v.to_string()) })).collect::<serde_json::Map<_, _>>(), "safe_state": "all valves"})
        }
        LogEvent::End { time, completed } => {
            json!({"time_s": time, "event": "session_end", "completed": completed})
        }
    }
}

/// Runs `pamexo session`.
pub fn session_command(args: &SessionArgs) -> Result<(), Failure> {
    crate::output::check_dir_target(&args.out, args.force)?;
    let protocol = Protocol::load(&args.protocol).map_err(Failure::input)?;
    let log = run(&protocol).map_err(Failure::run)?;
    let range = log.range();
    let trip = log.trip().cloned();
    let summary = json!({
        "patient": protocol.profile.name,
        "exercises": protocol.exercises.iter().zip(&log.repetitions_done).map(|(e, d)| json!({"name": e.name, "settings": e.settings.describe(), "repetitions": e.repetitions, "repetitions_done": d})).collect::<Vec<_>>(),
        "duration_s": log.rows.last().map_or(0.0, |r| r.time),
        "peak_torque_n_m": log.peak_torque(),
        "torque_limit_n_m": protocol.profile.torque_limit,
        "range_deg": {"fe": [range[0].0.to_degrees(), range[0].1.to_degrees()], "ru": [range[1].0.to_degrees(), range[1].1.to_degrees()]},
        "events": log.events.len(),
        "trip": trip.as_ref().map(|t| json!({"time_s": t.time, "kind": t.kind.name(), "cause": t.cause})),
        "completed": trip.is_none(),
    });
    let mut s = String::new();
    writeln!(
        s,
        "# Session: {} ({} exercises)\n",
        protocol.profile.name,
        protocol.exercises.len()
    )
    .unwrap();
    for (e, d) in protocol.exercises.iter().zip(&log.repetitions_done) {
        writeln!(
            s,
            "- {}: {} — {d} of {} repetitions",
            e.name,
            e.settings.describe(),
            e.repetitions
        )
        .unwrap();
    }
    writeln!(
        s,
        "\npeak torque {:.3} N m (limit {:.2}); range fe {:.1} .. {:.1} deg, ru {:.1} .. {:.1} deg",
        log.peak_torque(),
        protocol.profile.torque_limit,
        range[0].0.to_degrees(),
        range[0].1.to_degrees(),
        range[1].0.to_degrees(),
        range[1].1.to_degrees()
    )
    .unwrap();
    for e in &log.events {
        match e {
            LogEvent::Fault { time, what } => {
                writeln!(s, "- {time:.3} s: fault injected: {what}").unwrap()
            }
            LogEvent::Trip(t) => writeln!(
                s,
                "- {:.3} s: SAFE STATE ({}): {}",
                t.time,
                t.kind.name(),
                t.cause
            )
            .unwrap(),
            _ => {}
        }
    }
    writeln!(
        s,
        "{}",
        if trip.is_none() {
            "completed"
        } else {
            "stopped by the supervisor; not resumed (reset needed)"
        }
    )
    .unwrap();
    stage_dir(&args.out, args.force, |dir| {
        let mut f = std::io::BufWriter::new(std::fs::File::create(dir.join("trace.csv"))?);
        write_trace(&mut f, &log)?;
        f.flush()?;
        let mut ev = String::new();
        for e in &log.events {
            ev.push_str(&event_json(e).to_string());
            ev.push('\n');
        }
        std::fs::write(dir.join("events.jsonl"), ev)?;
        std::fs::write(
            dir.join("summary.json"),
            serde_json::to_string_pretty(&summary)? + "\n",
        )?;
        std::fs::write(dir.join("summary.md"), &s)?;
        Ok(())
    })?;
    print!("{s}");
    Ok(())
}
