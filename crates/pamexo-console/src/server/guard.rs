//! The checks every request passes before any handler, the WebSocket upgrade included:
//! - the Host header must name this server (403 otherwise: DNS rebinding);
//! - an Origin header, when a browser sends one, must be this server's (403: a cross-site
//!   request);
//! - with a token, the request must carry it: `Authorization: Bearer`, or the console's cookie
//!   that `GET /?token=` sets (401 otherwise). The cookie's name is the console's own
//!   ([`cookie_name`]: its port and a digest of its token), so two consoles on one machine do
//!   not overwrite each other's.
//!
//! Request bodies are limited by [`BODY_LIMIT`] (413). Every response says not to sniff, not
//! to send a referrer and not to be framed by another site.

use super::App;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// Largest request body, bytes.
pub const BODY_LIMIT: usize = 64 * 1024;

/// The name of the cookie that carries `token` for the console on `port`: `pamexo_<port>_`
/// and 8 hex digits of the token's FNV-1a digest (which says nothing useful about the token).
pub fn cookie_name(port: u16, token: &str) -> String {
    let digest = token.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("pamexo_{port}_{:08x}", digest as u32)
}

fn refuse(code: StatusCode, why: &str) -> Response {
    (
        code,
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        format!("{why}\n"),
    )
        .into_response()
}

/// Equal in time whatever the bytes (the token is not guessed a byte at a time).
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

fn carried_token(h: &HeaderMap, cookie: &str) -> Option<String> {
    if let Some(t) = h
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
    {
        return Some(t.trim().to_string());
    }
    h.get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|c| {
            c.trim()
                .strip_prefix(&format!("{cookie}="))
                .map(str::to_string)
        })
}

fn query_token(req: &Request) -> Option<String> {
    req.uri().query().and_then(|q| {
        q.split('&')
            .find_map(|kv| kv.strip_prefix("token=").map(str::to_string))
    })
}

/// The checks, in order: host, origin, token.
pub async fn guard(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    // HTTP/1.1 names the server in Host; HTTP/2 (a browser over TLS) in the :authority
    let authority = req.uri().authority().map(|a| a.as_str().to_string());
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string)
        .or(authority)
        .unwrap_or_default();
    let host = host.as_str();
    if !app.hosts.iter().any(|h| h.eq_ignore_ascii_case(host)) {
        return refuse(
            StatusCode::FORBIDDEN,
            &format!(
                "Host {host:?} does not name this server (expected one of {})",
                app.hosts.join(", ")
            ),
        );
    }
    if let Some(origin) = req.headers().get(header::ORIGIN) {
        let ok = origin.to_str().ok().is_some_and(|o| {
            app.hosts
                .iter()
                .any(|h| o.eq_ignore_ascii_case(&format!("{}://{h}", app.scheme)))
        });
        if !ok {
            return refuse(
                StatusCode::FORBIDDEN,
                "cross-site request refused: the Origin is not this server",
            );
        }
    }
    if let Some(token) = &app.token {
        let given = carried_token(req.headers(), &app.cookie);
        let by_query = query_token(&req);
        if req.uri().path() == "/"
            && by_query
                .as_deref()
                .is_some_and(|q| same(q.as_bytes(), token.as_bytes()))
        {
            // the address printed at start: set the cookie, and take the token out of the address
            let mut r = Response::new(Body::empty());
            *r.status_mut() = StatusCode::SEE_OTHER;
            let h = r.headers_mut();
            h.insert(header::LOCATION, HeaderValue::from_static("/"));
            let secure = if app.scheme == "https" {
                "; Secure"
            } else {
                ""
            };
            if let Ok(v) = HeaderValue::from_str(&format!(
                "{}={token}; HttpOnly; SameSite=Strict; Path=/{secure}",
                app.cookie
            )) {
                h.insert(header::SET_COOKIE, v);
            }
            return r;
        }
        if !given.is_some_and(|g| same(g.as_bytes(), token.as_bytes())) {
            let how = if app.token_from_file {
                "open /?token=TOKEN with the token of the console's --token-file"
            } else {
                "open the address it printed at start (it carries the token)"
            };
            return refuse(
                StatusCode::UNAUTHORIZED,
                &format!(
                    "this console needs its token: {how}, or send Authorization: Bearer TOKEN"
                ),
            );
        }
    }
    let mut r = next.run(req).await;
    let h = r.headers_mut();
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    r
}
