//! Starting a console session: its folder (the protocol and the patient's profile it runs,
//! beside the files every session writes), the checks of `pamexo session` (the protocol, the
//! preflight, the device), the store's index entry, and the thread that runs the control loop
//! and writes the summary when it ends.

use super::live::{LiveRecorder, Watch};
use super::App;
use crate::Error;
use pamexo_therapy::plant::Plant;
use pamexo_therapy::record::FileRecorder;
use pamexo_therapy::session::{Pacing, Protocol};
use pamexo_therapy::supervisor::Supervisor;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The session in progress.
pub struct Current {
    pub id: i64,
    pub watch: Arc<Watch>,
    /// The connection that started it (its heartbeat keeps it going).
    pub operator: u64,
    pub thread: Option<std::thread::JoinHandle<()>>,
    pub ended: bool,
}

/// Checks the device file at start-up against the shipped protocol's plant.
pub fn check_device(device: &str, address: Option<&str>) -> Result<(), Error> {
    let p = Protocol::load("example").map_err(Error::run)?;
    pamexo_hil::attach::load_device(&p, device, address)?;
    Ok(())
}

/// A new session folder under `DATA/sessions`, named by the time and the protocol.
fn new_folder(data: &Path, protocol: i64) -> Result<PathBuf, String> {
    let base = data.join("sessions");
    std::fs::create_dir_all(&base)
        .map_err(|e| format!("{}: cannot create: {e}", base.display()))?;
    let t = super::store::now() as u64;
    for k in 0..1000 {
        let dir = base.join(format!("{t}-protocol{protocol}-{k}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(format!("{}: cannot create: {e}", dir.display())),
        }
    }
    Err(format!("{}: no free folder name", base.display()))
}

/// The plant and supervisor of a session: the simulated plant, or the configured device.
fn plant_for(
    app: &App,
    protocol: &Protocol,
) -> Result<(Box<dyn Plant + Send>, Supervisor), String> {
    match &app.device {
        None => {
            let (p, s) = pamexo_therapy::session::simulated(protocol).map_err(|e| e.to_string())?;
            Ok((Box::new(p), s))
        }
        Some((d, a)) => {
            let dev = pamexo_hil::attach::load_device(protocol, d, a.as_deref())
                .map_err(|e| e.to_string())?;
            let (p, s) = pamexo_hil::attach::connect(protocol, dev, &|n| crate::note!("{n}"))
                .map_err(|e| e.to_string())?;
            Ok((Box::new(p), s))
        }
    }
}

/// Reads a stored protocol into a new session folder (its `protocol.toml`, and as the
/// `patient.toml` it names the patient's profile as it is now) and checks it as `pamexo
/// session` does; returns what changed in the profile since the protocol was made. The
/// console's sessions are paced by the clock.
fn prepare(app: &App, protocol_id: i64) -> Result<(i64, Protocol, PathBuf, Vec<String>), String> {
    let (patient, made_for, text) = app
        .db()
        .protocol(protocol_id)
        .map_err(|e| e.0)?
        .ok_or_else(|| format!("protocol {protocol_id}: no such protocol"))?;
    if app.db().protocol_archived(protocol_id).map_err(|e| e.0)? {
        return Err(format!(
            "protocol {protocol_id} is archived: it is kept for the records and no longer runs"
        ));
    }
    // a session runs against the patient's limits as they are now, not as they were when the
    // protocol was made: the protocol is checked (its requests planned again) against them
    let profile = app
        .db()
        .patient(patient)
        .map_err(|e| e.0)?
        .ok_or_else(|| format!("protocol {protocol_id}: its patient {patient} is gone"))?
        .profile;
    let changed = limit_changes(&made_for, &profile);
    let folder = new_folder(&app.data, protocol_id)?;
    let write = |name: &str, body: &str| {
        std::fs::write(folder.join(name), body)
            .map_err(|e| format!("{}: {e}", folder.join(name).display()))
    };
    write("patient.toml", &profile)?;
    write("protocol.toml", &text)?;
    let origin = folder.join("protocol.toml");
    let checked =
        Protocol::parse(&text, &origin.to_string_lossy(), Some(&folder)).and_then(|mut p| {
            p.pacing = Pacing::Realtime;
            pamexo_therapy::preflight::preflight(&p).map(|_| p)
        });
    match checked {
        Ok(p) => Ok((patient, p, folder, changed)),
        Err(e) => {
            // nothing ran: the folder goes
            let _ = std::fs::remove_dir_all(&folder);
            if changed.is_empty() {
                return Err(e.to_string());
            }
            Err(format!(
                "the patient's limits changed since this protocol was made ({}), and it does not fit them as they are now: {e}; plan it again for the current limits",
                changed.join(", ")
            ))
        }
    }
}

/// What changed between the profile a protocol was made for and the patient's profile now, in
/// words (empty when nothing did, or when the old text no longer parses).
fn limit_changes(made_for: &str, now: &str) -> Vec<String> {
    let parse = |t: &str| pamexo_therapy::Profile::parse(t, "patient.toml").ok();
    match (parse(made_for), parse(now)) {
        (Some(a), Some(b)) => a.changes_to(&b),
        _ => Vec::new(),
    }
}

/// Starts a stored protocol for the operator connection `operator`; returns the session's id.
/// One session runs at a time (one plant).
pub fn start(app: &Arc<App>, protocol_id: i64, operator: u64, who: &str) -> Result<i64, String> {
    use std::sync::atomic::Ordering;
    if app.running_id().is_some() {
        return Err("a session is running: one runs at a time".into());
    }
    if app.starting.swap(true, Ordering::SeqCst) {
        return Err("a start is being checked: one runs at a time".into());
    }
    app.cancel_start.store(false, Ordering::SeqCst);
    let checked = prepare(app, protocol_id).and_then(|(patient, protocol, folder, changed)| {
        let plant = plant_for(app, &protocol);
        // an emergency stop during the checks cancels the start: nothing moves
        let plant = plant.and_then(|p| {
            if app.cancel_start.load(Ordering::SeqCst) {
                Err(
                    "the start was cancelled by an emergency stop pressed while it was checked"
                        .to_string(),
                )
            } else {
                Ok(p)
            }
        });
        match plant {
            Ok(p) => Ok((patient, protocol, folder, changed, p)),
            Err(e) => {
                let _ = std::fs::remove_dir_all(&folder);
                Err(e)
            }
        }
    });
    let started = checked.and_then(|(patient, protocol, folder, changed, (plant, sup))| {
        launch(
            app,
            protocol_id,
            operator,
            who,
            (patient, protocol, folder, changed),
            (plant, sup),
        )
    });
    app.starting.store(false, Ordering::SeqCst);
    started
}

/// The checked session's index entry, its `started` message and its thread.
fn launch(
    app: &Arc<App>,
    protocol_id: i64,
    operator: u64,
    who: &str,
    (patient, protocol, folder, changed): (i64, Protocol, PathBuf, Vec<String>),
    (plant, sup): (Box<dyn Plant + Send>, Supervisor),
) -> Result<i64, String> {
    let id = app
        .db()
        .start_session(Some(patient), Some(protocol_id), &folder, &app.plant_name())
        .map_err(|e| e.0)?;
    app.audit(
        who,
        "start",
        &format!("session {id}: protocol {protocol_id}, patient {patient}"),
    );
    let watch = Arc::new(Watch::new(Arc::clone(&app.signal), app.heartbeat));
    watch.beat();
    app.hub.start(
        json!({"type": "started", "session": id, "patient": patient, "operator": operator,
               "period_ms": protocol.period * 1e3, "duration_s": protocol.duration(),
               "profile": super::view::profile_json(&protocol.profile),
               "limits_changed": changed})
        .to_string(),
    );
    let thread = {
        let (app, watch) = (Arc::clone(app), Arc::clone(&watch));
        std::thread::Builder::new()
            .name(format!("session-{id}"))
            .spawn(move || run_thread(&app, id, protocol, plant, sup, &folder, &watch))
            .map_err(|e| format!("cannot start the session's thread: {e}"))?
    };
    let mut current = app.current();
    *current = Some(Current {
        id,
        watch: Arc::clone(&watch),
        operator,
        thread: Some(thread),
        ended: false,
    });
    // a stop that came between the checks and now (it set the flag under this lock)
    if app.cancel_start.load(std::sync::atomic::Ordering::SeqCst) {
        watch.emergency_stop();
    }
    Ok(id)
}

/// The session's thread: the control loop, then the summary, the index and the pages told.
fn run_thread(
    app: &App,
    id: i64,
    protocol: Protocol,
    mut plant: Box<dyn Plant + Send>,
    mut sup: Supervisor,
    folder: &Path,
    watch: &Watch,
) {
    // this thread only: the server's other threads keep their priority
    for note in pamexo_therapy::realtime::prepare(app.realtime.0, false, app.realtime.1).notes {
        crate::note!("session {id}: {note}");
    }
    let result = FileRecorder::create(folder)
        .map_err(|e| format!("{}: {e}", folder.display()))
        .and_then(|mut rec| {
            let log = {
                let mut live = LiveRecorder::new(&mut rec, &app.hub, id, protocol.period);
                pamexo_therapy::session::run_on(&protocol, &mut *plant, &mut sup, &mut live, watch)
                    .map_err(|e| e.to_string())?
            };
            drop(rec);
            crate::records::write_session_summary(folder, &log).map_err(|f| f.message)?;
            Ok(log)
        });
    let (status, verdict, summary) = match &result {
        Ok(log) => {
            let summary = crate::records::summary_json(log);
            (super::store::status_of(&summary), log.verdict(), summary)
        }
        Err(e) => ("failed", e.clone(), json!({"error": e})),
    };
    if let Err(e) = app.db().end_session(id, status, &verdict, &summary) {
        crate::note!("warning: session {id}: {e}");
    }
    app.hub.send(
        json!({"type": "ended", "session": id, "status": status, "verdict": verdict}).to_string(),
        true,
    );
    if let Some(c) = app.current().as_mut().filter(|c| c.id == id) {
        c.ended = true;
    }
}
