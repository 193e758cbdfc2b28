//! `pamexo plan` and `pamexo session`.

use crate::output::Outputs;
use crate::Failure;
use pamexo_therapy::ledger::Breach;
use pamexo_therapy::planner::{Answer, Direction, Plan, Request};
use pamexo_therapy::preflight::plan;
use pamexo_therapy::record::{breach_json, FileRecorder, LogEvent};
use pamexo_therapy::session::{Protocol, SessionLog};
use pamexo_therapy::{Profile, TherapyError};
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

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
    /// Run on hardware: a device file (`example`: examples/cpx-device.toml), over Modbus/TCP.
    /// The session is then paced by the clock.
    #[arg(long)]
    pub device: Option<String>,
    /// HOST:PORT of the device, instead of the device file's address.
    #[arg(long, requires = "device")]
    pub address: Option<String>,
    /// Ask for SCHED_FIFO at this priority (1-99) for the control loop; said when refused.
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub fifo: Option<i32>,
    /// Lock the process's memory (mlockall); said when refused.
    #[arg(long)]
    pub lock_memory: bool,
    /// Run the control loop on this CPU (sched_setaffinity); said when refused.
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// Warns once on stderr when any of `directions` moves the radial/ulnar DOF, where the shipped
/// plant is known to be off the paper (`pamexo_repro::known_off`).
fn warn_if_radial_ulnar(directions: impl IntoIterator<Item = Direction>) {
    if directions.into_iter().any(|d| d.dof().0 == "ru") {
        if let Some(w) = pamexo_repro::known_off::radial_ulnar_warning() {
            crate::console::note!("warning: {w}");
        }
    }
}

/// One plan as JSON; `direction` gives the angles their sign (docs/model.md: extension and ulnar
/// deviation positive, as in traces and summaries).
pub(crate) fn plan_json(p: &Plan, direction: Direction) -> serde_json::Value {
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
    })
}

/// Writes the plan's page beside `out` (the path `--out` named), and says where.
fn write_page(out: &std::path::Path, html: &str) -> Result<(), Failure> {
    let path = crate::plan_report::page_path(out);
    crate::output::write_whole(&path, html.as_bytes())?;
    crate::console::note!("the closest plan drawn in {}", path.display());
    Ok(())
}

/// Runs `pamexo plan`.
pub fn plan_command(args: &PlanArgs) -> Result<(), Failure> {
    if let Some(o) = &args.out {
        let page = crate::plan_report::page_path(o);
        Outputs::check_targets(&[("--out", o), ("--out's page", &page)], args.force)?;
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
    warn_if_radial_ulnar([request.direction]);
    let mut s = String::new();
    writeln!(
        s,
        "# Plans for {} ({}): {:.1} ± {:.1} degrees of {}{} (theta_{} = {:+.1} degrees)\n",
        profile.name,
        profile.description,
        request.angle.to_degrees(),
        request.tolerance.to_degrees(),
        request.direction.motion(),
        request
            .hold_torque
            .map_or(String::new(), |h| format!(", holding {h:.2} N m")),
        request.direction.dof().0,
        request.direction.signed(request.angle).to_degrees()
    )
    .unwrap();
    let json = match &answer {
        Answer::Plans(plans) => {
            writeln!(s, "| rank | settings | peak angle theta_{} (deg) | peak torque (N m) | hold torque (N m) | peak pressure (bar abs) | peak force (N) | peak speed (deg/s) | time to target (s) | air (g) |", request.direction.dof().0).unwrap();
            writeln!(s, "|---|---|---|---|---|---|---|---|---|---|").unwrap();
            for (i, p) in plans.iter().enumerate() {
                let q = &p.prediction;
                writeln!(
                    s,
                    "| {} | {} | {:.2} | {:.3} | {:.3} | {:.2} | {:.0} | {:.1} | {} | {:.3} |",
                    i + 1,
                    p.settings.describe(),
                    request.direction.signed(q.peak_angle).to_degrees(),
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
            writeln!(s, "\nEvery plan was simulated on the calibrated wrist-paper plant with this patient's wrist (Eq. 11) and stays inside: torque {:.2} N m, range, speed {:.0} deg/s, pressure {:.1} bar abs, 300 N per muscle; each also ran through the supervisor on the simulated plant without a trip (its stopping check included).", profile.torque_limit, profile.max_speed.to_degrees(), profile.max_pressure / 1e5).unwrap();
            json!({"patient": profile.name, "feasible": true, "plans": plans.iter().map(|p| plan_json(p, request.direction)).collect::<Vec<_>>()})
        }
        Answer::Infeasible { reason, closest } => {
            // said once, on stderr, and no plan file: there is no plan to write; the page
            // draws the closest plan and what it reaches beside what was asked
            crate::console::stdout_best_effort(&s);
            if let (Some(o), Some(c)) = (&args.out, closest) {
                let html = crate::plan_report::page(
                    &profile,
                    &request,
                    std::slice::from_ref(c),
                    Some(reason),
                )?;
                write_page(o, &html)?;
            }
            return Err(Failure::run(format!("infeasible: {reason}")));
        }
    };
    if let (Some(o), Answer::Plans(plans)) = (&args.out, &answer) {
        let html = crate::plan_report::page(&profile, &request, plans, None)?;
        let mut out = Outputs::default();
        out.stage(o, |w| {
            serde_json::to_writer_pretty(&mut *w, &json)?;
            writeln!(w)
        })?;
        out.stage(&crate::plan_report::page_path(o), |w| {
            w.write_all(html.as_bytes())
        })?;
        out.commit()?;
    }
    crate::console::stdout(&s)
}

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

pub(crate) fn summary_json(log: &SessionLog) -> serde_json::Value {
    let p = &log.protocol.profile;
    let k = &log.peaks;
    json!({
        "patient": p.name,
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

fn summary_text(log: &SessionLog) -> String {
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
fn event_line(e: &LogEvent) -> Option<String> {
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

/// A recorder that passes everything on and tells the operator as it happens: every fault,
/// trip and breach on stderr the moment it is recorded, and on a terminal a status line (time,
/// angles, the highest muscle pressure, reaction) refreshed every 50 periods.
struct Live<'a> {
    inner: &'a mut dyn pamexo_therapy::record::Recorder,
    status: Option<indicatif::ProgressBar>,
    rows: u64,
}

impl<'a> Live<'a> {
    fn new(inner: &'a mut dyn pamexo_therapy::record::Recorder) -> Self {
        use std::io::IsTerminal;
        let status = std::io::stderr().is_terminal().then(|| {
            let pb = indicatif::ProgressBar::new_spinner();
            pb.set_style(
                indicatif::ProgressStyle::with_template("{spinner} {msg}")
                    .expect("a valid template"),
            );
            pb
        });
        Live {
            inner,
            status,
            rows: 0,
        }
    }
}

impl pamexo_therapy::record::Recorder for Live<'_> {
    fn row(&mut self, row: &pamexo_therapy::record::Row) -> std::io::Result<()> {
        self.rows += 1;
        if let (Some(pb), 0) = (&self.status, self.rows % 50) {
            let p = row.pressure.iter().fold(0.0f64, |a, b| a.max(*b));
            pb.set_message(format!(
                "t = {:.2} s, exercise {}, repetition {}: theta_fe {:+.2} deg, theta_ru {:+.2} deg, highest pressure {:.2} bar abs{}{}",
                row.time,
                row.exercise,
                row.repetition,
                row.angle[0].to_degrees(),
                row.angle[1].to_degrees(),
                p / 1e5,
                row.reaction.map_or(String::new(), |r| format!(", supervisor: {}", r.name())),
                if row.missed_deadlines > 0 {
                    format!(", {} missed deadlines", row.missed_deadlines)
                } else {
                    String::new()
                }
            ));
            pb.tick();
        }
        self.inner.row(row)
    }

    fn event(&mut self, event: &LogEvent) -> std::io::Result<()> {
        if let Some(line) = event_line(event) {
            match &self.status {
                Some(pb) => pb.println(line),
                None => crate::console::note!("{line}"),
            }
        }
        self.inner.event(event)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Drop for Live<'_> {
    fn drop(&mut self) {
        if let Some(pb) = &self.status {
            pb.finish_and_clear();
        }
    }
}

/// The files a session writes.
pub(crate) const SESSION_FILES: [&str; 5] = [
    "trace.csv",
    "events.jsonl",
    "summary.json",
    "summary.md",
    "report.html",
];

/// Writes a session's `summary.json`, `summary.md` and `report.html` beside its trace (whose
/// recorder must be closed); returns the summary's text. A report that fails leaves the
/// session's own files as they are, and says so.
pub(crate) fn write_session_summary(
    dir: &std::path::Path,
    log: &SessionLog,
) -> Result<String, Failure> {
    let text = summary_text(log);
    let write =
        |name: &str, body: String| crate::output::write_whole(&dir.join(name), body.as_bytes());
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary_json(log)).expect("JSON") + "\n",
    )?;
    write("summary.md", text.clone())?;
    // the report is drawn from the recorded trace
    if let Err(e) = crate::session_report::write(dir, log, &text, event_line) {
        crate::console::note!("warning: no report.html: {}", e.message);
    }
    Ok(text)
}

/// Runs `pamexo session`: the trace and the events are written while the session runs; SIGINT,
/// SIGTERM and SIGHUP (a closed terminal) command the safe state, the logs are flushed and the
/// exit code is 128 + signal.
pub fn session_command(args: &SessionArgs) -> Result<(), Failure> {
    crate::output::check_dir_target(&args.out, args.force)?;
    let protocol = Protocol::load(&args.protocol).map_err(Failure::input)?;
    warn_if_radial_ulnar(protocol.exercises.iter().map(|e| e.direction));
    // the device file is checked before anything is written
    let device = args
        .device
        .as_deref()
        .map(|d| crate::hardware::load_device(&protocol, d, args.address.as_deref()))
        .transpose()?;
    let stop = crate::cleanup::stop_flag()?;
    // an exercise whose reaction could not stop the wrist inside the limits is refused now
    pamexo_therapy::preflight::preflight_until(&protocol, &*stop).map_err(|e| match e {
        TherapyError::Interrupted(sig) => Failure::code(
            128 + stop.load(Ordering::SeqCst).min(127) as u8,
            format!("interrupted by {sig} during the dry run: nothing moved, nothing was written"),
        ),
        e => Failure::input(format!("{}: {e}", args.protocol)),
    })?;
    let ours: Vec<std::ffi::OsString> = SESSION_FILES.iter().map(|f| (*f).into()).collect();
    crate::output::holds_only(&args.out, &ours, "a session")?;
    // connected and checked before anything is written: a session that never started leaves
    // the folder as it was
    let (mut plant, mut sup): (Box<dyn pamexo_therapy::plant::Plant>, _) = match device {
        None => {
            let (p, s) = pamexo_therapy::session::simulated(&protocol).map_err(Failure::run)?;
            (Box::new(p), s)
        }
        Some(device) => {
            let (p, s) = crate::hardware::connect(&protocol, device)?;
            (Box::new(p), s)
        }
    };
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Failure::run(format!("{}: cannot create: {e}", args.out.display())))?;
    // the session runs now: an earlier session's summary must not sit beside its new logs
    for name in ["summary.json", "summary.md", "report.html"] {
        match std::fs::remove_file(args.out.join(name)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(Failure::run(format!(
                    "{}: {e}",
                    args.out.join(name).display()
                )))
            }
            _ => {}
        }
    }
    let mut rec = FileRecorder::create(&args.out)
        .map_err(|e| Failure::run(format!("{}: {e}", args.out.display())))?;
    for note in pamexo_therapy::realtime::prepare(args.fifo, args.lock_memory, args.cpu).notes {
        crate::console::note!("{note}");
    }
    let log = {
        let mut live = Live::new(&mut rec);
        pamexo_therapy::session::run_on(&protocol, &mut *plant, &mut sup, &mut live, &*stop)
            .map_err(Failure::run)?
    };
    drop(rec);
    match write_session_summary(&args.out, &log) {
        Ok(text) => crate::console::stdout_best_effort(&text),
        // the disk that failed the log fails the summary too: the exit code says so below
        Err(e) if log.write_failed.is_some() => {
            crate::console::note!("warning: no summary: {}", e.message)
        }
        Err(e) => return Err(e),
    }
    if let Some(sig) = &log.interrupted {
        let code = 128 + stop.load(Ordering::SeqCst).min(127) as u8;
        return Err(Failure::code(code, format!("session interrupted by {sig}")));
    }
    if log.unexcused().next().is_some() {
        return Err(Failure::code(crate::EXIT_BREACH, log.verdict()));
    }
    if let Some(cause) = &log.write_failed {
        return Err(Failure::code(
            crate::EXIT_WRITE,
            format!("the session's log could not be written ({cause}): the supervisor tripped and held the safe state"),
        ));
    }
    if let Some(cause) = &log.link_lost {
        return Err(Failure::code(
            crate::EXIT_LINK,
            format!("the link to the device failed: {cause}"),
        ));
    }
    Ok(())
}
