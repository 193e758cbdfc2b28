//! The console's pages, built into the binary: the page, its script and style, the moving
//! wrist's views (shared with the report pages) and uPlot (MIT, vendored with its licence).
//! Looked up by exact name: nothing is read from the disk.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

/// The app's own pages may load only what this server serves.
pub const APP_CSP: &str = "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; connect-src 'self'; frame-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'";

/// A report page (its script and style are inline, it loads nothing) may be framed by the
/// console only.
pub const REPORT_CSP: &str = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'; frame-ancestors 'self'";

const INDEX: &str = include_str!("assets/index.html");

/// (name, content type, body).
const FILES: &[(&str, &str, &str)] = &[
    ("console.js", "text/javascript; charset=utf-8", include_str!("assets/console.js")),
    ("console.css", "text/css; charset=utf-8", include_str!("assets/console.css")),
    ("link-worker.js", "text/javascript; charset=utf-8", include_str!("assets/link-worker.js")),
    ("wrist-view.js", "text/javascript; charset=utf-8", pamexo_report::page::WRIST_VIEW_JS),
    ("uPlot.iife.min.js", "text/javascript; charset=utf-8", include_str!("assets/vendor/uplot/uPlot.iife.min.js")),
    ("uPlot.min.css", "text/css; charset=utf-8", include_str!("assets/vendor/uplot/uPlot.min.css")),
    ("favicon.svg", "image/svg+xml", "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 16 16\"><rect width=\"16\" height=\"16\" rx=\"3\" fill=\"#1f3a5f\"/><path d=\"M3 11 L8 8 L13 4\" stroke=\"#fff\" stroke-width=\"2\" fill=\"none\"/></svg>"),
    ("uPlot-LICENSE.txt", "text/plain; charset=utf-8", include_str!("assets/vendor/uplot/LICENSE")),
];

fn page(body: &'static str, kind: &'static str) -> Response {
    let mut r = body.into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(APP_CSP),
    );
    r
}

/// `GET /`: the console.
pub async fn index() -> Response {
    page(INDEX, "text/html; charset=utf-8")
}

/// `GET /assets/{name}`.
pub async fn asset(axum::extract::Path(name): axum::extract::Path<String>) -> Response {
    match FILES.iter().find(|f| f.0 == name) {
        Some((_, kind, body)) => page(body, kind),
        None => (StatusCode::NOT_FOUND, "no such file\n").into_response(),
    }
}
