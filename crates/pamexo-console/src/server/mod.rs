//! The therapist's console (`pamexo serve`), a local web server. Its pages are built into the
//! binary. It owns the store ([`store`], behind the [`store::Store`] trait), the security
//! checks on every request (`guard`), the JSON API of the pages (`api`), the live socket
//! (`ws`, `live`) and the sessions it runs (`run`). The control loop of a session runs in its
//! own thread; the pages only watch it and set its stop flags.

mod api;
mod assets;
mod guard;
pub mod import;
mod live;
mod run;
pub mod store;
pub mod tls;
mod view;
mod ws;

use crate::Error;
use std::io::Write as _;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How the console serves: what `pamexo serve` parsed from its arguments (each is checked
/// by [`serve`] and named by its option in messages).
#[derive(Debug, Clone)]
pub struct Config {
    /// Address and port to listen on, as given (an IP address and port; port 0 takes a free
    /// port). Any address but loopback needs a token.
    pub listen: String,
    /// The console's folder: the store (pamexo.sqlite) and the session folders (sessions/).
    pub data: PathBuf,
    /// Run sessions on this device file (or `example`) instead of the simulated plant.
    pub device: Option<String>,
    /// The device's Modbus/TCP address (HOST:PORT), overriding the device file's.
    pub address: Option<String>,
    /// A file whose first line is the access token (at least 16 characters).
    pub token_file: Option<PathBuf>,
    /// More names a browser may send in its Host header (a machine's name or address, an SSH
    /// tunnel's `localhost:9000`, a proxy's name): `NAME` or `NAME:PORT`.
    pub allow_hosts: Vec<String>,
    /// The operator's page must send a heartbeat at least this often, ms
    /// ([`MIN_HEARTBEAT_MS`] to 5000).
    pub heartbeat_ms: u64,
    /// Serve HTTPS with this certificate and key (or a self-signed pair made for the
    /// console's names).
    pub tls: Option<tls::Tls>,
    /// SCHED_FIFO priority of each session's control thread (1-99).
    pub fifo: Option<i32>,
    /// The CPU each session's control thread is pinned to.
    pub cpu: Option<usize>,
}

/// The least heartbeat bound the page can keep, ms: its link thread beats every 100 ms, and a
/// beat may come 150 ms late on a loaded machine (the console bench measures the gaps).
pub const MIN_HEARTBEAT_MS: u64 = 300;

/// The server's state, shared by every request and socket.
pub struct App {
    pub store: Mutex<Box<dyn store::Store>>,
    pub data: PathBuf,
    pub token: Option<String>,
    /// Whether the token came from `--token-file` (else it was generated and printed).
    pub token_from_file: bool,
    /// `https` when the console serves TLS, else `http` (the Origin a page sends).
    pub scheme: &'static str,
    /// The name of the cookie that carries the token (this console's own).
    pub cookie: String,
    /// Host header values that name this server (against DNS rebinding).
    pub hosts: Vec<String>,
    pub hub: live::Hub,
    /// The server's signal flag (SIGINT, SIGTERM, SIGHUP): trips every running session.
    pub signal: Arc<AtomicUsize>,
    pub device: Option<(String, Option<String>)>,
    pub current: Mutex<Option<run::Current>>,
    /// The connection that may command sessions.
    pub operator: Mutex<Option<u64>>,
    pub next_conn: AtomicU64,
    /// How many pages are connected.
    pub watchers: AtomicU64,
    /// A start is being checked (its protocol planned and dry-run): a stop now cancels it.
    pub starting: std::sync::atomic::AtomicBool,
    /// A stop came while a start was being checked.
    pub cancel_start: std::sync::atomic::AtomicBool,
    pub heartbeat: Duration,
    /// The control thread's scheduling: SCHED_FIFO priority and CPU.
    pub realtime: (Option<i32>, Option<usize>),
}

impl App {
    /// The store, for one short query (a poisoned lock is taken over: SQLite keeps its own
    /// consistency).
    pub fn db(&self) -> std::sync::MutexGuard<'_, Box<dyn store::Store>> {
        self.store.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The session in progress (or the last one), locked. A poisoned lock is taken as it is:
    /// what it guards is plain data, and the stop paths must never panic.
    pub fn current(&self) -> std::sync::MutexGuard<'_, Option<run::Current>> {
        self.current.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The connection holding the operator's role, locked (as [`App::current`]).
    pub fn operator(&self) -> std::sync::MutexGuard<'_, Option<u64>> {
        self.operator.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Appends to the audit log; a failure is said on stderr (the action itself went ahead:
    /// an emergency stop is never held back by its record).
    pub fn audit(&self, who: &str, action: &str, detail: &str) {
        if let Err(e) = self.db().audit(who, action, detail) {
            crate::note!(
                "warning: the audit log: {action} by {who:?} ({detail}) not recorded: {e}"
            );
        }
    }

    /// The running session's ID, if one runs.
    pub fn running_id(&self) -> Option<i64> {
        self.current().as_ref().filter(|c| !c.ended).map(|c| c.id)
    }

    /// Which plant sessions run on, in words.
    pub fn plant_name(&self) -> String {
        match &self.device {
            None => "simulated".into(),
            Some((d, a)) => format!(
                "device {d}{}",
                a.as_deref().map_or(String::new(), |a| format!(" at {a}"))
            ),
        }
    }
}

/// The token: the first line of `--token-file`, or (off loopback, without a file) one
/// generated now; none on loopback without a file.
fn token(args: &Config, addr: &SocketAddr) -> Result<(Option<String>, bool), Error> {
    if let Some(f) = &args.token_file {
        let text = std::fs::read_to_string(f)
            .map_err(|e| Error::input(format!("--token-file {}: {e}", f.display())))?;
        let t = text.lines().next().unwrap_or("").trim().to_string();
        if t.len() < 16 || !t.chars().all(|c| c.is_ascii_graphic()) {
            return Err(Error::input(format!(
                "--token-file {}: line 1 holds {} characters: expected a token of at least 16 printable ASCII characters without spaces",
                f.display(),
                t.chars().count()
            )));
        }
        return Ok((Some(t), false));
    }
    if addr.ip().is_loopback() {
        return Ok((None, false));
    }
    use rand::RngCore;
    let mut bytes = [0u8; 24];
    rand::rngs::OsRng.fill_bytes(&mut bytes);
    Ok((
        Some(bytes.iter().map(|b| format!("{b:02x}")).collect()),
        true,
    ))
}

/// An `--allow-host` value checked: a DNS name or an IP address, with or without `:PORT`.
fn allowed_host(h: &str) -> Result<(), Error> {
    let (name, port) = match h.rsplit_once(':') {
        Some((n, p)) if !n.ends_with(':') && !h.ends_with(']') => (n, Some(p)),
        _ => (h, None),
    };
    let name_ok = !name.is_empty()
        && name.len() <= 253
        && (name.parse::<std::net::IpAddr>().is_ok()
            || name
                .strip_prefix('[')
                .and_then(|n| n.strip_suffix(']'))
                .is_some_and(|n| n.parse::<std::net::Ipv6Addr>().is_ok())
            || name.split('.').all(|l| {
                !l.is_empty()
                    && l.len() <= 63
                    && l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
            }));
    let port_ok = port.is_none_or(|p| p.parse::<u16>().is_ok_and(|p| p > 0));
    if name_ok && port_ok {
        Ok(())
    } else {
        Err(Error::input(format!(
            "--allow-host {h:?}: expected a host name or IP address, optionally with :PORT (1-65535), such as console.clinic.local or localhost:9000"
        )))
    }
}

/// The Host values that name a server bound to `addr`, with `allowed` (a name without a port
/// is allowed with the server's port and without one, as a proxy on a default port sends it).
fn hosts(addr: &SocketAddr, allowed: &[String]) -> Vec<String> {
    let port = addr.port();
    let mut h = vec![match addr {
        SocketAddr::V4(a) => format!("{}:{port}", a.ip()),
        SocketAddr::V6(a) => format!("[{}]:{port}", a.ip()),
    }];
    if addr.ip().is_loopback() || addr.ip().is_unspecified() {
        for n in ["127.0.0.1", "localhost", "[::1]"] {
            h.push(format!("{n}:{port}"));
        }
    }
    for a in allowed {
        if a.rsplit_once(':')
            .is_some_and(|(n, _)| !n.ends_with(':') && !a.ends_with(']'))
        {
            h.push(a.clone());
        } else {
            h.push(format!("{a}:{port}"));
            h.push(a.clone());
        }
    }
    h.dedup();
    h
}

fn check_args(args: &Config) -> Result<SocketAddr, Error> {
    if !(MIN_HEARTBEAT_MS..=5000).contains(&args.heartbeat_ms) {
        return Err(Error::input(format!(
            "--heartbeat-ms {}: expected {MIN_HEARTBEAT_MS} to 5000 ms (the page's heartbeat comes every 100 ms and may be up to 150 ms late on a loaded machine)",
            args.heartbeat_ms
        )));
    }
    for h in &args.allow_hosts {
        allowed_host(h)?;
    }
    args.listen.parse::<SocketAddr>().map_err(|_| {
        Error::input(format!(
            "--listen {:?}: expected an IP address and port, such as 127.0.0.1:8080 or [::1]:8080",
            args.listen
        ))
    })
}

/// Serves the console until `signal` is set (the command line sets it at SIGINT, SIGTERM or
/// SIGHUP; its value is the signal's number); then every running session trips, its logs are
/// flushed and the server ends.
pub fn serve(args: &Config, signal: Arc<AtomicUsize>) -> Result<(), Error> {
    let addr = check_args(args)?;
    let (token, generated) = token(args, &addr)?;
    if let Some(d) = &args.device {
        run::check_device(d, args.address.as_deref())?;
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| Error::run(format!("cannot start the server's runtime: {e}")))?;
    // the certificate before anything is created: a refused start leaves nothing behind
    let tls = match &args.tls {
        Some(t) => {
            if let Some(line) = tls::ensure_pair(t, &tls::names(&hosts(&addr, &args.allow_hosts)))?
            {
                crate::note!("{line}");
            }
            Some(rt.block_on(tls::config(t))?)
        }
        None => None,
    };
    let store: Box<dyn store::Store> =
        Box::new(store::SqliteStore::open(&args.data).map_err(|e| Error::run(e.0))?);
    let flag = Arc::clone(&signal);
    rt.block_on(async move {
        let listener = std::net::TcpListener::bind(addr)
            .and_then(|l| l.set_nonblocking(true).map(|()| l))
            .map_err(|e| Error::run(format!("--listen {addr}: cannot listen: {e}")))?;
        let bound = listener
            .local_addr()
            .map_err(|e| Error::run(format!("--listen {addr}: {e}")))?;
        let hosts = hosts(&bound, &args.allow_hosts);
        let app = Arc::new(App {
            store: Mutex::new(store),
            data: args.data.clone(),
            token: token.clone(),
            token_from_file: args.token_file.is_some(),
            scheme: if tls.is_some() { "https" } else { "http" },
            cookie: guard::cookie_name(bound.port(), token.as_deref().unwrap_or("")),
            hosts,
            hub: live::Hub::new(),
            signal: flag,
            device: args.device.clone().map(|d| (d, args.address.clone())),
            current: Mutex::new(None),
            operator: Mutex::new(None),
            next_conn: AtomicU64::new(1),
            watchers: AtomicU64::new(0),
            starting: Default::default(),
            cancel_start: Default::default(),
            heartbeat: Duration::from_millis(args.heartbeat_ms),
            realtime: (args.fifo, args.cpu),
        });
        announce(&bound, token.as_deref(), generated, &app);
        let router = api::router(Arc::clone(&app));
        match tls {
            None => serve_plain(listener, router, app).await,
            Some(config) => serve_tls(listener, router, app, config).await,
        }
    })?;
    let sig = signal.load(Ordering::SeqCst);
    crate::note!(
        "pamexo console: stopped by {}; every session it ran is tripped and its logs flushed",
        pamexo_therapy::session::signal_name(sig)
    );
    Ok(())
}

/// Serves HTTP until the shutdown: no Nagle delay (a trip event must not wait for the page's
/// ACK of the frame before it).
async fn serve_plain(
    listener: std::net::TcpListener,
    router: axum::Router,
    app: Arc<App>,
) -> Result<(), Error> {
    use axum::serve::ListenerExt;
    let listener = tokio::net::TcpListener::from_std(listener)
        .map_err(|e| Error::run(format!("cannot listen: {e}")))?
        .tap_io(|tcp| {
            let _ = tcp.set_nodelay(true);
        });
    axum::serve(listener, router)
        .with_graceful_shutdown(shutdown(app))
        .await
        .map_err(|e| Error::run(format!("the server failed: {e}")))
}

/// Serves HTTPS until the shutdown, without Nagle delay as [`serve_plain`].
async fn serve_tls(
    listener: std::net::TcpListener,
    router: axum::Router,
    app: Arc<App>,
    config: axum_server::tls_rustls::RustlsConfig,
) -> Result<(), Error> {
    let handle = axum_server::Handle::new();
    let acceptor = axum_server::tls_rustls::RustlsAcceptor::new(config)
        .acceptor(axum_server::accept::NoDelayAcceptor::new());
    let server = axum_server::from_tcp(listener)
        .map_err(|e| Error::run(format!("cannot listen: {e}")))?
        .acceptor(acceptor)
        .handle(handle.clone());
    tokio::spawn(async move {
        shutdown(app).await;
        handle.graceful_shutdown(Some(Duration::from_secs(1)));
    });
    server
        .serve(router.into_make_service())
        .await
        .map_err(|e| Error::run(format!("the server failed: {e}")))
}

fn announce(bound: &SocketAddr, token: Option<&str>, generated: bool, app: &App) {
    let host = &app.hosts[0];
    let url = match (token, generated) {
        (Some(t), true) => format!("{}://{host}/?token={t}", app.scheme),
        _ => format!("{}://{host}/", app.scheme),
    };
    crate::note!(
        "pamexo console: listening on {bound}; sessions on the {} plant; store {}",
        app.plant_name(),
        app.data.join("pamexo.sqlite").display()
    );
    if generated {
        crate::note!(
            "pamexo console: a token was generated for this run and is shown once; the address below carries it"
        );
    }
    // the address, alone on stdout's first line, for scripts and tests
    let mut out = std::io::stdout().lock();
    let _ = out
        .write_all(format!("{url}\n").as_bytes())
        .and_then(|()| out.flush());
}

/// Waits for a signal; then waits for the running session (tripped by the same flag within a
/// period) to settle and write its files.
async fn shutdown(app: Arc<App>) {
    while app.signal.load(Ordering::SeqCst) == 0 {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let handle = app.current().as_mut().and_then(|c| c.thread.take());
    if let Some(h) = handle {
        let _ = tokio::task::spawn_blocking(move || h.join()).await;
    }
}
