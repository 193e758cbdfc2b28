//! The console's store: the patients (their profiles, as the profile files write them), the
//! requests and their plans, the protocols made from plans, and the index of sessions. A
//! session's trace and events stay files in its folder; the store points at the folder.
//!
//! The routes see the store only through the [`Store`] trait; [`sqlite::SqliteStore`] is the
//! one the console opens. Another database (a clinic's server) is another implementation of
//! the trait, and no route changes.

pub mod sqlite;

pub use sqlite::SqliteStore;

use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// A store error, in words (the file and what failed).
#[derive(Debug)]
pub struct StoreError(pub String);

impl std::fmt::Display for StoreError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

pub type Result<T> = std::result::Result<T, StoreError>;

/// Seconds since 1970.
pub fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// How a session ended, from its summary (`summary.json`): the index's status.
pub fn status_of(summary: &Value) -> &'static str {
    if summary["unexcused_breaches"].as_u64().unwrap_or(0) > 0 {
        "breached"
    } else if !summary["link_lost"].is_null() {
        "link_lost"
    } else if !summary["interrupted"].is_null() {
        "stopped"
    } else if !summary["trip"].is_null() {
        "tripped"
    } else {
        "completed"
    }
}

/// A patient as the store holds it.
#[derive(Debug, Clone)]
pub struct PatientRow {
    pub id: i64,
    pub name: String,
    pub profile: String,
}

/// A stored plan.
#[derive(Debug, Clone)]
pub struct PlanRow {
    pub patient: i64,
    /// The request's fields, as the request file's `[request]` table.
    pub request: Value,
    /// The profile it was planned for (the profile file's text).
    pub profile: String,
    pub feasible: bool,
    pub answer: Value,
}

/// A session's index entry.
#[derive(Debug, Clone)]
pub struct SessionRow {
    pub id: i64,
    pub patient_id: Option<i64>,
    pub folder: PathBuf,
    pub plant: String,
    pub started: f64,
    pub ended: Option<f64>,
    pub status: String,
    pub verdict: Option<String>,
    pub summary: Option<Value>,
}

/// One entry of the audit log: who did what, when (seconds since 1970).
#[derive(Debug, Clone)]
pub struct AuditRow {
    pub id: i64,
    pub time: f64,
    /// The operator's name as the page gave it ("" when none was given).
    pub who: String,
    pub action: String,
    pub detail: String,
}

/// What the console keeps: patients, requests and their plans, protocols, and the index of
/// sessions (whose trace and events stay files in their folders). Every method is one short
/// transaction; a failure names the store and what failed.
pub trait Store: Send {
    /// The schema version of the file.
    fn version(&self) -> Result<usize>;

    /// Every patient, by name.
    fn patients(&self) -> Result<Vec<PatientRow>>;

    /// One patient.
    fn patient(&self, id: i64) -> Result<Option<PatientRow>>;

    /// The patient named `name`.
    fn patient_named(&self, name: &str) -> Result<Option<i64>>;

    /// Adds a patient (a checked profile's text); a name already taken is an error that says so.
    fn add_patient(&self, name: &str, profile: &str) -> Result<i64>;

    /// Replaces a patient's profile (plans and protocols keep the profile they were made for).
    fn update_patient(&self, id: i64, name: &str, profile: &str) -> Result<bool>;

    /// Stores a request and the planner's answer for it (with the profile it was made for).
    fn add_plan(
        &self,
        patient: i64,
        request: &Value,
        profile: &str,
        feasible: bool,
        answer: &Value,
        page: &str,
    ) -> Result<i64>;

    /// A plan.
    fn plan(&self, id: i64) -> Result<Option<PlanRow>>;

    /// A plan's page (its figure).
    fn plan_page(&self, id: i64) -> Result<Option<String>>;

    /// Stores a protocol (its TOML, whose profile is `patient.toml` beside it) made from a plan.
    fn add_protocol(&self, patient: i64, plan: i64, profile: &str, protocol: &str) -> Result<i64>;

    /// A protocol: (patient, profile text, protocol text).
    fn protocol(&self, id: i64) -> Result<Option<(i64, String, String)>>;

    /// A patient's protocols, newest first: (id, protocol text, created).
    fn protocols(&self, patient: i64) -> Result<Vec<(i64, String, f64)>>;

    /// Indexes a session that starts now (status `running`).
    fn start_session(
        &self,
        patient: Option<i64>,
        protocol: Option<i64>,
        folder: &Path,
        plant: &str,
    ) -> Result<i64>;

    /// Records a session's end.
    fn end_session(&self, id: i64, status: &str, verdict: &str, summary: &Value) -> Result<()>;

    /// One session.
    fn session(&self, id: i64) -> Result<Option<SessionRow>>;

    /// A patient's sessions (or, with `None`, those of no patient), oldest first.
    fn sessions(&self, patient: Option<i64>) -> Result<Vec<SessionRow>>;

    /// Whether a folder is indexed already.
    fn has_folder(&self, folder: &Path) -> Result<bool>;

    /// Indexes a finished session folder written by `pamexo session` (or by the console).
    fn import_session(
        &self,
        patient: Option<i64>,
        folder: &Path,
        started: f64,
        status: &str,
        verdict: &str,
        summary: &Value,
    ) -> Result<i64>;

    /// Appends an entry to the audit log (append-only: no entry is changed or removed).
    fn audit(&self, who: &str, action: &str, detail: &str) -> Result<()>;

    /// The audit log, oldest first.
    fn audit_log(&self) -> Result<Vec<AuditRow>>;

    /// Archives a patient: out of the lists, its records kept (and its name taken). False when
    /// there is no such patient or it is archived already.
    fn archive_patient(&self, id: i64) -> Result<bool>;

    /// Archives a protocol: out of the patient's list and not startable, its record kept.
    fn archive_protocol(&self, id: i64) -> Result<bool>;

    /// Whether a protocol is archived (false for none).
    fn protocol_archived(&self, id: i64) -> Result<bool>;
}

/// A session row as the pages take it.
pub fn session_json(s: &SessionRow) -> Value {
    json!({
        "id": s.id,
        "patient_id": s.patient_id,
        "plant": s.plant,
        "started": s.started,
        "ended": s.ended,
        "status": s.status,
        "verdict": s.verdict,
        "summary": s.summary,
    })
}
