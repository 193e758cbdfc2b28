//! TLS for a console that other machines reach (rustls, through axum-server): the
//! certificate and key given by `--tls-cert` and `--tls-key`, or, with `--tls-generate`, a
//! self-signed pair made for the console's host names and written there the first time (the key
//! readable by its owner only). A pair already there is used as it is, never replaced.

use crate::Error;
use axum_server::tls_rustls::RustlsConfig;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Where the console's certificate and key are, and whether to make a self-signed pair when
/// neither file exists yet.
#[derive(Debug, Clone)]
pub struct Tls {
    /// The certificate chain, PEM.
    pub cert: PathBuf,
    /// The private key, PEM.
    pub key: PathBuf,
    /// Make a self-signed pair for the console's names when neither file exists.
    pub generate: bool,
}

/// The names a certificate for `hosts` (Host header values, with ports) must carry: each host
/// without its port, IPv6 addresses without their brackets.
pub fn names(hosts: &[String]) -> Vec<String> {
    let mut out: Vec<String> = hosts
        .iter()
        .map(|h| {
            let bare = match h.rsplit_once(':') {
                Some((n, p)) if !h.ends_with(']') && p.parse::<u16>().is_ok() => n,
                _ => h.as_str(),
            };
            bare.trim_start_matches('[')
                .trim_end_matches(']')
                .to_string()
        })
        .filter(|n| !n.is_empty() && n != "0.0.0.0" && n != "::")
        .collect();
    out.sort();
    out.dedup();
    out
}

/// Writes `text` to a new file `path` (never over one), readable by its owner only when
/// `private`.
fn write_new(path: &Path, text: &str, private: bool) -> Result<(), Error> {
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(if private { 0o600 } else { 0o644 })
        .open(path)
        .map_err(|e| Error::run(format!("{}: cannot create: {e}", path.display())))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .map_err(|e| Error::run(format!("{}: cannot write: {e}", path.display())))
}

/// With `generate` and neither file there: makes a self-signed pair for `names` and writes it;
/// returns a line for the operator. One file without the other is refused, naming both, so
/// that nothing the user had is replaced.
pub fn ensure_pair(tls: &Tls, names: &[String]) -> Result<Option<String>, Error> {
    let (c, k) = (tls.cert.exists(), tls.key.exists());
    match (c, k, tls.generate) {
        (true, true, _) => Ok(None),
        (false, false, true) => {
            let pair = rcgen::generate_simple_self_signed(names.to_vec())
                .map_err(|e| Error::run(format!("cannot make a self-signed certificate: {e}")))?;
            write_new(&tls.key, &pair.signing_key.serialize_pem(), true)?;
            write_new(&tls.cert, &pair.cert.pem(), false)?;
            Ok(Some(format!(
                "pamexo console: made a self-signed certificate for {} in {} (key {}); a browser asks to trust it once",
                names.join(", "),
                tls.cert.display(),
                tls.key.display()
            )))
        }
        _ => Err(Error::input(format!(
            "--tls-cert {} ({}) and --tls-key {} ({}): expected both files{}",
            tls.cert.display(),
            if c { "exists" } else { "missing" },
            tls.key.display(),
            if k { "exists" } else { "missing" },
            if tls.generate {
                "; --tls-generate makes a pair only when neither exists, and never replaces one"
            } else {
                " (or --tls-generate to make a self-signed pair)"
            }
        ))),
    }
}

/// The rustls configuration of the pair, checked: a file that is not a PEM certificate chain or
/// key, or a key that does not fit the certificate, is refused naming the files.
pub async fn config(tls: &Tls) -> Result<RustlsConfig, Error> {
    RustlsConfig::from_pem_file(&tls.cert, &tls.key)
        .await
        .map_err(|e| {
            Error::input(format!(
                "--tls-cert {} / --tls-key {}: {e} (expected a PEM certificate chain and its PEM private key)",
                tls.cert.display(),
                tls.key.display()
            ))
        })
}
