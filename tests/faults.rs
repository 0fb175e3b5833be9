//! Faults, end to end on the real binary: replicas that hold different caches, slow and idle
//! clients, the connection cap, request-smuggling forms, oversized heads, clients that leave,
//! costly requests, and SIGTERM with a deadline (docs/reliability.md).

mod common;

use common::{Server, request};
use serde_json::json;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::process::Command;
use std::time::{Duration, Instant};

/// Sends raw bytes on a new connection and reads until the server closes it (or `wait`).
fn raw(addr: &str, bytes: &[u8], wait: Duration) -> (String, Duration) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(wait)).ok();
    let t0 = Instant::now();
    s.write_all(bytes).expect("write");
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    (String::from_utf8_lossy(&out).into_owned(), t0.elapsed())
}

fn is_problem(answer: &str, status: u16) -> bool {
    answer.starts_with(&format!("HTTP/1.1 {status} "))
        && answer
            .to_ascii_lowercase()
            .contains("content-type: application/problem+json")
        && answer.contains(&format!("\"status\":{status}"))
}

#[test]
fn a_prewarmed_and_a_cold_replica_give_the_same_bytes() {
    let warm = Server::start(&[]);
    let cold = Server::quiet(&[]);
    warm.wait_for_metric("skyserve_lut_cache_entries", 120.0, |v| v == 1.0);
    // A second set on the cold replica too, which must not answer the requests below.
    let hazy = json!({"atmosphere": {"preset": "earth-hazy"}, "quality": "draft"});
    assert_eq!(cold.post("/v1/luts", &hazy).status, 200);
    for path in [
        "/v1/envmap?preset=earth&sun_zenith_deg=60&sun_azimuth_deg=90&width=256&format=exr",
        "/v1/envmap?preset=earth-hazy&quality=draft&sun_zenith_deg=80&width=64&format=hdr",
        "/v1/envmap?preset=earth&altitude_m=2000&sun_zenith_deg=30&width=64&format=png",
    ] {
        let a = warm.get(path);
        let b = cold.get(path);
        assert_eq!((a.status, b.status), (200, 200), "{path}");
        assert_eq!(a.header("etag"), b.header("etag"), "{path}");
        assert!(a.body == b.body, "{path}: different bytes under one ETag");
        // And again from the image cache.
        assert!(cold.get(path).body == b.body, "{path}");
    }
    for body in [
        json!({"sun": {"zenith_deg": 40}, "views": [{"zenith_deg": 10}, {"zenith_deg": 95}]}),
        json!({"atmosphere": {"preset": "earth-hazy"}, "quality": "draft",
               "sun": {"zenith_deg": 70}, "views": [{"zenith_deg": 80}]}),
    ] {
        let a = warm.post("/v1/radiance", &body).json();
        let b = cold.post("/v1/radiance", &body).json();
        assert_eq!(a["radiance"], b["radiance"], "{body}");
    }
}

#[test]
fn content_length_with_transfer_encoding_is_refused() {
    let s = Server::quiet(&[]);
    let req = format!(
        "POST /v1/radiance HTTP/1.1\r\nHost: {}\r\nContent-Type: application/json\r\nContent-Length: 4\r\nTransfer-Encoding: chunked\r\n\r\n2\r\n{{}}\r\n0\r\n\r\n",
        s.addr
    );
    let (answer, _) = raw(&s.addr, req.as_bytes(), Duration::from_secs(5));
    assert!(is_problem(&answer, 400), "{answer}");
    assert!(answer.contains("Transfer-Encoding"), "{answer}");
}

#[test]
fn oversized_request_lines_and_headers_are_problems() {
    let s = Server::quiet(&[]);
    for (len, what) in [(10_000, "ours"), (200_000, "hyper's")] {
        let path = format!("/v1/envmap?preset=earth&x={}", "a".repeat(len));
        let (answer, _) = raw(
            &s.addr,
            format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes(),
            Duration::from_secs(5),
        );
        let status = if answer.starts_with("HTTP/1.1 414") {
            414
        } else {
            431
        };
        assert!(is_problem(&answer, status), "{what}: {answer:.300}");
    }
    for len in [40_000, 300_000] {
        let (answer, _) = raw(
            &s.addr,
            format!(
                "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: {}\r\n\r\n",
                "b".repeat(len)
            )
            .as_bytes(),
            Duration::from_secs(5),
        );
        assert!(is_problem(&answer, 431), "{len}: {answer:.300}");
    }
    assert_eq!(s.get("/healthz").status, 200);
}

#[test]
fn slow_heads_and_idle_connections_are_closed() {
    let s = Server::quiet(&["--header-read-timeout", "300ms", "--idle-timeout", "500ms"]);
    // Slowloris: half a head, then nothing.
    let (answer, took) = raw(
        &s.addr,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n",
        Duration::from_secs(10),
    );
    assert!(took < Duration::from_secs(5), "open for {took:?}: {answer}");
    // Idle: a connection that sends nothing at all.
    let (_, took) = raw(&s.addr, b"", Duration::from_secs(10));
    assert!(
        took < Duration::from_secs(5),
        "idle connection open for {took:?}"
    );
    // Keep-alive after an answer: closed once idle.
    let (answer, took) = raw(
        &s.addr,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n",
        Duration::from_secs(10),
    );
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    assert!(took < Duration::from_secs(5), "kept open for {took:?}");
}

#[test]
fn connections_over_the_cap_get_a_503_problem_and_others_go_on() {
    let s = Server::quiet(&["--max-connections", "4", "--idle-timeout", "30s"]);
    let held: Vec<TcpStream> = (0..4)
        .map(|_| TcpStream::connect(&s.addr).expect("connect"))
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let (answer, _) = raw(
        &s.addr,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n",
        Duration::from_secs(5),
    );
    assert!(is_problem(&answer, 503), "{answer}");
    assert!(
        answer.to_ascii_lowercase().contains("retry-after"),
        "{answer}"
    );
    drop(held);
    // Crowded connections (over three quarters of the cap) are closed when idle; the slots
    // come back.
    let t0 = Instant::now();
    loop {
        let r = request(&s.addr, "GET", "/healthz", &[], b"");
        if r.status == 200 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "{}", r.text());
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(s.metric("skyserve_connections_refused_total") >= 1.0);
}

#[test]
fn costly_requests_are_refused_before_any_work() {
    let s = Server::quiet(&[]);
    let orders = s.post(
        "/v1/luts",
        &json!({"atmosphere": {"preset": "earth"}, "max_orders": 256, "tolerance": 1e-300}),
    );
    assert_eq!(orders.status, 422, "{}", orders.text());
    assert_eq!(orders.json()["field"], "max_orders");
    let tol = s.post(
        "/v1/luts",
        &json!({"atmosphere": {"preset": "earth"}, "tolerance": 1e-300}),
    );
    assert_eq!(tol.status, 422, "{}", tol.text());
    assert_eq!(tol.json()["field"], "tolerance");
    let mut spectral = s.get("/v1/presets").json()["presets"][0]["atmosphere"].clone();
    let wl: Vec<f64> = (0..64).map(|i| 380.0 + 5.0 * f64::from(i)).collect();
    spectral["wavelengths_nm"] = json!(wl);
    spectral["ground_albedo"] = json!(vec![0.3; 64]);
    let wide = s.post(
        "/v1/luts",
        &json!({"atmosphere": spectral, "quality": "high"}),
    );
    assert!(matches!(wide.status, 413 | 422), "{}", wide.text());
    if wide.status == 413 {
        assert_eq!(wide.json()["field"], "atmosphere.wavelengths_nm");
    }
    assert_eq!(s.metric("skyserve_lut_builds_total"), 0.0);
}

#[test]
fn a_queued_build_whose_clients_left_frees_its_place() {
    let s = Server::quiet(&[
        "--workers",
        "1",
        "--queue",
        "1",
        "--request-timeout",
        "120s",
    ]);
    // Holds the only worker for a while.
    let busy = s.post_in_background("/v1/luts", &json!({"atmosphere": {"preset": "earth-hazy"}}));
    s.wait_for_metric("skyserve_work_running", 30.0, |v| v == 1.0);
    // A second build queues; its client leaves.
    {
        let body = serde_json::to_vec(
            &json!({"atmosphere": {"preset": "rayleigh-only"}, "quality": "draft"}),
        )
        .expect("json");
        let mut c = TcpStream::connect(&s.addr).expect("connect");
        let head = format!(
            "POST /v1/luts HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            body.len()
        );
        c.write_all(head.as_bytes()).expect("write");
        c.write_all(&body).expect("write");
        s.wait_for_metric("skyserve_work_queued", 30.0, |v| v == 1.0);
    }
    s.wait_for_metric("skyserve_lut_builds_abandoned_total", 30.0, |v| v == 1.0);
    // Its place is free: a third build is admitted, not refused.
    let third = s.post(
        "/v1/luts",
        &json!({"atmosphere": {"preset": "earth"}, "quality": "draft"}),
    );
    // (It may still wait past the request timeout behind the busy build on a loaded machine:
    // a 503 timeout, never a 503 busy.)
    assert!(
        third.status == 200 || third.json()["type"] == "urn:skyserve:problem:timeout",
        "{}",
        third.text()
    );
    assert_eq!(busy.join().expect("busy").status, 200);
    let text = s.get("/metrics").text();
    assert!(
        text.contains(r#"skyserve_http_disconnected_total{method="POST",route="/v1/luts"} 1"#),
        "{text}"
    );
}

#[test]
fn sigterm_drains_for_at_most_the_grace_then_exits_zero() {
    let mut s = Server::quiet(&["--shutdown-grace", "1s"]);
    // A build far longer than the grace.
    let _client = s.post_in_background(
        "/v1/luts",
        &json!({"atmosphere": {"preset": "earth-hazy"}, "quality": "high"}),
    );
    s.wait_for_metric("skyserve_work_running", 30.0, |v| v == 1.0);
    let pid = s.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .expect("kill")
            .success()
    );
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = s.child.try_wait().expect("wait") {
            break st;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "did not exit within the grace"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(0));
}

#[test]
fn maps_held_by_slow_readers_are_bounded_in_bytes() {
    // A 2048-wide EXR is 25 MB: more than loopback's socket buffers take, so a client that
    // never reads keeps most of it in the server; two of them would pass the 40 MiB budget.
    let s = Server::quiet(&["--flight-bytes", "40MiB"]);
    let map = |zenith: u32| {
        format!("/v1/envmap?sun_zenith_deg={zenith}&quality=draft&width=2048&format=exr")
    };
    let mut slow = TcpStream::connect(&s.addr).expect("connect");
    let head = format!("GET {} HTTP/1.1\r\nHost: x\r\n\r\n", map(30));
    slow.write_all(head.as_bytes()).expect("write");
    // Its answer starts (the status line arrives), then the client stops reading.
    let mut first = [0u8; 12];
    slow.read_exact(&mut first).expect("status line");
    assert_eq!(&first, b"HTTP/1.1 200");
    let t0 = Instant::now();
    while s.metric("skyserve_image_flight_bytes") < 20e6 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the slow answer never counted"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let refused = s.get(&map(40));
    assert_eq!(refused.status, 503, "{}", refused.text());
    assert!(
        refused.text().contains("--flight-bytes"),
        "{}",
        refused.text()
    );
    assert!(refused.header("retry-after").is_some());
    // The same map as the slow one shares its buffer: no new bytes, answered.
    assert_eq!(s.get(&map(30)).status, 200);
    // Once the slow client goes, its bytes are released and the other map is served.
    drop(slow);
    let t0 = Instant::now();
    loop {
        let r = s.get(&map(40));
        if r.status == 200 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "{}", r.text());
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(s.metric("skyserve_image_flight_bytes"), 0.0);
}
