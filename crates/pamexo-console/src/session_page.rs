//! A session's `report.html`: its recorded trace drawn with the patient's permitted range of
//! motion, the torque and pressure limits, the supervisor's events (numbered markers, with each
//! fault's detection latency) and the breaches (shaded), beside the moving wrist. It is built
//! from what the session recorded (`trace.csv`), so an interrupted session gets one too.

use crate::Error;
use pamexo_report::page::{escape, trace_page_inline};
use pamexo_report::trace::{trace_figures, Decor, Trace, Trajectory};
use pamexo_therapy::planner::Settings;
use pamexo_therapy::record::LogEvent;
use pamexo_therapy::session::SessionLog;
use std::fmt::Write as _;
use std::path::Path;

/// The events to mark: (time s, words), with the detection latency of each first trip after
/// an injected fault.
fn marked_events(
    log: &SessionLog,
    words: impl Fn(&LogEvent) -> Option<String>,
) -> Vec<(f64, String)> {
    let mut fault: Option<f64> = None;
    let mut out = Vec::new();
    for e in &log.events {
        let (time, latency) = match e {
            LogEvent::Fault { time, .. } => {
                fault = Some(*time);
                (*time, None)
            }
            LogEvent::Trip(t) => (t.time, fault.filter(|_| t.first).map(|f| t.time - f)),
            LogEvent::Interrupted { time, .. } | LogEvent::Link { time, .. } => (*time, None),
            LogEvent::BreachStart(b) => (b.start, None),
            _ => continue,
        };
        let Some(mut text) = words(e) else { continue };
        if let Some(l) = latency {
            let _ = write!(text, " [detected {:.1} ms after the fault]", l * 1e3);
        }
        out.push((time, text));
    }
    out
}

/// What the planner's simulation predicts for each mode-1 or mode-2 repetition, on the
/// patient's plant from P_init, placed where its schedule started (the repetition's start plus
/// the pre-charge). Tracking exercises draw no prediction: their reference starts from wherever
/// the joint is.
fn planned(log: &SessionLog) -> Vec<Trajectory> {
    let p = &log.protocol;
    let mut cache: Vec<Option<Trace>> = vec![None; p.exercises.len()];
    let mut out = Vec::new();
    for e in &log.events {
        let LogEvent::RepetitionStart { time, exercise, .. } = e else {
            continue;
        };
        let Some(ex) = p.exercises.get(*exercise) else {
            continue;
        };
        if matches!(ex.settings, Settings::Track { .. }) {
            continue;
        }
        if cache[*exercise].is_none() {
            cache[*exercise] =
                crate::plan_page::simulate_settings(&p.profile, ex.direction, &ex.settings).ok();
        }
        let Some(trace) = &cache[*exercise] else {
            continue;
        };
        let dof = ex.direction.dof().0;
        let (Ok(t), Some(theta)) = (trace.time(), trace.column(&format!("theta_{dof}_deg"))) else {
            continue;
        };
        let start = time + p.precharge;
        out.push(Trajectory {
            label: if out.is_empty() {
                "planned (the planner's simulation of each repetition)".into()
            } else {
                String::new()
            },
            dof: dof.to_string(),
            points: t
                .iter()
                .map(|x| x + start)
                .zip(theta.iter().copied())
                .collect(),
            color: 4,
        });
    }
    out
}

/// The report's decorations from the session's log.
fn decor(log: &SessionLog, words: impl Fn(&LogEvent) -> Option<String>) -> Decor {
    Decor {
        planned: planned(log),
        events: marked_events(log, words),
        breaches: log
            .breaches
            .iter()
            .map(|b| {
                (
                    b.start,
                    b.end,
                    format!(
                        "{} beyond {:.4} by up to {:.4}",
                        b.name, b.limit, b.peak_excess
                    ),
                )
            })
            .collect(),
        ..crate::patient_decor(&log.protocol.profile)
    }
}

/// The head of the report: the verdict and the session's peaks against its limits.
fn intro(log: &SessionLog, summary: &str) -> String {
    format!(
        "<p class=\"verdict\"><strong>{}</strong></p>\n<pre class=\"summary\">{}</pre>\n",
        escape(&log.verdict()),
        escape(summary)
    )
}

/// Writes `dir/report.html` from `dir/trace.csv` and the session's log; `words` describes an
/// event (as the summary does), `summary` is the summary's text.
pub fn write(
    dir: &Path,
    log: &SessionLog,
    summary: &str,
    words: impl Fn(&LogEvent) -> Option<String>,
) -> Result<(), Error> {
    let mut trace = crate::load_trace(&dir.join("trace.csv"))?;
    trace.label = format!("session ({})", log.protocol.profile.name);
    let decor = decor(log, words);
    let figures = trace_figures(&trace, None, &decor)
        .map_err(|e| Error::run(format!("{}: the report: {e}", dir.display())))?;
    let title = format!("Session report: {}", log.protocol.profile.name);
    let html = trace_page_inline(&title, &intro(log, summary), &trace, &figures, &decor)
        .map_err(|e| Error::run(format!("{}: the report: {e}", dir.display())))?;
    let path = dir.join("report.html");
    crate::write_whole(&path, html.as_bytes())
}
