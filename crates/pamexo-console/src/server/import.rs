//! `pamexo import`: indexes session folders written by `pamexo session` in the console's
//! store, in place (the folders are not copied or changed). The patient is the one the summary
//! names when the store has them, else the folder's `patient.toml`, else a built-in profile of
//! that name, which is then added; a folder with no summary (a killed session) is indexed as
//! `incomplete`.

use super::store::{SqliteStore, Store};
use crate::Error;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// The patient of an imported session: found by name, or added from the folder's profile or a
/// built-in one.
fn patient_of(store: &dyn Store, folder: &Path, name: Option<&str>) -> Result<Option<i64>, Error> {
    let Some(name) = name else { return Ok(None) };
    if let Some(id) = store.patient_named(name).map_err(|e| Error::run(e.0))? {
        return Ok(Some(id));
    }
    let text = std::fs::read_to_string(folder.join("patient.toml"))
        .ok()
        .or_else(|| pamexo_therapy::profile::builtin(name).map(str::to_string));
    match text {
        Some(t)
            if pamexo_therapy::profile::Profile::parse(&t, "profile")
                .is_ok_and(|p| p.name == name) =>
        {
            store
                .add_patient(name, &t)
                .map(Some)
                .map_err(|e| Error::run(e.0))
        }
        _ => Ok(None),
    }
}

/// Imports one folder (a session folder: [`import_command`] checked them all); returns what
/// it did, in words.
fn import_one(store: &dyn Store, folder: &Path) -> Result<String, Error> {
    let folder = folder
        .canonicalize()
        .map_err(|e| Error::input(format!("{}: {e}", folder.display())))?;
    if store.has_folder(&folder).map_err(|e| Error::run(e.0))? {
        return Ok(format!("{}: indexed already", folder.display()));
    }
    let summary: Option<Value> = std::fs::read_to_string(folder.join("summary.json"))
        .ok()
        .map(|t| {
            serde_json::from_str(&t).map_err(|e| {
                Error::input(format!("{}: {e}", folder.join("summary.json").display()))
            })
        })
        .transpose()?;
    // when the session ran: its summary says so; a folder without one (a killed session) is
    // dated by its trace's last write, which a copy keeps when it keeps times (`cp -p`)
    let started = summary
        .as_ref()
        .and_then(|s| s["started_utc_s"].as_f64())
        .unwrap_or_else(|| {
            std::fs::metadata(folder.join("trace.csv"))
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0.0, |d| d.as_secs_f64())
        });
    let (status, verdict, summary) = match summary {
        Some(s) => (
            super::store::status_of(&s),
            s["verdict"].as_str().unwrap_or("").to_string(),
            s,
        ),
        None => (
            "incomplete",
            "no summary: the session did not end normally; its trace and events are as recorded"
                .to_string(),
            json!(null),
        ),
    };
    let patient = patient_of(store, &folder, summary["patient"].as_str())?;
    let id = store
        .import_session(patient, &folder, started, status, &verdict, &summary)
        .map_err(|e| Error::run(e.0))?;
    Ok(format!("{}: session {id} ({status})", folder.display()))
}

/// Indexes `folders` in the store of the console's folder `data` (`pamexo import`): every
/// folder is checked before any is indexed. Returns one line per folder, naming its session.
pub fn import(folders: &[PathBuf], data: &Path) -> Result<String, Error> {
    let store = SqliteStore::open(data).map_err(|e| Error::run(e.0))?;
    for f in folders {
        if !f.join("trace.csv").is_file() || !f.join("events.jsonl").is_file() {
            return Err(Error::input(format!(
                "{}: not a session folder (expected trace.csv and events.jsonl in it); nothing imported",
                f.display()
            )));
        }
    }
    let mut out = String::new();
    for f in folders {
        out.push_str(&import_one(&store, f)?);
        out.push('\n');
    }
    Ok(out)
}
