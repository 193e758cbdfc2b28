//! What a session leaves for people to read: its summary as JSON (`summary.json`) and as
//! text (`summary.md`), each event and breach in words, the files of a session's folder, and a
//! plan as JSON. The command line's `pamexo session` and the console write the same files.

use crate::Error;
use pamexo_therapy::ledger::Breach;
use pamexo_therapy::planner::{Direction, Plan};
use pamexo_therapy::record::{breach_json, LogEvent};
use pamexo_therapy::session::SessionLog;
use serde_json::json;
use std::fmt::Write as _;

/// One plan as JSON; `direction` gives the angles their sign (docs/model.md: extension and ulnar
/// deviation positive, as in traces and summaries).
pub fn plan_json(p: &Plan, direction: Direction) -> serde_json::Value {
    let q = &p.prediction;
    json!({
        "settings": p.settings.describe(),
        "p_init_bar_abs": p.settings.p_init() / 1e5,
        "direction": direction.name(),
        "dof": direction.dof().0,
        "peak_angle_deg": direction.signed(q.peak_angle).to_degrees(),
        "peak_torque_n_m": q.peak_torque,
        "hold_torque_n_m": q.hold_torque,
        "peak_pressure_bar_abs": q.peak_pressure / 1e5,
        "peak_force_n": q.peak_force,
        "peak_speed_deg_per_s": q.peak_speed.to_degrees(),
        "time_to_target_s": q.time_to_target,
        "air_used_g": q.air_used,
        "score": p.score,
        "exercise": exercise_of(&p.settings, direction),
    })
}

/// A plan's settings as a protocol's exercise gives them (`[exercise.mode1]` or
/// `[exercise.mode2]`), so that any plan of a list can become a protocol as it was planned.
fn exercise_of(s: &pamexo_therapy::planner::Settings, direction: Direction) -> serde_json::Value {
    use pamexo_therapy::planner::Settings;
    match *s {
        Settings::Mode1 {
            p_init,
            actuation,
            hold,
        } => json!({"mode1": {"direction": direction.name(),
            "p_init_bar_abs": p_init / 1e5, "actuation_time_s": actuation, "hold_time_s": hold}}),
        Settings::Mode2 {
            p_init,
            frequency,
            cycles,
        } => json!({"mode2": {"direction": direction.name(),
            "p_init_bar_abs": p_init / 1e5, "frequency_hz": frequency, "cycles": cycles}}),
        Settings::Track { .. } => serde_json::Value::Null,
    }
}

/// One breach in words.
fn breach_line(b: &Breach) -> String {
    format!(
        "{} {:.3}..{:.3} s: peak {:.4} beyond {:.4} for {:.3} s{}",
        b.name,
        b.start,
        b.end,
        b.peak_excess,
        b.limit,
        b.duration,
        if b.excused {
            " (a spasm's own torque; no muscle torque toward it)"
        } else {
            ""
        }
    )
}

/// A session's `summary.json`: the patient, the exercises and repetitions done, the peaks
/// against the limits, every finding and breach, the loop's timing and the verdict.
pub fn summary_json(log: &SessionLog) -> serde_json::Value {
    let p = &log.protocol.profile;
    let k = &log.peaks;
    json!({
        "patient": p.name,
        "started_utc_s": log.started_utc,
        "period_ms": log.protocol.period * 1e3,
        "exercises": log.protocol.exercises.iter().zip(&log.repetitions_done).zip(&log.tracking).map(|((e, d), t)| json!({"name": e.name, "settings": e.settings.describe(), "repetitions": e.repetitions, "repetitions_done": d, "tracking_error_deg": t.map(|t| json!({"rms": t.rms().to_degrees(), "max": t.max.to_degrees()}))})).collect::<Vec<_>>(),
        "duration_s": log.duration,
        "peak_torque_n_m": k.torque,
        "torque_limit_n_m": p.torque_limit,
        "peak_pressure_bar_abs": k.pressure / 1e5,
        "max_pressure_bar_abs": p.max_pressure / 1e5,
        "peak_speed_deg_per_s": {"fe": k.speed[0].to_degrees(), "ru": k.speed[1].to_degrees()},
        "max_speed_deg_per_s": p.max_speed.to_degrees(),
        "range_deg": {"fe": [k.range[0].0.to_degrees(), k.range[0].1.to_degrees()], "ru": [k.range[1].0.to_degrees(), k.range[1].1.to_degrees()]},
        "events": log.events.len(),
        "trip": log.trip().map(|t| json!({"time_s": t.time, "kind": t.kind.name(), "cause": t.cause, "reaction": t.reaction.name()})),
        "findings": log.events.iter().filter_map(|e| match e { LogEvent::Trip(t) => Some(json!({"time_s": t.time, "kind": t.kind.name(), "cause": t.cause, "reaction": t.reaction.name(), "first": t.first})), _ => None }).collect::<Vec<_>>(),
        "breaches": log.breaches.iter().map(breach_json).collect::<Vec<_>>(),
        "unexcused_breaches": log.unexcused().count(),
        "interrupted": log.interrupted,
        "link_lost": log.link_lost,
        "residual_peaks": json!({"pressure_pa": log.residuals.pressure, "external_torque_fe_n_m": log.residuals.torque[0], "external_torque_ru_n_m": log.residuals.torque[1]}),
        "timing": log.timing.map(|t| json!({"period_ms": t.period * 1e3, "periods": t.periods, "missed_deadlines": t.missed, "lateness_us": {"p50": t.p50 * 1e6, "p99": t.p99 * 1e6, "p99_9": t.p999 * 1e6, "max": t.max * 1e6}})),
        "completed": log.completed,
        "verdict": log.verdict(),
    })
}

/// A session's `summary.md`: the same as [`summary_json`], in sentences.
pub fn summary_text(log: &SessionLog) -> String {
    let p = &log.protocol;
    let k = &log.peaks;
    let mut s = String::new();
    writeln!(
        s,
        "# Session: {} ({} exercises, period {} ms)\n",
        p.profile.name,
        p.exercises.len(),
        p.period * 1e3
    )
    .unwrap();
    for ((e, d), t) in p
        .exercises
        .iter()
        .zip(&log.repetitions_done)
        .zip(&log.tracking)
    {
        let tracking = t.map_or(String::new(), |t| {
            format!(
                "; tracking error rms {:.2} deg, max {:.2} deg",
                t.rms().to_degrees(),
                t.max.to_degrees()
            )
        });
        writeln!(
            s,
            "- {}: {} — {d} of {} repetitions{tracking}",
            e.name,
            e.settings.describe(),
            e.repetitions
        )
        .unwrap();
    }
    writeln!(
        s,
        "\npeak torque {:.3} N m (limit {:.2}); peak pressure {:.4} bar abs (limit {:.2} + {:.0} mbar margin); peak speed fe {:.1}, ru {:.1} deg/s (limit {:.0}); range fe {:.1} .. {:.1} deg, ru {:.1} .. {:.1} deg",
        k.torque,
        p.profile.torque_limit,
        k.pressure / 1e5,
        p.profile.max_pressure / 1e5,
        pamexo_therapy::PRESSURE_MARGIN_PA / 100.0,
        k.speed[0].to_degrees(),
        k.speed[1].to_degrees(),
        p.profile.max_speed.to_degrees(),
        k.range[0].0.to_degrees(),
        k.range[0].1.to_degrees(),
        k.range[1].0.to_degrees(),
        k.range[1].1.to_degrees()
    )
    .unwrap();
    for e in &log.events {
        if let Some(line) = event_line(e) {
            writeln!(s, "- {line}").unwrap();
        }
    }
    for b in &log.breaches {
        writeln!(s, "- BREACH {}", breach_line(b)).unwrap();
    }
    if let Some(t) = &log.timing {
        writeln!(s, "{}", timing_line(t)).unwrap();
    }
    writeln!(s, "{}", log.verdict()).unwrap();
    s
}

/// The real-time loop's deadline accounting in one line.
fn timing_line(t: &pamexo_therapy::realtime::Timing) -> String {
    format!(
        "real-time loop: {} periods of {} ms, {} missed deadlines; wake-up lateness p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs (a shared machine without SCHED_FIFO: these are what this run got, not a guarantee)",
        t.periods,
        t.period * 1e3,
        t.missed,
        t.p50 * 1e6,
        t.p99 * 1e6,
        t.p999 * 1e6,
        t.max * 1e6
    )
}

/// One event in words (None for those the summary leaves out).
pub fn event_line(e: &LogEvent) -> Option<String> {
    Some(match e {
        LogEvent::Fault { time, what } => format!("{time:.4} s: fault injected: {what}"),
        LogEvent::Trip(t) => format!(
            "{:.4} s: {} ({}): {} -> {}",
            t.time,
            if t.first {
                "SAFE STATE"
            } else {
                "after the trip"
            },
            t.kind.name(),
            t.cause,
            t.reaction.name()
        ),
        LogEvent::Interrupted { time, signal } => {
            format!("{time:.4} s: {signal}: safe state commanded")
        }
        LogEvent::BreachStart(b) => format!("{:.4} s: BREACH of {} begins", b.start, b.name),
        LogEvent::Link { time, what } => format!("{time:.4} s: link: {what}"),
        _ => return None,
    })
}

/// The files a session writes.
pub const SESSION_FILES: [&str; 5] = [
    "trace.csv",
    "events.jsonl",
    "summary.json",
    "summary.md",
    "report.html",
];

/// Writes a session's `summary.json`, `summary.md` and `report.html` beside its trace (whose
/// recorder must be closed); returns the summary's text. A report that fails leaves the
/// session's own files as they are, and says so.
pub fn write_session_summary(dir: &std::path::Path, log: &SessionLog) -> Result<String, Error> {
    let text = summary_text(log);
    let write = |name: &str, body: String| crate::write_whole(&dir.join(name), body.as_bytes());
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary_json(log)).expect("JSON") + "\n",
    )?;
    write("summary.md", text.clone())?;
    // the report is drawn from the recorded trace
    if let Err(e) = crate::session_page::write(dir, log, &text, event_line) {
        crate::note!("warning: no report.html: {}", e.message);
    }
    Ok(text)
}
