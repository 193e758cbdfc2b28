//! `pamexo serve` and `pamexo import`: the console's arguments; the console itself is the
//! `pamexo-console` crate.

use crate::Failure;
use std::path::PathBuf;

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
    /// Another name a browser will send in its Host header, such as this machine's name or
    /// address (`console.clinic.local`, `192.0.2.10:8080`), an SSH tunnel's `localhost:9000` or
    /// a proxy's name; repeatable. Only the listening address and, on loopback, localhost are
    /// allowed without it.
    #[arg(long = "allow-host", value_name = "NAME")]
    pub allow_host: Vec<String>,
    /// Serve HTTPS (TLS by rustls) with this certificate chain, PEM; with --tls-key.
    #[arg(long, requires = "tls_key", value_name = "FILE")]
    pub tls_cert: Option<PathBuf>,
    /// The certificate's private key, PEM.
    #[arg(long, requires = "tls_cert", value_name = "FILE")]
    pub tls_key: Option<PathBuf>,
    /// With --tls-cert and --tls-key that do not exist yet: make a self-signed pair for the
    /// console's names (its address, localhost on loopback, every --allow-host) and write it
    /// there (the key readable by its owner only); an existing pair is used, never replaced.
    #[arg(long, requires = "tls_cert")]
    pub tls_generate: bool,
    /// The operator's page must send a heartbeat at least this often, ms (300 to 5000); a
    /// later one, or a closed page, trips the session (operator_lost). The page beats every
    /// 100 ms, from a thread of its own.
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

/// Runs `pamexo serve` until SIGINT, SIGTERM or SIGHUP.
pub fn serve_command(args: &Args) -> Result<(), Failure> {
    let signal = crate::cleanup::stop_flag()?;
    let config = pamexo_console::server::Config {
        listen: args.listen.clone(),
        data: args.data.clone(),
        device: args.device.clone(),
        address: args.address.clone(),
        token_file: args.token_file.clone(),
        allow_hosts: args.allow_host.clone(),
        tls: args
            .tls_cert
            .clone()
            .zip(args.tls_key.clone())
            .map(|(cert, key)| pamexo_console::server::tls::Tls {
                cert,
                key,
                generate: args.tls_generate,
            }),
        heartbeat_ms: args.heartbeat_ms,
        fifo: args.fifo,
        cpu: args.cpu,
    };
    pamexo_console::server::serve(&config, signal).map_err(Failure::from)
}

/// `pamexo import` arguments.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Session folders (each with the trace.csv and events.jsonl of a session).
    #[arg(required = true)]
    pub folders: Vec<PathBuf>,
    /// The console's folder (as `pamexo serve --data`).
    #[arg(long, default_value = "pamexo-data")]
    pub data: PathBuf,
}

/// Runs `pamexo import`.
pub fn import_command(args: &ImportArgs) -> Result<(), Failure> {
    let out = pamexo_console::server::import::import(&args.folders, &args.data)?;
    crate::console::stdout(&out)
}
