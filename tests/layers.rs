//! The layers every route shares, end to end on the real binary: metrics names, the request
//! timeout, CORS, compression of JSON (and never of maps), the `Server` header and
//! `GET /v1/version`, and the envmap headers and width rules.

mod common;

use common::{Resp, Server};
use serde_json::{Value, json};
use std::collections::BTreeSet;
use std::io::Read;

/// Every sample name of `/metrics` with its label names, as the service exposed them before
/// `prometheus-client` wrote them (captured from that binary after a LUT build, a map, a 404
/// and a scrape). Dashboards and alerts are written against these: none may change.
const METRICS: [&str; 22] = [
    "skyserve_http_request_duration_seconds_bucket{le,method,route}",
    "skyserve_http_request_duration_seconds_count{method,route}",
    "skyserve_http_request_duration_seconds_sum{method,route}",
    "skyserve_http_requests_total{method,route,status}",
    "skyserve_lut_build_seconds_bucket{le}",
    "skyserve_lut_build_seconds_count",
    "skyserve_lut_build_seconds_sum",
    "skyserve_lut_builds_in_flight",
    "skyserve_lut_builds_total",
    "skyserve_lut_cache_bytes",
    "skyserve_lut_cache_capacity_bytes",
    "skyserve_lut_cache_coalesced_total",
    "skyserve_lut_cache_entries",
    "skyserve_lut_cache_evictions_total",
    "skyserve_lut_cache_hits_total",
    "skyserve_lut_cache_misses_total",
    "skyserve_lut_cache_not_kept_total",
    "skyserve_work_queue_capacity",
    "skyserve_work_queued",
    "skyserve_work_rejected_total",
    "skyserve_work_running",
    "skyserve_workers",
];

/// Samples added since, for what the reliability work measures apart (queue wait, connections,
/// abandoned builds, the image cache). `skyserve_http_disconnected_total{method,route}`
/// appears only once a client has left early (tests/faults.rs checks it).
const ADDED_METRICS: [&str; 9] = [
    "skyserve_connections_refused_total",
    "skyserve_connections_total",
    "skyserve_image_cache_hits_total",
    "skyserve_image_cache_misses_total",
    "skyserve_image_flight_bytes",
    "skyserve_lut_builds_abandoned_total",
    "skyserve_lut_queue_wait_seconds_bucket{le}",
    "skyserve_lut_queue_wait_seconds_count",
    "skyserve_lut_queue_wait_seconds_sum",
];

/// `name{label,label}` of a sample line (label names sorted), or the bare name.
fn sample_shape(line: &str) -> String {
    let head = line.rsplit_once(' ').map_or(line, |(h, _)| h);
    match head.split_once('{') {
        None => head.to_string(),
        Some((name, labels)) => {
            let mut keys: Vec<&str> = labels
                .trim_end_matches('}')
                .split(',')
                .filter_map(|kv| kv.split_once('=').map(|(k, _)| k))
                .collect();
            keys.sort_unstable();
            format!("{name}{{{}}}", keys.join(","))
        }
    }
}

#[test]
fn metrics_keep_every_name_and_label_set() {
    let s = Server::quiet(&[]);
    let lut = s.post(
        "/v1/luts",
        &json!({"atmosphere": {"preset": "rayleigh-only"}, "quality": "draft"}),
    );
    assert_eq!(lut.status, 200, "{}", lut.text());
    assert_eq!(s.get("/v1/nothing").status, 404);
    let m = s.get("/metrics");
    assert_eq!(m.status, 200);
    let text = m.text();
    let shapes: BTreeSet<String> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(sample_shape)
        .collect();
    let want: BTreeSet<String> = METRICS
        .iter()
        .chain(&ADDED_METRICS)
        .map(|s| s.to_string())
        .collect();
    assert_eq!(shapes, want, "{text}");
    // Labels as before: the route pattern (or `unmatched`), never the raw path.
    assert!(
        text.contains(
            r#"skyserve_http_requests_total{method="POST",route="/v1/luts",status="200"} 1"#
        ),
        "{text}"
    );
    assert!(
        text.contains(
            r#"skyserve_http_requests_total{method="GET",route="unmatched",status="404"} 1"#
        ),
        "{text}"
    );
}

fn assert_problem(r: &Resp, status: u16, kind: &str) {
    assert_eq!(r.status, status, "{}", r.text());
    assert_eq!(r.header("content-type"), Some("application/problem+json"));
    let p = r.json();
    assert_eq!(p["status"], status, "{p}");
    assert_eq!(p["type"], kind, "{p}");
}

#[test]
fn a_request_over_the_timeout_is_a_503_problem() {
    // A hazy set at high quality takes seconds to build; 50 ms is far too short.
    let s = Server::quiet(&["--request-timeout", "50ms"]);
    let r = s.post(
        "/v1/luts",
        &json!({"atmosphere": {"preset": "earth-hazy"}, "quality": "high"}),
    );
    assert_problem(&r, 503, "urn:skyserve:problem:timeout");
    assert_eq!(r.header("retry-after"), Some("1"));
    assert!(
        r.json()["detail"]
            .as_str()
            .unwrap_or_default()
            .contains("0.05 s")
    );
    // Fast routes are answered as usual.
    assert_eq!(s.get("/healthz").status, 200);
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_skyserve"))
        .args(["serve", "--request-timeout", "soon"])
        .output()
        .expect("run");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("50ms"));
}

fn preflight(s: &Server, origin: &str) -> Resp {
    s.request(
        "OPTIONS",
        "/v1/radiance",
        &[
            ("Origin", origin),
            ("Access-Control-Request-Method", "POST"),
            ("Access-Control-Request-Headers", "content-type"),
        ],
        b"",
    )
}

#[test]
fn cors_allows_any_origin_unless_one_is_named() {
    let s = Server::quiet(&[]);
    let p = preflight(&s, "https://viewer.example");
    assert_eq!(p.status, 200, "{}", p.text());
    assert_eq!(p.header("access-control-allow-origin"), Some("*"));
    let methods = p.header("access-control-allow-methods").unwrap_or_default();
    assert!(
        methods.contains("GET") && methods.contains("POST"),
        "{methods}"
    );
    let headers = p.header("access-control-allow-headers").unwrap_or_default();
    assert!(headers.contains("content-type"), "{headers}");
    // A simple cross-origin GET is answered with the header, and scripts may read the tags.
    let g = s.request(
        "GET",
        "/healthz",
        &[("Origin", "https://viewer.example")],
        b"",
    );
    assert_eq!(g.header("access-control-allow-origin"), Some("*"));
    assert!(
        g.header("access-control-expose-headers")
            .is_some_and(|h| h.contains("etag") && h.contains("x-sky-cache"))
    );

    let only = Server::quiet(&["--cors-origin", "https://viewer.example"]);
    let p = preflight(&only, "https://viewer.example");
    assert_eq!(
        p.header("access-control-allow-origin"),
        Some("https://viewer.example")
    );
    let other = preflight(&only, "https://elsewhere.example");
    assert_eq!(other.header("access-control-allow-origin"), None);
    let g = only.request(
        "GET",
        "/healthz",
        &[("Origin", "https://elsewhere.example")],
        b"",
    );
    assert_eq!(g.header("access-control-allow-origin"), None);
}

fn gunzip(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(bytes)
        .read_to_end(&mut out)
        .expect("gunzip");
    out
}

#[test]
fn json_is_compressed_when_asked_and_maps_never_are() {
    let s = Server::quiet(&[]);
    let plain = s.get("/v1/presets");
    assert_eq!(plain.header("content-encoding"), None);
    let gz = s.request("GET", "/v1/presets", &[("Accept-Encoding", "gzip")], b"");
    assert_eq!(gz.status, 200);
    assert_eq!(gz.header("content-encoding"), Some("gzip"));
    assert!(gz.body.len() < plain.body.len(), "not smaller");
    assert!(gunzip(&gz.body) == plain.body, "decompressed JSON differs");
    let br = s.request("GET", "/v1/presets", &[("Accept-Encoding", "br")], b"");
    assert_eq!(br.header("content-encoding"), Some("br"));
    // Problems are JSON too.
    let p = s.request("GET", "/v1/nothing", &[("Accept-Encoding", "gzip")], b"");
    assert_eq!(p.header("content-encoding"), Some("gzip"));
    let problem: Value = serde_json::from_slice(&gunzip(&p.body)).expect("problem JSON");
    assert_eq!(problem["status"], 404);

    for format in ["exr", "hdr", "png"] {
        let path = format!("/v1/envmap?sun_zenith_deg=60&width=32&quality=draft&format={format}");
        let want = s.get(&path);
        let r = s.request("GET", &path, &[("Accept-Encoding", "gzip, br")], b"");
        assert_eq!(r.status, 200, "{format}: {}", r.text());
        assert_eq!(r.header("content-encoding"), None, "{format}");
        assert!(r.body == want.body, "{format}: bytes differ");
    }
}

#[test]
fn version_is_served_and_named_in_every_answer() {
    let s = Server::quiet(&[]);
    let v = s.get("/v1/version");
    assert_eq!(v.status, 200);
    let server = format!("skyserve/{}", env!("CARGO_PKG_VERSION"));
    assert_eq!(v.header("server"), Some(server.as_str()));
    let v = v.json();
    assert_eq!(v["name"], "skyserve");
    assert_eq!(v["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(v["table_format_version"], 7);
    let commit = v["git_commit"].as_str().expect("git_commit");
    assert!(
        commit == "unknown" || commit.chars().all(|c| c.is_ascii_hexdigit()),
        "{commit}"
    );
    // Errors carry it too.
    assert_eq!(s.get("/v2").header("server"), Some(server.as_str()));
    // And `skyserve --version` says the same.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_skyserve"))
        .arg("--version")
        .output()
        .expect("run");
    let line = String::from_utf8_lossy(&out.stdout);
    assert!(
        line.contains(env!("CARGO_PKG_VERSION")) && line.contains(commit),
        "{line}"
    );
}

#[test]
fn a_hit_reports_no_build_time_of_its_own() {
    let s = Server::quiet(&[]);
    let path =
        "/v1/envmap?preset=rayleigh-only&sun_zenith_deg=40&width=16&format=hdr&quality=draft";
    let ms = |r: &Resp, h: &str| -> f64 {
        r.header(h)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {h}"))
    };
    let miss = s.get(path);
    assert_eq!(miss.header("x-sky-cache"), Some("miss"));
    let built = ms(&miss, "x-sky-build-ms");
    assert!(built > 0.0);
    assert_eq!(ms(&miss, "x-sky-original-build-ms"), built);
    let hit = s.get(path);
    assert_eq!(hit.header("x-sky-cache"), Some("hit"));
    assert_eq!(ms(&hit, "x-sky-build-ms"), 0.0);
    assert_eq!(ms(&hit, "x-sky-original-build-ms"), built);
}

#[test]
fn widths_are_even_and_at_least_eight() {
    let s = Server::quiet(&[]);
    let base = "/v1/envmap?sun_zenith_deg=60&quality=draft&format=hdr";
    for (width, why) in [
        (1001, "even"),
        (7, "at least 8"),
        (3, "at least 8"),
        (2, "at least 8"),
    ] {
        let r = s.get(&format!("{base}&width={width}"));
        assert_problem(&r, 422, "urn:skyserve:problem:invalid");
        let p = r.json();
        assert_eq!(p["field"], "width", "{p}");
        assert!(
            p["detail"].as_str().unwrap_or_default().contains(why),
            "{p}"
        );
        let post = s.post(
            "/v1/envmap",
            &json!({"sun": {"zenith_deg": 60}, "width": width, "quality": "draft"}),
        );
        assert_eq!(post.status, 422, "{}", post.text());
    }
    let r = s.get(&format!("{base}&width=8"));
    assert_eq!(r.status, 200, "{}", r.text());
    let img =
        image::load_from_memory_with_format(&r.body, image::ImageFormat::Hdr).expect("decode hdr");
    assert_eq!((img.width(), img.height()), (8, 4));
}
