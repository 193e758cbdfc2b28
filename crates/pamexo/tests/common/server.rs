//! A `pamexo serve` in a child process and a small client for it (plain HTTP/1.1 over a
//! socket, and the live socket through tungstenite), shared by the console's tests and its
//! benchmark.
#![allow(dead_code)]

use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub type Socket = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>;

/// A running console.
pub struct Server {
    pub child: Child,
    /// host:port
    pub addr: String,
    /// The address it printed (with `?token=` when it generated one).
    pub url: String,
    pub data: PathBuf,
    pub token: Option<String>,
}

impl Server {
    /// Starts `bin serve --listen LISTEN --data DATA EXTRA...` and waits for its address.
    pub fn start(bin: &Path, data: &Path, listen: &str, extra: &[&str]) -> Server {
        let mut child = Command::new(bin)
            .args(["serve", "--listen", listen, "--data"])
            .arg(data)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start pamexo serve");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let url = line.trim().to_string();
        assert!(
            url.starts_with("http://") || url.starts_with("https://"),
            "no address printed: {url:?}"
        );
        let addr = url
            .trim_start_matches("http://")
            .trim_start_matches("https://")
            .split('/')
            .next()
            .unwrap()
            .to_string();
        let token = url.split("?token=").nth(1).map(str::to_string);
        Server {
            child,
            addr,
            url,
            data: data.to_path_buf(),
            token,
        }
    }

    /// One request; returns (status, headers, body). `headers` replace the defaults (Host).
    pub fn raw(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, &str)],
        body: Option<&[u8]>,
    ) -> (u16, String, Vec<u8>) {
        let mut s = TcpStream::connect(&self.addr).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
        let mut req = format!("{method} {path} HTTP/1.1\r\nConnection: close\r\n");
        if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
            req.push_str(&format!("Host: {}\r\n", self.addr));
        }
        for (k, v) in headers {
            req.push_str(&format!("{k}: {v}\r\n"));
        }
        if let Some(b) = body {
            req.push_str(&format!(
                "Content-Type: application/json\r\nContent-Length: {}\r\n",
                b.len()
            ));
        }
        req.push_str("\r\n");
        s.write_all(req.as_bytes()).unwrap();
        if let Some(b) = body {
            // a refused body may be answered before it is all sent
            let _ = s.write_all(b);
        }
        let mut out = Vec::new();
        let _ = s.read_to_end(&mut out);
        let split = out
            .windows(4)
            .position(|w| w == b"\r\n\r\n")
            .expect("a response head");
        let head = String::from_utf8_lossy(&out[..split]).to_string();
        let mut body = out[split + 4..].to_vec();
        if head
            .to_ascii_lowercase()
            .contains("transfer-encoding: chunked")
        {
            body = dechunk(&body);
        }
        let status = head
            .split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .expect("a status");
        (status, head, body)
    }

    /// The token's header, when the server has one.
    pub fn auth(&self) -> Vec<(&'static str, String)> {
        self.token
            .iter()
            .map(|t| ("Authorization", format!("Bearer {t}")))
            .collect()
    }

    /// A JSON call that must succeed.
    pub fn call(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        let auth = self.auth();
        let h: Vec<(&str, &str)> = auth.iter().map(|(k, v)| (*k, v.as_str())).collect();
        let b = body.map(|b| b.to_string().into_bytes());
        let (status, _, out) = self.raw(method, path, &h, b.as_deref());
        let text = String::from_utf8_lossy(&out).to_string();
        assert_eq!(status, 200, "{method} {path}: {text}");
        serde_json::from_str(&text).unwrap_or(Value::Null)
    }

    /// A patient, a plan and a protocol of `repetitions` (5 degrees of flexion); the protocol's
    /// id.
    pub fn protocol(&self, name: &str, repetitions: u32) -> i64 {
        let p = self.call(
            "POST",
            "/api/patients",
            Some(json!({
                "name": name, "description": "test patient", "torque_limit_n_m": "4",
                "max_pressure_bar_abs": "6", "max_speed_deg_per_s": "60", "safe_state": "exhaust",
                "fe.wrist_stiffness_n_m_per_rad": "3", "fe.wrist_damping_n_m_s_per_rad": "0.06",
                "ru.wrist_stiffness_n_m_per_rad": "3", "ru.wrist_damping_n_m_s_per_rad": "0.06",
                "range_deg.flexion": "60", "range_deg.extension": "52", "range_deg.radial": "15",
                "range_deg.ulnar": "22"})),
        );
        let plan = self.call(
            "POST",
            &format!("/api/patients/{}/plans", p["id"]),
            Some(json!({"direction": "flexion", "angle_deg": "5", "tolerance_deg": "1"})),
        );
        assert_eq!(plan["feasible"], true, "{plan}");
        let proto = self.call(
            "POST",
            &format!("/api/plans/{}/protocols", plan["id"]),
            Some(
                json!({"name": "flexion", "repetitions": repetitions.to_string(), "rest_s": "0.5"}),
            ),
        );
        proto["id"].as_i64().unwrap()
    }

    /// The live socket, with extra headers (Origin, Authorization).
    pub fn socket(&self, headers: &[(&str, &str)]) -> Result<Socket, tungstenite::Error> {
        use tungstenite::client::IntoClientRequest;
        let mut req = format!("ws://{}/ws", self.addr).into_client_request()?;
        for (k, v) in headers {
            req.headers_mut().insert(
                tungstenite::http::HeaderName::from_bytes(k.as_bytes()).unwrap(),
                v.parse().unwrap(),
            );
        }
        let (mut ws, _) = tungstenite::connect(req)?;
        if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
            s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
            s.set_nodelay(true).unwrap();
        }
        Ok(ws)
    }

    /// The live socket with the token (when there is one).
    pub fn live(&self) -> Socket {
        let auth = self.auth();
        let h: Vec<(&str, &str)> = auth.iter().map(|(k, v)| (*k, v.as_str())).collect();
        self.socket(&h).expect("the live socket")
    }

    pub fn signal(&self, sig: i32) {
        unsafe {
            libc::kill(self.child.id() as i32, sig);
        }
    }

    /// Waits for the process to end; its stderr.
    pub fn wait(mut self, limit: Duration) -> (std::process::ExitStatus, String) {
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                let mut err = String::new();
                if let Some(mut e) = self.child.stderr.take() {
                    let _ = e.read_to_string(&mut err);
                }
                return (st, err);
            }
            assert!(
                t0.elapsed() < limit,
                "the server did not end within {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let Some(eol) = b.windows(2).position(|w| w == b"\r\n") else {
            return out;
        };
        let n = usize::from_str_radix(String::from_utf8_lossy(&b[..eol]).trim(), 16).unwrap_or(0);
        if n == 0 || b.len() < eol + 2 + n {
            return out;
        }
        out.extend_from_slice(&b[eol + 2..eol + 2 + n]);
        b = &b[eol + 4 + n..];
    }
}

/// Sends one JSON message.
pub fn send(ws: &mut Socket, msg: Value) {
    ws.send(tungstenite::Message::Text(msg.to_string().into()))
        .expect("send");
}

/// Reads messages until `pred` holds for one (sending a heartbeat every 100 ms when `beat`);
/// returns it and the time it arrived, or None after `limit`.
pub fn until(
    ws: &mut Socket,
    limit: Duration,
    beat: bool,
    mut pred: impl FnMut(&Value) -> bool,
) -> Option<(Value, Instant)> {
    let t0 = Instant::now();
    let mut last_beat = Instant::now();
    while t0.elapsed() < limit {
        if beat && last_beat.elapsed() >= Duration::from_millis(100) {
            send(ws, json!({"type": "heartbeat"}));
            last_beat = Instant::now();
        }
        match ws.read() {
            Ok(tungstenite::Message::Text(t)) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                if pred(&v) {
                    return Some((v, Instant::now()));
                }
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => panic!("the live socket failed: {e}"),
        }
    }
    None
}

/// Claims the operator's role and starts protocol `id`; returns the session's id once its
/// first frame arrived.
pub fn start_session(ws: &mut Socket, protocol: i64) -> i64 {
    send(ws, json!({"type": "claim"}));
    until(ws, Duration::from_secs(5), false, |m| {
        m["type"] == "role" && m["role"] == "operator"
    })
    .expect("the operator's role");
    send(ws, json!({"type": "start", "protocol": protocol}));
    let (m, _) = until(ws, Duration::from_secs(60), true, |m| {
        if m["type"] == "error" {
            panic!("start: {m}");
        }
        m["type"] == "frame"
    })
    .expect("a first frame");
    m["session"].as_i64().unwrap()
}
