//! `--store`: replicas sharing LUT sets and maps through Redis. The tests that need a Redis
//! server start their own `redis-server` on a free loopback port, and are skipped (with a
//! note) where the binary is not installed; the one with the store down needs none.

mod common;

use common::{Resp, Server};
use serde_json::{Value, json};
use std::net::{TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A `redis-server` of this test alone, stopped when dropped.
struct Redis {
    child: Child,
    port: u16,
}

impl Redis {
    /// `None` (and a note) where `redis-server` is not installed.
    fn start() -> Option<Redis> {
        let port = TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let child = Command::new("redis-server")
            .args(["--bind", "127.0.0.1", "--port", &port.to_string()])
            .args(["--save", "", "--appendonly", "no"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn();
        let Ok(child) = child else {
            eprintln!("note: redis-server not installed: skipping this store test");
            return None;
        };
        let t0 = Instant::now();
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "redis-server did not start"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Some(Redis { child, port })
    }

    fn url(&self) -> String {
        format!("redis://127.0.0.1:{}", self.port)
    }

    fn conn(&self) -> redis::Connection {
        redis::Client::open(self.url())
            .and_then(|c| c.get_connection())
            .expect("connect to the test's redis-server")
    }
}

impl Drop for Redis {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn replica(store: &str) -> Server {
    Server::quiet(&["--store", store])
}

/// The answer with what says how it was found (cache, timings) left out.
fn stable(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(map) => {
                map.retain(|k, _| k != "cache" && !k.ends_with("_ms") && k != "timing_ms");
                map.values_mut().for_each(strip);
            }
            Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

/// Requests like the golden ones: radiance from every preset, scene and full sets, the
/// ground, a hazy horizon, transmittance, and a map.
fn requests() -> Vec<(&'static str, Value)> {
    let views = json!([
        {"zenith_deg": 0}, {"zenith_deg": 60, "azimuth_deg": 200},
        {"zenith_deg": 89.5, "azimuth_deg": 270}, {"zenith_deg": 90.5, "azimuth_deg": 45},
        {"zenith_deg": 180}
    ]);
    let mut out = Vec::new();
    for preset in ["earth", "earth-hazy", "rayleigh-only", "earth-spectral"] {
        out.push((
            "/v1/radiance",
            json!({"atmosphere": {"preset": preset}, "quality": "draft",
                   "sun": {"zenith_deg": 50, "azimuth_deg": 90}, "views": views}),
        ));
    }
    out.push((
        "/v1/radiance",
        json!({"atmosphere": {"preset": "earth"}, "quality": "draft", "units": "luminance",
               "observer": {"altitude_m": 20000},
               "sun": {"zenith_deg": 93, "azimuth_deg": 10}, "views": views}),
    ));
    out.push((
        "/v1/luts",
        json!({"atmosphere": {"preset": "earth-hazy"}, "quality": "draft"}),
    ));
    out.push((
        "/v1/transmittance",
        json!({"atmosphere": {"preset": "earth-hazy"}, "quality": "draft",
               "observer": {"altitude_m": 2}, "views": views, "distance_m": 5000}),
    ));
    out
}

const MAP: &str =
    "/v1/envmap?preset=earth-hazy&quality=draft&sun_zenith_deg=70&width=64&format=hdr";

fn answer(s: &Server, path: &str, body: &Value) -> Resp {
    let r = s.post(path, body);
    assert_eq!(r.status, 200, "{path}: {}", r.text());
    r
}

#[test]
fn a_second_replica_answers_from_the_store_as_the_first_did() {
    let Some(redis) = Redis::start() else {
        return;
    };
    let a = replica(&redis.url());
    let first: Vec<Value> = requests()
        .iter()
        .map(|(path, body)| stable(answer(&a, path, body).json()))
        .collect();
    let map = a.get(MAP);
    assert_eq!(map.status, 200);
    let built = a.metric("skyserve_lut_builds_total");
    assert!(built >= 1.0);
    // The sets are written after their answers; the map a moment later still.
    a.wait_for_metric("skyserve_store_written_bytes_total", 10.0, |v| v > 0.0);
    std::thread::sleep(Duration::from_millis(300));

    let b = replica(&redis.url());
    for ((path, body), want) in requests().iter().zip(&first) {
        assert_eq!(
            &stable(answer(&b, path, body).json()),
            want,
            "{path} {body}"
        );
    }
    let map_b = b.get(MAP);
    assert_eq!(map_b.status, 200);
    assert_eq!(map_b.body, map.body, "the map's bytes");
    assert_eq!(map_b.header("etag"), map.header("etag"));
    assert_eq!(b.metric("skyserve_lut_builds_total"), 0.0, "b built a set");
    assert_eq!(b.metric("skyserve_store_corrupt_total"), 0.0);
    assert!(b.metric("skyserve_store_read_bytes_total") > 0.0);
    assert_eq!(b.metric("skyserve_store_errors_total"), 0.0);
    let hits = b.get("/metrics").text();
    assert!(
        hits.contains(r#"skyserve_store_hits_total{kind="image"} 1"#),
        "{hits}"
    );
}

#[test]
fn a_corrupted_stored_set_is_refused_counted_and_rebuilt() {
    let Some(redis) = Redis::start() else {
        return;
    };
    let body = json!({"atmosphere": {"preset": "rayleigh-only"}, "quality": "draft"});
    let a = replica(&redis.url());
    let want = stable(answer(&a, "/v1/luts", &body).json());
    a.wait_for_metric("skyserve_store_written_bytes_total", 10.0, |v| v > 0.0);
    let mut conn = redis.conn();
    let keys: Vec<String> = redis::cmd("KEYS")
        .arg("skyserve:*:lut:*")
        .query(&mut conn)
        .expect("KEYS");
    assert_eq!(keys.len(), 1, "{keys:?}");
    let len: usize = redis::cmd("STRLEN")
        .arg(&keys[0])
        .query(&mut conn)
        .expect("STRLEN");
    let _: usize = redis::cmd("SETRANGE")
        .arg(&keys[0])
        .arg(len / 2)
        .arg("not a table")
        .query(&mut conn)
        .expect("SETRANGE");

    let b = replica(&redis.url());
    assert_eq!(stable(answer(&b, "/v1/luts", &body).json()), want);
    assert_eq!(b.metric("skyserve_store_corrupt_total"), 1.0);
    assert_eq!(b.metric("skyserve_lut_builds_total"), 1.0, "rebuilt");
    // The rebuilt set replaces the damaged one: a third replica loads it.
    b.wait_for_metric("skyserve_store_written_bytes_total", 10.0, |v| v > 0.0);
    let c = replica(&redis.url());
    assert_eq!(stable(answer(&c, "/v1/luts", &body).json()), want);
    assert_eq!(c.metric("skyserve_lut_builds_total"), 0.0);
    assert_eq!(c.metric("skyserve_store_corrupt_total"), 0.0);
}

#[test]
fn a_store_that_is_down_costs_no_request() {
    // A port nothing listens on (bound, then let go).
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let s = replica(&format!("redis://127.0.0.1:{port}"));
    let t0 = Instant::now();
    for (path, body) in requests().iter().take(3) {
        answer(&s, path, body);
    }
    assert_eq!(s.get(MAP).status, 200);
    assert!(s.metric("skyserve_store_errors_total") >= 1.0);
    assert!(s.metric("skyserve_lut_builds_total") >= 1.0);
    assert!(t0.elapsed() < Duration::from_secs(60));
}

#[test]
fn without_a_store_no_store_metric_is_exposed() {
    let s = Server::quiet(&[]);
    let text = s.get("/metrics").text();
    assert!(!text.contains("skyserve_store_"), "{text}");
}
