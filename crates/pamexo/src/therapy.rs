//! `pamexo plan` and `pamexo session`.

use crate::output::Outputs;
use crate::Failure;
use pamexo_therapy::planner::{Answer, Direction, Request};
use pamexo_therapy::preflight::plan;
use pamexo_therapy::record::{FileRecorder, LogEvent};
use pamexo_therapy::session::Protocol;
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

/// Writes the plan's page beside `out` (the path `--out` named), and says where.
fn write_page(out: &std::path::Path, html: &str) -> Result<(), Failure> {
    let path = pamexo_console::plan_page::page_path(out);
    crate::output::write_whole(&path, html.as_bytes())?;
    crate::console::note!("the closest plan drawn in {}", path.display());
    Ok(())
}

/// Runs `pamexo plan`.
pub fn plan_command(args: &PlanArgs) -> Result<(), Failure> {
    if let Some(o) = &args.out {
        let page = pamexo_console::plan_page::page_path(o);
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
            json!({"patient": profile.name, "feasible": true, "plans": plans.iter().map(|p| pamexo_console::records::plan_json(p, request.direction)).collect::<Vec<_>>()})
        }
        Answer::Infeasible { reason, closest } => {
            // said once, on stderr, and no plan file: there is no plan to write; the page
            // draws the closest plan and what it reaches beside what was asked
            crate::console::stdout_best_effort(&s);
            if let (Some(o), Some(c)) = (&args.out, closest) {
                let html = pamexo_console::plan_page::page(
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
        let html = pamexo_console::plan_page::page(&profile, &request, plans, None)?;
        let mut out = Outputs::default();
        out.stage(o, |w| {
            serde_json::to_writer_pretty(&mut *w, &json)?;
            writeln!(w)
        })?;
        out.stage(&pamexo_console::plan_page::page_path(o), |w| {
            w.write_all(html.as_bytes())
        })?;
        out.commit()?;
    }
    crate::console::stdout(&s)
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
        if let Some(line) = pamexo_console::records::event_line(event) {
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
        .map(|d| {
            pamexo_hil::attach::load_device(&protocol, d, args.address.as_deref())
                .map_err(crate::hardware::attach_failure)
        })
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
    let ours: Vec<std::ffi::OsString> = pamexo_console::records::SESSION_FILES
        .iter()
        .map(|f| (*f).into())
        .collect();
    crate::output::holds_only(&args.out, &ours, "a session")?;
    // connected and checked before anything is written: a session that never started leaves
    // the folder as it was
    let (mut plant, mut sup): (Box<dyn pamexo_therapy::plant::Plant>, _) = match device {
        None => {
            let (p, s) = pamexo_therapy::session::simulated(&protocol).map_err(Failure::run)?;
            (Box::new(p), s)
        }
        Some(device) => {
            let (p, s) =
                pamexo_hil::attach::connect(&protocol, device, &|n| crate::console::note!("{n}"))
                    .map_err(crate::hardware::attach_failure)?;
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
    match pamexo_console::records::write_session_summary(&args.out, &log) {
        Ok(text) => crate::console::stdout_best_effort(&text),
        // the disk that failed the log fails the summary too: the exit code says so below
        Err(e) if log.write_failed.is_some() => {
            crate::console::note!("warning: no summary: {}", e.message)
        }
        Err(e) => return Err(e.into()),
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
