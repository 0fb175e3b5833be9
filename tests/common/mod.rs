//! What the end-to-end tests share: the real `skyserve serve` binary started on
//! 127.0.0.1:0, and HTTP/1.1 spoken to it over plain TCP.
#![allow(dead_code)] // each test file uses its own part of the harness

use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running server, killed when dropped.
pub struct Server {
    pub child: Child,
    pub addr: String,
    /// The lines it printed on start.
    pub banner: Vec<String>,
}

impl Server {
    pub fn start(args: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_skyserve"))
            .args(["serve", "--addr", "127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start skyserve");
        let stdout = child.stdout.take().expect("stdout");
        let mut lines = BufReader::new(stdout).lines();
        let mut banner = Vec::new();
        for _ in 0..2 {
            banner.push(lines.next().expect("banner line").expect("read banner"));
        }
        let addr = banner[0]
            .split("http://")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .expect("address in the banner")
            .to_string();
        Server {
            child,
            addr,
            banner,
        }
    }

    /// A server that does not prebuild `earth`, so counters start from zero.
    pub fn quiet(args: &[&str]) -> Server {
        let mut a = vec!["--no-prewarm"];
        a.extend_from_slice(args);
        Server::start(&a)
    }

    pub fn request(&self, method: &str, path: &str, headers: &[(&str, &str)], body: &[u8]) -> Resp {
        request(&self.addr, method, path, headers, body)
    }

    pub fn get(&self, path: &str) -> Resp {
        self.request("GET", path, &[], b"")
    }

    pub fn post(&self, path: &str, body: &Value) -> Resp {
        let text = serde_json::to_vec(body).expect("json");
        self.request("POST", path, &[("Content-Type", "application/json")], &text)
    }

    /// `POST path` with a JSON body on its own thread (a build that holds a worker while the
    /// test goes on); join the handle for the answer.
    pub fn post_in_background(&self, path: &str, body: &Value) -> std::thread::JoinHandle<Resp> {
        let (addr, path) = (self.addr.clone(), path.to_string());
        let body = serde_json::to_vec(body).expect("json");
        std::thread::spawn(move || {
            request(
                &addr,
                "POST",
                &path,
                &[("Content-Type", "application/json")],
                &body,
            )
        })
    }

    /// One sample of `/metrics` (a metric without labels).
    pub fn metric(&self, name: &str) -> f64 {
        let text = self.get("/metrics").text();
        metric(&text, name).unwrap_or_else(|| panic!("no metric {name} in\n{text}"))
    }

    /// Polls `/metrics` until `name` satisfies `ok` (at most `secs`).
    pub fn wait_for_metric(&self, name: &str, secs: f64, ok: impl Fn(f64) -> bool) {
        let t0 = Instant::now();
        while !ok(self.metric(name)) {
            assert!(
                t0.elapsed().as_secs_f64() < secs,
                "{name} never reached the expected value"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
}

/// An HTTP answer.
pub struct Resp {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Resp {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()))
    }
}

/// One request on a fresh connection (`Connection: close`), the answer read to the end.
pub fn request(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> Resp {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(120))).ok();
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    s.write_all(head.as_bytes()).expect("write head");
    // Ignored: a server that refuses the body early may stop reading it; its answer follows.
    let _ = s.write_all(body);
    // A server that refuses a body may close before reading all of it; what it answered
    // first still counts, so a reset after some bytes ends the answer rather than failing.
    let mut raw = Vec::new();
    if let Err(e) = s.read_to_end(&mut raw) {
        assert!(!raw.is_empty(), "read answer: {e}");
    }
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("end of head");
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut rest = raw[split + 4..].to_vec();
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|c| c.parse().ok())
        .expect("status line");
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let chunked = headers
        .iter()
        .any(|(k, v)| k == "transfer-encoding" && v.contains("chunked"));
    if chunked {
        rest = dechunk(&rest);
    }
    Resp {
        status,
        headers,
        body: rest,
    }
}

pub fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let Some(eol) = b.windows(2).position(|w| w == b"\r\n") else {
            return out;
        };
        let size = usize::from_str_radix(
            String::from_utf8_lossy(&b[..eol])
                .split(';')
                .next()
                .unwrap_or("0")
                .trim(),
            16,
        )
        .unwrap_or(0);
        if size == 0 {
            return out;
        }
        out.extend_from_slice(&b[eol + 2..eol + 2 + size]);
        b = &b[eol + 4 + size..];
    }
}
