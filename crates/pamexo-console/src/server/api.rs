//! The console's routes and the JSON API of its pages. Forms arrive as JSON objects of text
//! fields; they are written as the files' TOML and checked by the same parsers as the files
//! (`Profile::parse`, `Request::parse`, `Protocol::parse`), so an error names its key, the
//! value and what is allowed. No GET changes anything; downloads are addressed by a session's
//! id and a fixed file name, never by a path.

use super::assets::{self, REPORT_CSP};
use super::store::session_json;
use super::view::profile_json;
use super::{guard, App};
use axum::extract::{DefaultBodyLimit, Path, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use pamexo_therapy::planner::{plan, Answer, Request};
use pamexo_therapy::profile::Profile;
use pamexo_therapy::InputError;
use pamexo_therapy::TherapyError;
use serde_json::{json, Map, Value};
use std::sync::Arc;

type Shared = State<Arc<App>>;

/// The files of a session folder that may be downloaded: what every session writes, and the
/// protocol and profile a console session ran.
const DOWNLOADS: [&str; 7] = {
    let f = crate::records::SESSION_FILES;
    [
        f[0],
        f[1],
        f[2],
        f[3],
        f[4],
        "patient.toml",
        "protocol.toml",
    ]
};

/// Every route, behind the guard and the body limit.
pub fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/", get(assets::index))
        .route("/assets/{name}", get(assets::asset))
        .route("/api/status", get(status))
        .route(
            "/api/patients",
            get(patients).post(|a, o, q, b| as_form(q, create_patient(a, o, b))),
        )
        .route(
            "/api/patients/{id}",
            get(patient).put(|a, p, o, q, b| as_form(q, update_patient(a, p, o, b))),
        )
        .route(
            "/api/patients/{id}/plans",
            post(|a, p, o, q, b| as_form(q, make_plan(a, p, o, b))),
        )
        .route("/api/patients/{id}/protocols", get(protocols))
        .route("/api/patients/{id}/sessions", get(sessions))
        .route("/api/patients/{id}/progress", get(progress))
        .route("/api/plans/{id}", get(stored_plan))
        .route("/api/plans/{id}/page", get(plan_page))
        .route(
            "/api/plans/{id}/protocols",
            post(|a, p, o, q, b| as_form(q, make_protocol(a, p, o, b))),
        )
        .route("/api/sessions/{id}", get(session))
        .route("/api/sessions/{id}/report", get(session_report))
        .route("/api/sessions/{id}/files/{name}", get(session_file))
        .route("/api/patients/{id}/archive", post(archive_patient))
        .route("/api/protocols/{id}/archive", post(archive_protocol))
        .route("/api/audit", get(audit_log))
        .route("/api/audit.csv", get(audit_csv))
        .route("/ws", get(super::ws::upgrade))
        .layer(DefaultBodyLimit::max(guard::BODY_LIMIT))
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&app),
            guard::guard,
        ))
        .with_state(app)
}

/// An API error: its status and, for a form, the field it is about.
pub struct ApiError {
    status: StatusCode,
    body: Value,
}

impl ApiError {
    fn new(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError {
            status,
            body: json!({"error": message.into()}),
        }
    }
    fn not_found(what: &str) -> Self {
        Self::new(StatusCode::NOT_FOUND, format!("no such {what}"))
    }
    fn internal(message: impl std::fmt::Display) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, message.to_string())
    }
    /// The store refused a patient's name (taken).
    fn name(e: super::store::StoreError) -> Self {
        ApiError {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            body: json!({"error": e.0, "field": "name"}),
        }
    }
    /// A form field the console checks itself: 422 with the field, the value and what is
    /// allowed, as [`ApiError::field`] gives them.
    fn invalid(field: &str, value: &str, expected: &str, allowed: &str) -> Self {
        ApiError {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            body: json!({"error": format!("{field} = {value}: {expected}"), "field": field,
                "value": value, "allowed": allowed}),
        }
    }
    /// A checked field's error: 422 with the key (without the file's table), the value and what
    /// is allowed.
    fn field(e: TherapyError, table: &str) -> Self {
        let strip = |k: &str| {
            k.strip_prefix(&format!("{table}."))
                .unwrap_or(k)
                .to_string()
        };
        let body = match &e {
            TherapyError::Input(InputError::Field {
                key,
                value,
                allowed,
                ..
            }) => json!({
                "error": format!("{key} = {value}: {allowed}"), "field": strip(key), "value": value, "allowed": allowed}),
            TherapyError::Input(InputError::Parse { key, message, .. }) => json!({
                "error": format!("{key}: {message}"), "field": strip(key), "allowed": message}),
            other => json!({"error": other.to_string()}),
        };
        ApiError {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            body,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(self.body)).into_response()
    }
}

impl From<super::store::StoreError> for ApiError {
    fn from(e: super::store::StoreError) -> Self {
        ApiError::internal(e.0)
    }
}

type ApiResult = Result<Json<Value>, ApiError>;

/// `?form=1`: the page's own checks. A field's error is then answered 200 `{"invalid": ...}`,
/// so a form with a bad value leaves no failed request in the page's console; any other
/// client gets 422.
#[derive(serde::Deserialize)]
struct FormQuery {
    form: Option<u8>,
}

async fn as_form(
    axum::extract::Query(q): axum::extract::Query<FormQuery>,
    r: impl std::future::Future<Output = ApiResult>,
) -> ApiResult {
    match r.await {
        Err(e) if q.form == Some(1) && e.status == StatusCode::UNPROCESSABLE_ENTITY => {
            Ok(Json(json!({"invalid": e.body})))
        }
        other => other,
    }
}

/// A form field's TOML value: text that reads as a number becomes one (the parser then checks
/// its range); other text stays text (the parser then names the key's type).
fn value_of(v: &Value, numeric: bool) -> toml::Value {
    match v {
        Value::Number(n) => toml::Value::Float(n.as_f64().unwrap_or(f64::NAN)),
        Value::String(s) if numeric => match s.trim().parse::<f64>() {
            Ok(x) => toml::Value::Float(x),
            Err(_) => toml::Value::String(s.clone()),
        },
        Value::String(s) => toml::Value::String(s.clone()),
        Value::Bool(b) => toml::Value::Boolean(*b),
        other => toml::Value::String(other.to_string()),
    }
}

/// A form (`{"a.b": value}`) as a TOML table `[table]` with sub-tables; `text` lists the keys
/// that stay text; empty fields are left out (a default, or a missing key the parser names).
fn form_toml(form: &Map<String, Value>, table: &str, text: &[&str]) -> String {
    let mut top = toml::Table::new();
    for (k, v) in form {
        if v.as_str().is_some_and(|s| s.trim().is_empty()) || v.is_null() {
            continue;
        }
        let mut t = &mut top;
        let parts: Vec<&str> = k.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            t = t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(Default::default()))
                .as_table_mut()
                .expect("a table");
        }
        t.insert(
            parts[parts.len() - 1].into(),
            value_of(v, !text.contains(&k.as_str())),
        );
    }
    let mut file = toml::Table::new();
    file.insert(table.into(), toml::Value::Table(top));
    toml::to_string(&file).unwrap_or_default()
}

fn form(body: &Value) -> Result<&Map<String, Value>, ApiError> {
    body.as_object()
        .ok_or_else(|| ApiError::new(StatusCode::BAD_REQUEST, "expected a JSON object of fields"))
}

/// A checked profile from a form: the profile file's text, the profile.
fn checked_profile(body: &Value) -> Result<(String, Profile), ApiError> {
    let f = form(body)?;
    let name = f.get("name").and_then(Value::as_str).unwrap_or("").trim();
    if name.is_empty() || name.chars().count() > 80 || name.chars().any(char::is_control) {
        return Err(ApiError {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            body: json!({"error": format!("name = {name:?}: expected 1 to 80 characters, no control characters"), "field": "name", "value": name, "allowed": "1 to 80 characters"}),
        });
    }
    let text = format!(
        "# Patient profile, written by the pamexo console\n{}",
        form_toml(f, "patient", &["name", "description", "safe_state"])
    );
    let profile = Profile::parse(&text, "patient").map_err(|e| ApiError::field(e, "patient"))?;
    Ok((text, profile))
}

async fn status(State(app): Shared) -> ApiResult {
    let current = app.running_id();
    Ok(Json(json!({
        "plant": app.plant_name(),
        "running": current,
        "heartbeat_ms": app.heartbeat.as_millis() as u64,
        "frame_s": super::live::FRAME_S,
        "muscles": pamexo_therapy::MUSCLES,
        "files": crate::records::SESSION_FILES,
    })))
}

fn stored_profile(text: &str) -> Result<Profile, ApiError> {
    Profile::parse(text, "stored profile").map_err(ApiError::internal)
}

async fn patients(State(app): Shared) -> ApiResult {
    let rows = app.db().patients()?;
    let list: Vec<Value> = rows
        .iter()
        .map(|r| json!({"id": r.id, "name": r.name, "profile": stored_profile(&r.profile).ok().map(|p| profile_json(&p))}))
        .collect();
    Ok(Json(json!(list)))
}

async fn patient(State(app): Shared, Path(id): Path<i64>) -> ApiResult {
    let r = app
        .db()
        .patient(id)?
        .ok_or_else(|| ApiError::not_found("patient"))?;
    Ok(Json(
        json!({"id": r.id, "name": r.name, "profile": profile_json(&stored_profile(&r.profile)?), "file": r.profile}),
    ))
}

/// An operator's name as the audit log keeps it: at most 64 characters, no control characters.
pub fn operator_name(raw: &str) -> String {
    raw.chars().filter(|c| !c.is_control()).take(64).collect()
}

/// The operator's name a page sends with each change (`X-Pamexo-Operator`, percent-encoded),
/// for the audit log; "" without one. Named, not authenticated: the token (off loopback) says
/// who may use the console, the name says which of them did what.
pub struct Operator(pub String);

impl<S: Send + Sync> axum::extract::FromRequestParts<S> for Operator {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        _: &S,
    ) -> Result<Self, Self::Rejection> {
        let raw = parts
            .headers
            .get("x-pamexo-operator")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        let name = percent_encoding::percent_decode_str(raw).decode_utf8_lossy();
        Ok(Operator(operator_name(&name)))
    }
}

async fn create_patient(State(app): Shared, who: Operator, Json(body): Json<Value>) -> ApiResult {
    let (text, profile) = checked_profile(&body)?;
    let id = app
        .db()
        .add_patient(&profile.name, &text)
        .map_err(ApiError::name)?;
    app.audit(
        &who.0,
        "add patient",
        &format!("patient {id} ({})", profile.name),
    );
    Ok(Json(json!({"id": id})))
}

async fn update_patient(
    State(app): Shared,
    Path(id): Path<i64>,
    who: Operator,
    Json(body): Json<Value>,
) -> ApiResult {
    let (text, profile) = checked_profile(&body)?;
    let before = app.db().patient(id)?;
    let found = app
        .db()
        .update_patient(id, &profile.name, &text)
        .map_err(ApiError::name)?;
    if !found {
        return Err(ApiError::not_found("patient"));
    }
    let changes = before
        .and_then(|b| stored_profile(&b.profile).ok())
        .map(|b| b.changes_to(&profile))
        .unwrap_or_default();
    let what = if changes.is_empty() {
        "no limit changed".to_string()
    } else {
        changes.join("; ")
    };
    app.audit(
        &who.0,
        "edit patient",
        &format!("patient {id} ({}): {what}", profile.name),
    );
    Ok(Json(json!({"id": id})))
}

/// `POST /api/patients/{id}/archive`: the patient leaves the lists; the records stay.
async fn archive_patient(State(app): Shared, Path(id): Path<i64>, who: Operator) -> ApiResult {
    let name = app.db().patient(id)?.map(|p| p.name);
    if !app.db().archive_patient(id)? {
        return Err(ApiError::not_found("patient (or it is archived already)"));
    }
    app.audit(
        &who.0,
        "archive patient",
        &format!("patient {id} ({})", name.unwrap_or_default()),
    );
    Ok(Json(json!({"id": id, "archived": true})))
}

/// `POST /api/protocols/{id}/archive`: the protocol leaves its patient's list and no longer
/// starts; its record and its sessions stay.
async fn archive_protocol(State(app): Shared, Path(id): Path<i64>, who: Operator) -> ApiResult {
    if !app.db().archive_protocol(id)? {
        return Err(ApiError::not_found("protocol (or it is archived already)"));
    }
    app.audit(&who.0, "archive protocol", &format!("protocol {id}"));
    Ok(Json(json!({"id": id, "archived": true})))
}

/// `GET /api/audit`: the audit log, oldest first.
async fn audit_log(State(app): Shared) -> ApiResult {
    let rows = app.db().audit_log()?;
    Ok(Json(Value::Array(
        rows.iter()
            .map(|r| json!({"id": r.id, "time": r.time, "who": r.who, "action": r.action, "detail": r.detail}))
            .collect(),
    )))
}

/// `GET /api/audit.csv`: the audit log as CSV (RFC 4180 quoting), for a clinic's records.
async fn audit_csv(State(app): Shared) -> Result<Response, ApiError> {
    let rows = app.db().audit_log()?;
    let quote = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    let mut csv = String::from("id,time_utc_s,who,action,detail\r\n");
    for r in &rows {
        csv.push_str(&format!(
            "{},{:.3},{},{},{}\r\n",
            r.id,
            r.time,
            quote(&r.who),
            quote(&r.action),
            quote(&r.detail)
        ));
    }
    Ok((
        [
            (axum::http::header::CONTENT_TYPE, "text/csv; charset=utf-8"),
            (
                axum::http::header::CONTENT_DISPOSITION,
                "attachment; filename=\"pamexo-audit.csv\"",
            ),
        ],
        csv,
    )
        .into_response())
}

/// `POST /api/patients/{id}/plans`: the request checked and planned (in a worker thread: it
/// simulates), stored with its answer and its page.
async fn make_plan(
    State(app): Shared,
    Path(id): Path<i64>,
    who: Operator,
    Json(body): Json<Value>,
) -> ApiResult {
    let row = app
        .db()
        .patient(id)?
        .ok_or_else(|| ApiError::not_found("patient"))?;
    let profile = stored_profile(&row.profile)?;
    let text = form_toml(form(&body)?, "request", &["direction"]);
    let request = Request::parse(&text, "request").map_err(|e| ApiError::field(e, "request"))?;
    let (p, r) = (profile.clone(), request.clone());
    // a request beyond the patient's limits is the form's error, at its field
    let answer = tokio::task::spawn_blocking(move || plan(&p, &r, 3))
        .await
        .map_err(ApiError::internal)?
        .map_err(|e| match e {
            TherapyError::Input(_) => ApiError::field(e, "request"),
            other => ApiError::internal(other),
        })?;
    let dir = request.direction;
    let (feasible, answer_json, page) = match &answer {
        Answer::Plans(plans) => (
            true,
            json!({"feasible": true, "plans": plans.iter().map(|x| crate::records::plan_json(x, dir)).collect::<Vec<_>>()}),
            crate::plan_page::page(&profile, &request, plans, None),
        ),
        Answer::Infeasible { reason, closest } => (
            false,
            json!({"feasible": false, "reason": reason, "closest": closest.as_ref().map(|c| crate::records::plan_json(c, dir))}),
            crate::plan_page::page(&profile, &request, closest.as_slice(), Some(reason)),
        ),
    };
    let page = page.map_err(|f| ApiError::internal(f.message))?;
    let request_fields: Value = toml::from_str::<toml::Table>(&text)
        .ok()
        .and_then(|t| t.get("request").cloned())
        .and_then(|v| serde_json::to_value(v).ok())
        .unwrap_or(Value::Null);
    let plan_id = app.db().add_plan(
        id,
        &request_fields,
        &row.profile,
        feasible,
        &answer_json,
        &page,
    )?;
    app.audit(
        &who.0,
        "plan",
        &format!(
            "plan {plan_id} for patient {id}: {}",
            if feasible { "feasible" } else { "infeasible" }
        ),
    );
    let mut out = answer_json;
    out["id"] = json!(plan_id);
    Ok(Json(out))
}

/// A stored plan: its request and the planner's answer.
async fn stored_plan(State(app): Shared, Path(id): Path<i64>) -> ApiResult {
    let p = app
        .db()
        .plan(id)?
        .ok_or_else(|| ApiError::not_found("plan"))?;
    let mut out = p.answer;
    out["id"] = json!(id);
    out["patient_id"] = json!(p.patient);
    out["request"] = p.request;
    Ok(Json(out))
}

async fn plan_page(State(app): Shared, Path(id): Path<i64>) -> Result<Response, ApiError> {
    let page = app
        .db()
        .plan_page(id)?
        .ok_or_else(|| ApiError::not_found("plan"))?;
    Ok(report_response(page))
}

fn report_response(html: String) -> Response {
    let mut r = html.into_response();
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(REPORT_CSP),
    );
    r
}

/// The protocol of one planned exercise: the request (planned again at the start, against the
/// profile the plan was made for, which the session folder keeps as `patient.toml`).
/// The protocol form's repetitions: a whole number from 1 (the protocol's own check bounds it
/// above); anything else is refused at its field.
fn repetitions_field(f: &Map<String, Value>) -> Result<(), ApiError> {
    let Some(text) = given(f, "repetitions") else {
        return Ok(());
    };
    match text.parse::<f64>() {
        Ok(x) if x.fract() == 0.0 && x >= 1.0 => Ok(()),
        _ => Err(ApiError::invalid(
            "repetitions",
            &text,
            "expected a whole number of repetitions, at least 1",
            "a whole number, at least 1",
        )),
    }
}

/// A form field's value as text, trimmed; None when it is absent or blank.
fn given(f: &Map<String, Value>, key: &str) -> Option<String> {
    let v = f.get(key)?;
    let text = v
        .as_str()
        .map_or_else(|| v.to_string(), |s| s.trim().to_string());
    (!text.is_empty()).then_some(text)
}

/// The plan the protocol form chose (`plan`, its rank from 1): None for the first (the protocol
/// then holds the request, planned again at start against the limits as they are then), else
/// that plan's exercise settings. A rank the answer does not have is refused at its field.
fn chosen_plan<'a>(
    answer: &'a Value,
    f: &Map<String, Value>,
) -> Result<Option<&'a Value>, ApiError> {
    let Some(text) = given(f, "plan") else {
        return Ok(None);
    };
    let plans = answer["plans"].as_array().map_or(0, Vec::len);
    match text.parse::<usize>() {
        Ok(1) => Ok(None),
        Ok(k) if (2..=plans).contains(&k) && !answer["plans"][k - 1]["exercise"].is_null() => {
            Ok(Some(&answer["plans"][k - 1]["exercise"]))
        }
        _ => Err(ApiError::invalid(
            "plan",
            &text,
            &format!("expected the rank of one of the {plans} plans (1 to {plans})"),
            &format!("1 to {plans}"),
        )),
    }
}

fn protocol_text(request: &Value, f: &Map<String, Value>, chosen: Option<&Value>) -> String {
    let mut ex = toml::Table::new();
    let name = f.get("name").and_then(Value::as_str).unwrap_or("").trim();
    ex.insert(
        "name".into(),
        toml::Value::String(if name.is_empty() {
            "planned exercise".into()
        } else {
            name.into()
        }),
    );
    let settings = match chosen {
        Some(c) => c.as_object().and_then(|o| o.iter().next()),
        None => None,
    };
    match settings {
        Some((mode, table)) => {
            if let Ok(t) = serde_json::from_value::<toml::Value>(table.clone()) {
                ex.insert(mode.clone(), t);
            }
        }
        None => {
            if let Ok(t) = serde_json::from_value::<toml::Value>(request.clone()) {
                ex.insert("request".into(), t);
            }
        }
    }
    for (k, v) in f {
        if k == "name" || k == "plan" || v.as_str().is_some_and(|s| s.trim().is_empty()) {
            continue;
        }
        let v = value_of(v, true);
        // repetitions is an integer key
        let v = match (k.as_str(), &v) {
            ("repetitions", toml::Value::Float(x)) if x.fract() == 0.0 && x.abs() < 1e9 => {
                toml::Value::Integer(*x as i64)
            }
            _ => v,
        };
        ex.insert(k.clone(), v);
    }
    let mut file = toml::Table::new();
    let session: toml::Table = toml::from_str("profile = \"patient.toml\"\nperiod_ms = 1.0\npacing = \"realtime\"\nprecharge_s = 2.0\nsettle_s = 1.0\n").expect("TOML");
    file.insert("session".into(), toml::Value::Table(session));
    file.insert(
        "exercise".into(),
        toml::Value::Array(vec![toml::Value::Table(ex)]),
    );
    format!(
        "# A protocol written by the pamexo console: `pamexo session` runs it as it is\n{}",
        toml::to_string(&file).unwrap_or_default()
    )
}

/// `POST /api/plans/{id}/protocols`: a protocol of the plan's request (or of the plan the form
/// chose by its rank), checked by `Protocol::parse` beside its profile.
async fn make_protocol(
    State(app): Shared,
    Path(id): Path<i64>,
    who: Operator,
    Json(body): Json<Value>,
) -> ApiResult {
    let super::store::PlanRow {
        patient,
        request,
        profile,
        feasible,
        answer,
    } = app
        .db()
        .plan(id)?
        .ok_or_else(|| ApiError::not_found("plan"))?;
    if !feasible {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            "this request is infeasible: there is no plan to run",
        ));
    }
    repetitions_field(form(&body)?)?;
    let chosen = chosen_plan(&answer, form(&body)?)?;
    let text = protocol_text(&request, form(&body)?, chosen);
    let (t, p) = (text.clone(), profile.clone());
    tokio::task::spawn_blocking(move || {
        let dir = tempfile::tempdir().map_err(ApiError::internal)?;
        std::fs::write(dir.path().join("patient.toml"), &p).map_err(ApiError::internal)?;
        pamexo_therapy::session::Protocol::parse(&t, "protocol", Some(dir.path()))
            .map(|_| ())
            .map_err(|e| ApiError::field(e, "exercise[0]"))
    })
    .await
    .map_err(ApiError::internal)??;
    let pid = app.db().add_protocol(patient, id, &profile, &text)?;
    app.audit(
        &who.0,
        "make protocol",
        &format!("protocol {pid} from plan {id}, patient {patient}"),
    );
    Ok(Json(json!({"id": pid, "protocol": text})))
}

/// The request of a protocol's first exercise (the planner's fields, as the plan form has
/// them), for planning it again; null when the exercise has explicit settings.
fn first_request(protocol: &str) -> Value {
    toml::from_str::<toml::Table>(protocol)
        .ok()
        .and_then(|t| {
            t.get("exercise")?
                .as_array()?
                .first()?
                .get("request")
                .cloned()
        })
        .and_then(|r| serde_json::to_value(r).ok())
        .unwrap_or(Value::Null)
}

async fn protocols(State(app): Shared, Path(id): Path<i64>) -> ApiResult {
    let list: Vec<Value> = app
        .db()
        .protocols(id)?
        .into_iter()
        .map(|(pid, text, created)| {
            json!({"id": pid, "protocol": text, "created": created, "request": first_request(&text)})
        })
        .collect();
    Ok(Json(json!(list)))
}

async fn sessions(State(app): Shared, Path(id): Path<i64>) -> ApiResult {
    let list: Vec<Value> = app
        .db()
        .sessions(Some(id))?
        .iter()
        .map(session_json)
        .collect();
    Ok(Json(json!(list)))
}

/// `GET /api/patients/{id}/progress`: per session, the range of motion reached (deg), the trip
/// and the time in therapy.
async fn progress(State(app): Shared, Path(id): Path<i64>) -> ApiResult {
    let rows = app.db().sessions(Some(id))?;
    let list: Vec<Value> = rows
        .iter()
        .map(|s| {
            let sm = s.summary.as_ref();
            let range = |dof: &str, k: usize| sm.and_then(|v| v["range_deg"][dof][k].as_f64());
            json!({
                "id": s.id, "started": s.started, "status": s.status,
                "flexion_deg": range("fe", 0).map(|x| -x), "extension_deg": range("fe", 1),
                "radial_deg": range("ru", 0).map(|x| -x), "ulnar_deg": range("ru", 1),
                "duration_s": sm.and_then(|v| v["duration_s"].as_f64()),
                // the supervisor's trips; an operator's own stop is a stop, not a trip
                "trip": sm.and_then(|v| v["trip"]["kind"].as_str()).filter(|k| *k != "operator_stop"),
                "stopped_by_operator": sm.and_then(|v| v["trip"]["kind"].as_str()) == Some("operator_stop"),
            })
        })
        .collect();
    Ok(Json(json!(list)))
}

/// A session's summary and its events (read from its folder).
async fn session(State(app): Shared, Path(id): Path<i64>) -> ApiResult {
    let s = app
        .db()
        .session(id)?
        .ok_or_else(|| ApiError::not_found("session"))?;
    let events: Vec<Value> = std::fs::read_to_string(s.folder.join("events.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let files: Vec<&str> = DOWNLOADS
        .into_iter()
        .filter(|f| s.folder.join(f).is_file())
        .collect();
    let mut out = session_json(&s);
    out["events"] = json!(events);
    out["files"] = json!(files);
    Ok(Json(out))
}

async fn session_report(State(app): Shared, Path(id): Path<i64>) -> Result<Response, ApiError> {
    let s = app
        .db()
        .session(id)?
        .ok_or_else(|| ApiError::not_found("session"))?;
    let html = std::fs::read_to_string(s.folder.join("report.html")).map_err(|_| {
        ApiError::not_found(
            "report for this session (it has not ended, or its report could not be drawn)",
        )
    })?;
    Ok(report_response(html))
}

/// `GET /api/sessions/{id}/files/{name}`: one of a session's fixed files, as a download.
async fn session_file(
    State(app): Shared,
    Path((id, name)): Path<(i64, String)>,
) -> Result<Response, ApiError> {
    let known = DOWNLOADS
        .into_iter()
        .find(|f| *f == name)
        .ok_or_else(|| ApiError::not_found("file"))?;
    let s = app
        .db()
        .session(id)?
        .ok_or_else(|| ApiError::not_found("session"))?;
    let body = std::fs::read(s.folder.join(known)).map_err(|_| ApiError::not_found("file"))?;
    let kind = match known.rsplit('.').next() {
        Some("csv") => "text/csv; charset=utf-8",
        Some("json") | Some("jsonl") => "application/json",
        Some("html") => "text/html; charset=utf-8",
        _ => "text/plain; charset=utf-8",
    };
    let mut r = body.into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"session{id}-{known}\"")) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static("default-src 'none'; sandbox"),
    );
    Ok(r)
}
