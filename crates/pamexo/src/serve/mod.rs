//! `pamexo serve`: the therapist's console, a local web server. Its pages are built into the
//! binary. It owns the store ([`store`]), the security checks on every request ([`guard`]),
//! the JSON API of the pages ([`api`]), the live socket ([`ws`]) and the sessions it runs
//! ([`run`], [`live`]). The control loop of a session runs in its own thread; the pages only
//! watch it and set its stop flags.

mod api;
mod assets;
mod guard;
pub mod import;
mod live;
mod run;
mod store;
mod view;
mod ws;

use crate::Failure;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// `pamexo serve` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Address and port to listen on (an IP address: `127.0.0.1:8080`, `[::1]:8080`, `0.0.0.0:8080`).
    /// Any address but loopback needs a token (--token-file, or one generated and printed
    /// once). Port 0 takes a free port; the address is printed.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// The console's folder: the store (pamexo.sqlite) and the session folders (sessions/).
    #[arg(long, default_value = "pamexo-data")]
    pub data: PathBuf,
    /// Run sessions on this device (a device file, `pamexo device show`) instead of the
    /// simulated plant.
    #[arg(long)]
    pub device: Option<String>,
    /// The device's Modbus/TCP address (HOST:PORT), overriding the device file's.
    #[arg(long, requires = "device")]
    pub address: Option<String>,
    /// A file whose first line is the access token (at least 16 characters); every request
    /// must carry it.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// The operator's page must send a heartbeat at least this often, ms (100 to 5000); a
    /// later one, or a closed page, trips the session (operator_lost).
    #[arg(long, default_value_t = 500)]
    pub heartbeat_ms: u64,
    /// Run each session's control thread under SCHED_FIFO at this priority (1-99; needs
    /// CAP_SYS_NICE), so the pages and the browser cannot delay it.
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub fifo: Option<i32>,
    /// Pin each session's control thread to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// The server's state, shared by every request and socket.
pub struct App {
    pub store: Mutex<store::Store>,
    pub data: PathBuf,
    pub token: Option<String>,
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
    pub heartbeat: Duration,
    /// The control thread's scheduling: SCHED_FIFO priority and CPU.
    pub realtime: (Option<i32>, Option<usize>),
}

impl App {
    /// The store, for one short query (a poisoned lock is taken over: SQLite keeps its own
    /// consistency).
    pub fn db(&self) -> std::sync::MutexGuard<'_, store::Store> {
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
fn token(args: &Args, addr: &SocketAddr) -> Result<(Option<String>, bool), Failure> {
    if let Some(f) = &args.token_file {
        let text = std::fs::read_to_string(f)
            .map_err(|e| Failure::input(format!("--token-file {}: {e}", f.display())))?;
        let t = text.lines().next().unwrap_or("").trim().to_string();
        if t.len() < 16 || !t.chars().all(|c| c.is_ascii_graphic()) {
            return Err(Failure::input(format!(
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

/// The Host values that name a server bound to `addr`.
fn hosts(addr: &SocketAddr) -> Vec<String> {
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
    h.dedup();
    h
}

fn check_args(args: &Args) -> Result<SocketAddr, Failure> {
    if !(100..=5000).contains(&args.heartbeat_ms) {
        return Err(Failure::input(format!(
            "--heartbeat-ms {}: expected 100 to 5000 ms",
            args.heartbeat_ms
        )));
    }
    args.listen.parse::<SocketAddr>().map_err(|_| {
        Failure::input(format!(
            "--listen {:?}: expected an IP address and port, such as 127.0.0.1:8080 or [::1]:8080",
            args.listen
        ))
    })
}

/// Runs `pamexo serve` until SIGINT or SIGTERM; then every running session trips, its logs
/// are flushed and the server ends.
pub fn serve_command(args: &Args) -> Result<(), Failure> {
    let addr = check_args(args)?;
    let (token, generated) = token(args, &addr)?;
    let signal = crate::cleanup::stop_flag()?;
    if let Some(d) = &args.device {
        run::check_device(d, args.address.as_deref())?;
    }
    let store = store::Store::open(&args.data).map_err(|e| Failure::run(e.0))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| Failure::run(format!("cannot start the server's runtime: {e}")))?;
    let flag = Arc::clone(&signal);
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|e| Failure::run(format!("--listen {addr}: cannot listen: {e}")))?;
        let bound = listener
            .local_addr()
            .map_err(|e| Failure::run(format!("--listen {addr}: {e}")))?;
        let app = Arc::new(App {
            store: Mutex::new(store),
            data: args.data.clone(),
            token: token.clone(),
            hosts: hosts(&bound),
            hub: live::Hub::new(),
            signal: flag,
            device: args.device.clone().map(|d| (d, args.address.clone())),
            current: Mutex::new(None),
            operator: Mutex::new(None),
            next_conn: AtomicU64::new(1),
            heartbeat: Duration::from_millis(args.heartbeat_ms),
            realtime: (args.fifo, args.cpu),
        });
        announce(&bound, token.as_deref(), generated, &app);
        let router = api::router(Arc::clone(&app));
        // no Nagle delay: a trip event must not wait for the page's ACK of the frame before it
        use axum::serve::ListenerExt;
        let listener = listener.tap_io(|tcp| {
            let _ = tcp.set_nodelay(true);
        });
        axum::serve(listener, router)
            .with_graceful_shutdown(shutdown(Arc::clone(&app)))
            .await
            .map_err(|e| Failure::run(format!("the server failed: {e}")))
    })?;
    let sig = signal.load(Ordering::SeqCst);
    crate::console::note!(
        "pamexo console: stopped by {}; every session it ran is tripped and its logs flushed",
        pamexo_therapy::session::signal_name(sig)
    );
    Ok(())
}

fn announce(bound: &SocketAddr, token: Option<&str>, generated: bool, app: &App) {
    let host = &app.hosts[0];
    let url = match (token, generated) {
        (Some(t), true) => format!("http://{host}/?token={t}"),
        _ => format!("http://{host}/"),
    };
    crate::console::note!(
        "pamexo console: listening on {bound}; sessions on the {} plant; store {}",
        app.plant_name(),
        app.data.join("pamexo.sqlite").display()
    );
    if generated {
        crate::console::note!(
            "pamexo console: a token was generated for this run and is shown once; the address below carries it"
        );
    }
    // the address, alone on stdout's first line, for scripts and tests
    crate::console::stdout_best_effort(&format!("{url}\n"));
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
