//! The console's store in one SQLite file (`DATA/pamexo.sqlite`, WAL journal, full
//! synchronous writes). The schema is versioned by `PRAGMA user_version`; its migrations take
//! an older file to the present one.

use super::{now, AuditRow, PatientRow, PlanRow, Result, SessionRow, Store, StoreError};
use rusqlite::{params, Connection, OptionalExtension};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The schema, one migration per version (version = index + 1).
const MIGRATIONS: &[&str] = &[
    "
CREATE TABLE patients (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    profile TEXT NOT NULL,
    created REAL NOT NULL,
    updated REAL NOT NULL
);
CREATE TABLE requests (
    id INTEGER PRIMARY KEY,
    patient_id INTEGER NOT NULL REFERENCES patients(id),
    request TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE plans (
    id INTEGER PRIMARY KEY,
    request_id INTEGER NOT NULL REFERENCES requests(id),
    profile TEXT NOT NULL,
    feasible INTEGER NOT NULL,
    answer TEXT NOT NULL,
    page TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE protocols (
    id INTEGER PRIMARY KEY,
    patient_id INTEGER NOT NULL REFERENCES patients(id),
    plan_id INTEGER REFERENCES plans(id),
    profile TEXT NOT NULL,
    protocol TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    patient_id INTEGER REFERENCES patients(id),
    protocol_id INTEGER REFERENCES protocols(id),
    folder TEXT NOT NULL UNIQUE,
    plant TEXT NOT NULL,
    started REAL NOT NULL,
    ended REAL,
    status TEXT NOT NULL,
    verdict TEXT,
    summary TEXT
);
CREATE INDEX sessions_by_patient ON sessions(patient_id, started);
",
    "
CREATE TABLE audit (
    id INTEGER PRIMARY KEY,
    time REAL NOT NULL,
    who TEXT NOT NULL,
    action TEXT NOT NULL,
    detail TEXT NOT NULL
);
CREATE TRIGGER audit_is_append_only_update BEFORE UPDATE ON audit
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
CREATE TRIGGER audit_is_append_only_delete BEFORE DELETE ON audit
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
",
    "
ALTER TABLE patients ADD COLUMN archived REAL;
ALTER TABLE protocols ADD COLUMN archived REAL;
",
];

fn db(e: rusqlite::Error) -> StoreError {
    StoreError(format!("the store: {e}"))
}

fn patient_of(r: &rusqlite::Row<'_>) -> rusqlite::Result<PatientRow> {
    Ok(PatientRow {
        id: r.get(0)?,
        name: r.get(1)?,
        profile: r.get(2)?,
    })
}

/// The store in one SQLite file, open.
pub struct SqliteStore {
    conn: Connection,
    path: PathBuf,
}

impl SqliteStore {
    /// Opens (or creates) `DATA/pamexo.sqlite` and migrates it. A store from a newer pamexo is
    /// refused, not changed. Sessions left `running` by a server that died are marked `lost`.
    pub fn open(data: &Path) -> Result<Self> {
        std::fs::create_dir_all(data)
            .map_err(|e| StoreError(format!("{}: cannot create: {e}", data.display())))?;
        let path = data.join("pamexo.sqlite");
        let conn = Connection::open(&path)
            .map_err(|e| StoreError(format!("{}: cannot open: {e}", path.display())))?;
        let at = |e: rusqlite::Error| StoreError(format!("{}: {e}", path.display()));
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(at)?;
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(at)?;
        conn.pragma_update(None, "foreign_keys", "ON").map_err(at)?;
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(at)?;
        let mut store = SqliteStore { conn, path };
        store.migrate()?;
        store
            .conn
            .execute(
                "UPDATE sessions SET status = 'lost', verdict = 'the server stopped before the session ended: the trace and events up to then are in its folder' WHERE status = 'running'",
                [],
            )
            .map_err(db)?;
        Ok(store)
    }

    fn migrate(&mut self) -> Result<()> {
        let v = self.version()?;
        if v > MIGRATIONS.len() {
            return Err(StoreError(format!(
                "{}: schema version {v}, newer than this pamexo's {}: refusing to change it",
                self.path.display(),
                MIGRATIONS.len()
            )));
        }
        for (i, sql) in MIGRATIONS.iter().enumerate().skip(v) {
            let tx = self.conn.transaction().map_err(db)?;
            tx.execute_batch(sql).map_err(db)?;
            tx.pragma_update(None, "user_version", (i + 1) as i64)
                .map_err(db)?;
            tx.commit().map_err(db)?;
        }
        Ok(())
    }

    fn session_of(r: &rusqlite::Row<'_>) -> rusqlite::Result<SessionRow> {
        let summary: Option<String> = r.get(8)?;
        Ok(SessionRow {
            id: r.get(0)?,
            patient_id: r.get(1)?,
            folder: PathBuf::from(r.get::<_, String>(2)?),
            plant: r.get(3)?,
            started: r.get(4)?,
            ended: r.get(5)?,
            status: r.get(6)?,
            verdict: r.get(7)?,
            summary: summary.and_then(|s| serde_json::from_str(&s).ok()),
        })
    }

    const SESSION_COLUMNS: &'static str =
        "id, patient_id, folder, plant, started, ended, status, verdict, summary";
}

impl SqliteStore {
    /// Marks row `id` of `table` (one of this file's names) archived now; false when it is not
    /// there or archived already.
    fn archive(&self, table: &str, id: i64) -> Result<bool> {
        let n = self
            .conn
            .execute(
                &format!("UPDATE {table} SET archived = ?2 WHERE id = ?1 AND archived IS NULL"),
                params![id, now()],
            )
            .map_err(db)?;
        Ok(n == 1)
    }
}

impl Store for SqliteStore {
    fn version(&self) -> Result<usize> {
        self.conn
            .pragma_query_value(None, "user_version", |r| r.get::<_, i64>(0))
            .map(|v| v as usize)
            .map_err(db)
    }

    fn patients(&self) -> Result<Vec<PatientRow>> {
        let mut q = self
            .conn
            .prepare("SELECT id, name, profile FROM patients WHERE archived IS NULL ORDER BY name")
            .map_err(db)?;
        let rows = q.query_map([], patient_of).map_err(db)?;
        rows.collect::<std::result::Result<_, _>>().map_err(db)
    }

    fn patient(&self, id: i64) -> Result<Option<PatientRow>> {
        self.conn
            .query_row(
                "SELECT id, name, profile FROM patients WHERE id = ?1",
                [id],
                patient_of,
            )
            .optional()
            .map_err(db)
    }

    fn patient_named(&self, name: &str) -> Result<Option<i64>> {
        self.conn
            .query_row("SELECT id FROM patients WHERE name = ?1", [name], |r| {
                r.get(0)
            })
            .optional()
            .map_err(db)
    }

    fn add_patient(&self, name: &str, profile: &str) -> Result<i64> {
        if self.patient_named(name)?.is_some() {
            return Err(StoreError(format!(
                "patient.name = {name:?}: a patient of that name exists (perhaps archived: archived patients keep their names and records); choose another name"
            )));
        }
        let t = now();
        self.conn
            .execute(
                "INSERT INTO patients (name, profile, created, updated) VALUES (?1, ?2, ?3, ?3)",
                params![name, profile, t],
            )
            .map_err(db)?;
        Ok(self.conn.last_insert_rowid())
    }

    fn update_patient(&self, id: i64, name: &str, profile: &str) -> Result<bool> {
        if let Some(other) = self.patient_named(name)? {
            if other != id {
                return Err(StoreError(format!(
                    "patient.name = {name:?}: another patient has that name; choose another name"
                )));
            }
        }
        let n = self
            .conn
            .execute(
                "UPDATE patients SET name = ?2, profile = ?3, updated = ?4 WHERE id = ?1",
                params![id, name, profile, now()],
            )
            .map_err(db)?;
        Ok(n == 1)
    }

    fn add_plan(
        &self,
        patient: i64,
        request: &Value,
        profile: &str,
        feasible: bool,
        answer: &Value,
        page: &str,
    ) -> Result<i64> {
        let t = now();
        let tx = self.conn.unchecked_transaction().map_err(db)?;
        tx.execute(
            "INSERT INTO requests (patient_id, request, created) VALUES (?1, ?2, ?3)",
            params![patient, request.to_string(), t],
        )
        .map_err(db)?;
        let request_id = tx.last_insert_rowid();
        tx.execute(
            "INSERT INTO plans (request_id, profile, feasible, answer, page, created) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![request_id, profile, feasible, answer.to_string(), page, t],
        )
        .map_err(db)?;
        let id = tx.last_insert_rowid();
        tx.commit().map_err(db)?;
        Ok(id)
    }

    fn plan(&self, id: i64) -> Result<Option<PlanRow>> {
        let json = |t: String| serde_json::from_str(&t).unwrap_or(Value::Null);
        self.conn
            .query_row(
                "SELECT r.patient_id, r.request, p.profile, p.feasible, p.answer FROM plans p JOIN requests r ON r.id = p.request_id WHERE p.id = ?1",
                [id],
                |r| {
                    Ok(PlanRow {
                        patient: r.get(0)?,
                        request: json(r.get(1)?),
                        profile: r.get(2)?,
                        feasible: r.get(3)?,
                        answer: json(r.get(4)?),
                    })
                },
            )
            .optional()
            .map_err(db)
    }

    fn plan_page(&self, id: i64) -> Result<Option<String>> {
        self.conn
            .query_row("SELECT page FROM plans WHERE id = ?1", [id], |r| r.get(0))
            .optional()
            .map_err(db)
    }

    fn add_protocol(&self, patient: i64, plan: i64, profile: &str, protocol: &str) -> Result<i64> {
        self.conn
            .execute(
                "INSERT INTO protocols (patient_id, plan_id, profile, protocol, created) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![patient, plan, profile, protocol, now()],
            )
            .map_err(db)?;
        Ok(self.conn.last_insert_rowid())
    }

    fn protocol(&self, id: i64) -> Result<Option<(i64, String, String)>> {
        self.conn
            .query_row(
                "SELECT patient_id, profile, protocol FROM protocols WHERE id = ?1",
                [id],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .optional()
            .map_err(db)
    }

    fn protocols(&self, patient: i64) -> Result<Vec<(i64, String, f64)>> {
        let mut q = self
            .conn
            .prepare("SELECT id, protocol, created FROM protocols WHERE patient_id = ?1 AND archived IS NULL ORDER BY id DESC")
            .map_err(db)?;
        let rows = q
            .query_map([patient], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
            .map_err(db)?;
        rows.collect::<std::result::Result<_, _>>().map_err(db)
    }

    fn start_session(
        &self,
        patient: Option<i64>,
        protocol: Option<i64>,
        folder: &Path,
        plant: &str,
    ) -> Result<i64> {
        self.conn
            .execute(
                "INSERT INTO sessions (patient_id, protocol_id, folder, plant, started, status) VALUES (?1, ?2, ?3, ?4, ?5, 'running')",
                params![patient, protocol, folder.to_string_lossy(), plant, now()],
            )
            .map_err(db)?;
        Ok(self.conn.last_insert_rowid())
    }

    fn end_session(&self, id: i64, status: &str, verdict: &str, summary: &Value) -> Result<()> {
        self.conn
            .execute(
                "UPDATE sessions SET ended = ?2, status = ?3, verdict = ?4, summary = ?5 WHERE id = ?1",
                params![id, now(), status, verdict, summary.to_string()],
            )
            .map_err(db)?;
        Ok(())
    }

    fn session(&self, id: i64) -> Result<Option<SessionRow>> {
        self.conn
            .query_row(
                &format!(
                    "SELECT {} FROM sessions WHERE id = ?1",
                    Self::SESSION_COLUMNS
                ),
                [id],
                Self::session_of,
            )
            .optional()
            .map_err(db)
    }

    fn sessions(&self, patient: Option<i64>) -> Result<Vec<SessionRow>> {
        let mut q = self
            .conn
            .prepare(&format!(
                "SELECT {} FROM sessions WHERE patient_id IS ?1 ORDER BY started, id",
                Self::SESSION_COLUMNS
            ))
            .map_err(db)?;
        let rows = q.query_map([patient], Self::session_of).map_err(db)?;
        rows.collect::<std::result::Result<_, _>>().map_err(db)
    }

    fn has_folder(&self, folder: &Path) -> Result<bool> {
        self.conn
            .query_row(
                "SELECT 1 FROM sessions WHERE folder = ?1",
                [folder.to_string_lossy()],
                |_| Ok(()),
            )
            .optional()
            .map(|o| o.is_some())
            .map_err(db)
    }

    fn import_session(
        &self,
        patient: Option<i64>,
        folder: &Path,
        started: f64,
        status: &str,
        verdict: &str,
        summary: &Value,
    ) -> Result<i64> {
        self.conn
            .execute(
                "INSERT INTO sessions (patient_id, folder, plant, started, ended, status, verdict, summary) VALUES (?1, ?2, 'imported', ?3, ?3, ?4, ?5, ?6)",
                params![patient, folder.to_string_lossy(), started, status, verdict, summary.to_string()],
            )
            .map_err(db)?;
        Ok(self.conn.last_insert_rowid())
    }

    fn audit(&self, who: &str, action: &str, detail: &str) -> Result<()> {
        self.conn
            .execute(
                "INSERT INTO audit (time, who, action, detail) VALUES (?1, ?2, ?3, ?4)",
                params![now(), who, action, detail],
            )
            .map_err(db)?;
        Ok(())
    }

    fn audit_log(&self) -> Result<Vec<AuditRow>> {
        let mut q = self
            .conn
            .prepare("SELECT id, time, who, action, detail FROM audit ORDER BY id")
            .map_err(db)?;
        let rows = q
            .query_map([], |r| {
                Ok(AuditRow {
                    id: r.get(0)?,
                    time: r.get(1)?,
                    who: r.get(2)?,
                    action: r.get(3)?,
                    detail: r.get(4)?,
                })
            })
            .map_err(db)?;
        rows.collect::<std::result::Result<_, _>>().map_err(db)
    }

    fn archive_patient(&self, id: i64) -> Result<bool> {
        self.archive("patients", id)
    }

    fn archive_protocol(&self, id: i64) -> Result<bool> {
        self.archive("protocols", id)
    }

    fn protocol_archived(&self, id: i64) -> Result<bool> {
        self.conn
            .query_row(
                "SELECT archived IS NOT NULL FROM protocols WHERE id = ?1",
                [id],
                |r| r.get(0),
            )
            .optional()
            .map(|o| o.unwrap_or(false))
            .map_err(db)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_store_migrates_once_and_keeps_what_it_holds() {
        let dir = tempfile::tempdir().unwrap();
        let id = {
            let s = SqliteStore::open(dir.path()).unwrap();
            assert_eq!(s.version().unwrap(), MIGRATIONS.len());
            s.add_patient("p1", "[patient]").unwrap()
        };
        let s = SqliteStore::open(dir.path()).unwrap();
        assert_eq!(s.patient(id).unwrap().unwrap().name, "p1");
        let e = s.add_patient("p1", "x").unwrap_err().0;
        assert!(e.contains("patient.name") && e.contains("exists"), "{e}");
    }

    #[test]
    fn a_newer_store_is_refused_unchanged() {
        let dir = tempfile::tempdir().unwrap();
        drop(SqliteStore::open(dir.path()).unwrap());
        let c = Connection::open(dir.path().join("pamexo.sqlite")).unwrap();
        c.pragma_update(None, "user_version", 99).unwrap();
        drop(c);
        let e = SqliteStore::open(dir.path()).err().unwrap().0;
        assert!(e.contains("schema version 99"), "{e}");
    }

    #[test]
    fn a_running_session_left_by_a_dead_server_is_marked_lost() {
        let dir = tempfile::tempdir().unwrap();
        let id = {
            let s = SqliteStore::open(dir.path()).unwrap();
            s.start_session(None, None, &dir.path().join("s1"), "simulated")
                .unwrap()
        };
        let s = SqliteStore::open(dir.path()).unwrap();
        assert_eq!(s.session(id).unwrap().unwrap().status, "lost");
    }

    #[test]
    fn the_audit_log_keeps_every_entry_in_order_and_refuses_changes() {
        let dir = tempfile::tempdir().unwrap();
        let s = SqliteStore::open(dir.path()).unwrap();
        s.audit("ana", "start", "session 1").unwrap();
        s.audit("", "stop", "session 1").unwrap();
        let log = s.audit_log().unwrap();
        assert_eq!(log.len(), 2);
        assert_eq!(
            (log[0].who.as_str(), log[1].action.as_str()),
            ("ana", "stop")
        );
        for sql in ["UPDATE audit SET who = 'x'", "DELETE FROM audit"] {
            let e = s.conn.execute(sql, []).unwrap_err().to_string();
            assert!(e.contains("append-only"), "{sql}: {e}");
        }
        assert_eq!(s.audit_log().unwrap().len(), 2);
    }

    #[test]
    fn an_archived_patient_or_protocol_leaves_the_lists_and_keeps_its_records() {
        let dir = tempfile::tempdir().unwrap();
        let s = SqliteStore::open(dir.path()).unwrap();
        let p = s.add_patient("ana", "[patient]").unwrap();
        let q = s.add_patient("ben", "[patient]").unwrap();
        let r = s
            .add_plan(p, &Value::Null, "", true, &Value::Null, "")
            .unwrap();
        let pr = s.add_protocol(p, r, "", "x").unwrap();
        assert!(s.archive_protocol(pr).unwrap());
        assert!(!s.archive_protocol(pr).unwrap(), "archived once");
        assert!(s.protocols(p).unwrap().is_empty());
        assert!(s.protocol_archived(pr).unwrap());
        assert!(s.protocol(pr).unwrap().is_some(), "its record stays");
        assert!(s.archive_patient(p).unwrap());
        let names: Vec<String> = s.patients().unwrap().into_iter().map(|x| x.name).collect();
        assert_eq!(names, ["ben"]);
        assert!(s.patient(p).unwrap().is_some(), "its record stays");
        let e = s.add_patient("ana", "[patient]").unwrap_err().0;
        assert!(e.contains("archived"), "{e}");
        let _ = q;
    }
}
