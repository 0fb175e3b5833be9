//! The HTTP service end to end: each test starts the real `skyserve serve` binary on
//! 127.0.0.1:0 and talks HTTP/1.1 to it over TCP.

mod common;

use common::{Resp, Server};
use serde_json::{Value, json};
use std::process::Command;
use std::time::{Duration, Instant};

/// The `earth` preset with another ground albedo: a new atmosphere, the same table sizes.
fn earth_with_albedo(server: &Server, albedo: f64) -> Value {
    let presets = server.get("/v1/presets").json();
    let mut earth = presets["presets"]
        .as_array()
        .expect("presets")
        .iter()
        .find(|p| p["name"] == "earth")
        .expect("earth")["atmosphere"]
        .clone();
    let n = earth["wavelengths_nm"].as_array().map_or(0, Vec::len);
    earth["ground_albedo"] = json!(vec![albedo; n]);
    earth
}

fn radiance_request(atmosphere: Value, views: usize) -> Value {
    let views: Vec<Value> = (0..views)
        .map(|i| json!({"zenith_deg": 5.0 + 80.0 * i as f64 / views.max(1) as f64, "azimuth_deg": 37.0 * i as f64}))
        .collect();
    json!({
        "atmosphere": atmosphere,
        "sun": {"zenith_deg": 50, "azimuth_deg": 120},
        "views": views,
        "quality": "draft"
    })
}

fn assert_problem(r: &Resp, status: u16, mentions: &str, what: &str) {
    assert_eq!(r.status, status, "{what}: {}", r.text());
    assert_eq!(
        r.header("content-type"),
        Some("application/problem+json"),
        "{what}"
    );
    let p = r.json();
    for k in ["type", "title", "detail"] {
        assert!(p[k].is_string(), "{what}: problem lacks {k}: {p}");
    }
    assert_eq!(p["status"], status, "{what}");
    let detail = p["detail"].as_str().unwrap_or_default();
    assert!(
        detail.contains(mentions),
        "{what}: detail {detail:?} should mention {mentions:?}"
    );
}

#[test]
fn operational_routes_and_presets_answer_as_documented() {
    let s = Server::quiet(&[]);
    assert!(
        s.banner[1].contains("curl") && s.banner[1].contains(&s.addr),
        "{:?}",
        s.banner
    );

    let h = s.get("/healthz");
    assert_eq!(h.status, 200);
    assert_eq!(h.json(), json!({"status": "ok"}));

    let p = s.get("/v1/presets");
    assert_eq!(p.status, 200);
    let presets = p.json();
    let presets = presets["presets"].as_array().expect("array");
    let names: Vec<&str> = presets.iter().filter_map(|x| x["name"].as_str()).collect();
    assert_eq!(names, skyserve::atmosphere::PRESET_NAMES);
    for x in presets {
        let name = x["name"].as_str().unwrap_or_default();
        // Through text both ways: the test's JSON parser rounds the same text the same way.
        let core = skyserve::atmosphere::preset(name).expect("core preset");
        let core: Value =
            serde_json::from_str(&serde_json::to_string(&core).expect("json")).expect("json");
        assert_eq!(x["atmosphere"], core, "{name}");
    }

    let m = s.get("/metrics");
    assert_eq!(m.status, 200);
    assert!(
        m.header("content-type")
            .unwrap_or_default()
            .starts_with("application/openmetrics-text")
    );
    let text = m.text();
    for name in [
        "skyserve_http_requests_total{",
        "skyserve_http_request_duration_seconds_bucket{",
        "skyserve_lut_cache_hits_total ",
        "skyserve_lut_cache_misses_total ",
        "skyserve_lut_cache_evictions_total ",
        "skyserve_lut_cache_bytes ",
        "skyserve_lut_builds_total ",
        "skyserve_lut_build_seconds_count ",
    ] {
        assert!(text.contains(name), "/metrics lacks {name}:\n{text}");
    }
    assert!(
        text.contains(r#"route="/healthz",status="200"} 1"#),
        "{text}"
    );

    assert_problem(&s.get("/v2/nothing"), 404, "/v2/nothing", "unknown route");
    let r = s.request("DELETE", "/healthz", &[], b"");
    assert_problem(&r, 405, "DELETE", "wrong method");
}

#[test]
fn luts_are_built_once_then_found() {
    let s = Server::quiet(&[]);
    let req = json!({"atmosphere": {"preset": "rayleigh-only"}, "quality": "draft"});
    let a = s.post("/v1/luts", &req);
    assert_eq!(a.status, 200, "{}", a.text());
    let a = a.json();
    assert_eq!(a["cache"], "miss");
    assert_eq!(a["domain"], "full");
    assert_eq!(a["quality"], "draft");
    assert_eq!(a["kept"], true);
    assert!(a["id"].as_str().is_some_and(|id| id.len() == 32), "{a}");
    assert!(a["orders_computed"].as_u64().is_some_and(|n| n >= 2), "{a}");
    assert!(a["bytes"].as_u64().is_some_and(|n| n > 0), "{a}");
    assert!(a["build_ms"].as_f64().is_some_and(|t| t > 0.0), "{a}");
    assert!(!a["plan"]["built"].as_array().expect("built").is_empty());
    let skipped = a["plan"]["skipped"].to_string();
    assert!(
        skipped.contains("mie") && skipped.contains("ozone"),
        "{skipped}"
    );

    let b = s.post("/v1/luts", &req).json();
    assert_eq!(b["cache"], "hit");
    assert_eq!(b["id"], a["id"]);

    // A scene request is answered by its own scene set, never by the full set cached: what
    // answers a request may not depend on what else the cache holds.
    let scene = json!({"atmosphere": {"preset": "rayleigh-only"}, "quality": "draft",
        "domain": "scene", "sun": {"zenith_deg": 30}});
    let c = s.post("/v1/luts", &scene).json();
    assert_eq!(c["cache"], "miss", "{c}");
    assert_eq!(c["domain"], "scene", "{c}");
    assert_ne!(c["id"], a["id"]);
    assert_eq!(s.metric("skyserve_lut_builds_total"), 2.0);

    let no_sun = json!({"quality": "draft", "domain": "scene"});
    assert_problem(
        &s.post("/v1/luts", &no_sun),
        422,
        "sun",
        "scene without sun",
    );
    let sun_full = json!({"quality": "draft", "sun": {"zenith_deg": 1}});
    assert_problem(
        &s.post("/v1/luts", &sun_full),
        422,
        "sun",
        "sun with full domain",
    );
    let bad_domain = json!({"quality": "draft", "domain": "half"});
    assert_problem(
        &s.post("/v1/luts", &bad_domain),
        422,
        "domain",
        "unknown domain",
    );
}

#[test]
fn an_altitude_set_serves_every_sun_at_its_altitude() {
    let s = Server::quiet(&[]);
    let req = json!({"atmosphere": {"preset": "earth"}, "domain": "altitude",
        "observer": {"altitude_m": 250}});
    let a = s.post("/v1/luts", &req);
    assert_eq!(a.status, 200, "{}", a.text());
    let a = a.json();
    assert_eq!(a["domain"], "altitude", "{a}");
    assert!(a["scene"]["mu_s"].is_null(), "{a}");
    assert_eq!(a["orders"]["method"], "moments and transfer series", "{a}");
    // A second request for the altitude set finds it; a map at that altitude is answered
    // by its own scene set, not by the altitude set (the bytes would depend on the cache).
    assert_eq!(s.post("/v1/luts", &req).json()["cache"], "hit");
    let r = s.get("/v1/envmap?preset=earth&altitude_m=250&sun_zenith_deg=20&width=64&format=hdr");
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.header("x-sky-cache"), Some("miss"));
    assert_eq!(s.metric("skyserve_lut_builds_total"), 2.0);
    let with_sun = json!({"domain": "altitude", "sun": {"zenith_deg": 10}});
    assert_problem(
        &s.post("/v1/luts", &with_sun),
        422,
        "sun",
        "sun with altitude domain",
    );
}

#[test]
fn radiance_answers_with_cache_hit_or_miss() {
    let s = Server::quiet(&[]);
    let req = radiance_request(json!({"preset": "earth"}), 4);
    let a = s.post("/v1/radiance", &req);
    assert_eq!(a.status, 200, "{}", a.text());
    assert_eq!(a.header("x-sky-cache"), Some("miss"));
    let a = a.json();
    assert_eq!(a["cache"], "miss");
    let rows = a["radiance"].as_array().expect("radiance");
    assert_eq!(rows.len(), 4);
    for row in rows {
        let row = row.as_array().expect("row");
        // The Earth's eight wavelengths, the RGB three first.
        assert_eq!(row.len(), 8);
        assert!(
            row.iter()
                .all(|v| v.as_f64().is_some_and(|x| x.is_finite() && x > 0.0)),
            "{row:?}"
        );
    }
    assert!(a["orders_computed"].as_u64().is_some_and(|n| n >= 2));

    let b = s.post("/v1/radiance", &req);
    assert_eq!(b.header("x-sky-cache"), Some("hit"));
    let b = b.json();
    assert_eq!(b["cache"], "hit");
    assert_eq!(a["radiance"], b["radiance"]);

    // More views than are answered inline: the same answer, from the worker pool.
    let many = s.post(
        "/v1/radiance",
        &radiance_request(json!({"preset": "earth"}), 1500),
    );
    assert_eq!(many.status, 200, "{}", many.text());
    assert_eq!(many.json()["radiance"].as_array().map(Vec::len), Some(1500));

    // JSON Schema's integer is a value, not a spelling: `2.0` is the integer 2.
    let mut spelled = radiance_request(json!({"preset": "earth"}), 4);
    spelled["max_orders"] = json!(2.0);
    let r = s.post("/v1/radiance", &spelled);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["orders_computed"], 2);
}

#[test]
fn transmittance_builds_only_its_table_and_names_bad_fields() {
    let s = Server::quiet(&[]);
    let req = json!({
        "atmosphere": {"preset": "earth"},
        "observer": {"altitude_m": 0},
        "views": [{"zenith_deg": 0}, {"zenith_deg": 89, "azimuth_deg": 90}],
    });
    let a = s.post("/v1/transmittance", &req);
    assert_eq!(a.status, 200, "{}", a.text());
    assert!(
        a.header("x-sky-plan")
            .is_some_and(|p| p.contains("skipped=") && p.contains("single scattering"))
    );
    let a = a.json();
    let rows = a["transmittance"].as_array().expect("transmittance");
    let t = |i: usize, c: usize| rows[i][c].as_f64().expect("number");
    for c in 0..3 {
        assert!(t(0, c) > 0.0 && t(0, c) < 1.0, "{rows:?}");
        // The horizon ray crosses ~38× the air mass of the zenith one.
        assert!(t(1, c) < t(0, c), "{rows:?}");
    }
    // Blue is scattered more than red.
    assert!(t(0, 2) < t(0, 0), "{rows:?}");
    let skipped: Vec<&str> = a["plan"]["skipped"]
        .as_array()
        .expect("skipped")
        .iter()
        .filter_map(|i| i["what"].as_str())
        .collect();
    assert!(skipped.contains(&"multiple scattering"), "{skipped:?}");
    // A segment: 1 km up transmits more than the whole column.
    let mut short = req.clone();
    short["distance_m"] = json!(1000.0);
    let b = s.post("/v1/transmittance", &short);
    assert_eq!(b.status, 200, "{}", b.text());
    assert_eq!(b.header("x-sky-cache"), Some("hit"));
    assert!(b.json()["transmittance"][0][0].as_f64().expect("number") > t(0, 0));
    let mut bad = req.clone();
    bad["distance_m"] = json!(-5.0);
    assert_problem(
        &s.post("/v1/transmittance", &bad),
        422,
        "distance_m",
        "negative distance",
    );
    let mut bad = req;
    bad["views"] = json!([]);
    assert_problem(&s.post("/v1/transmittance", &bad), 422, "views", "no views");
}

/// Width, height and pixels of an OpenEXR file, read with the `exr` crate.
fn decode_exr(bytes: &[u8]) -> (usize, usize, Vec<[f32; 3]>) {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |res, _| (res.width(), vec![[0f32; 3]; res.width() * res.height()]),
            |(w, px): &mut (usize, Vec<[f32; 3]>), pos, (r, g, b): (f32, f32, f32)| {
                px[pos.y() * *w + pos.x()] = [r, g, b];
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes.to_vec()))
        .expect("decode exr");
    let size = image.layer_data.size;
    let (_, pixels) = image.layer_data.channel_data.pixels;
    (size.width(), size.height(), pixels)
}

/// ZIP and PIZ are lossless: the same pixels in fewer bytes; half floats keep 11 bits of
/// mantissa (relative error ≤ 2⁻¹¹), in half the bytes or less. Each is its own ETag.
#[test]
fn exr_compression_and_half_floats_keep_the_pixels() {
    let s = Server::quiet(&[]);
    let q = "/v1/envmap?sun_zenith_deg=60&sun_azimuth_deg=90&width=256&quality=draft&format=exr";
    let plain = s.get(q);
    assert_eq!(plain.status, 200, "{}", plain.text());
    let (_, _, truth) = decode_exr(&plain.body);
    let mut tags = vec![plain.header("etag").map(str::to_string)];
    for (options, lossless) in [
        ("&compression=zip", true),
        ("&compression=piz", true),
        ("&compression=none&half=true", false),
        ("&compression=piz&half=true", false),
    ] {
        let r = s.get(&format!("{q}{options}"));
        assert_eq!(r.status, 200, "{options}: {}", r.text());
        assert!(
            r.body.len() < plain.body.len(),
            "{options}: {} bytes",
            r.body.len()
        );
        let (w, h, px) = decode_exr(&r.body);
        assert_eq!((w, h), (256, 128));
        for (a, b) in px.iter().zip(&truth) {
            for c in 0..3 {
                if lossless {
                    assert_eq!(a[c], b[c], "{options}");
                } else {
                    assert!(
                        (a[c] - b[c]).abs() <= b[c].abs() * 4.9e-4 + 1e-7,
                        "{options}: {a:?} {b:?}"
                    );
                }
            }
        }
        tags.push(r.header("etag").map(str::to_string));
    }
    let distinct: std::collections::HashSet<_> = tags.iter().collect();
    assert_eq!(
        distinct.len(),
        tags.len(),
        "one ETag per encoding: {tags:?}"
    );
    // The same options in the JSON body.
    let body = json!({"sun": {"zenith_deg": 60, "azimuth_deg": 90}, "width": 256,
        "quality": "draft", "format": "exr", "compression": "zip"});
    let post = s.post("/v1/envmap", &body);
    assert_eq!(post.status, 200, "{}", post.text());
    assert_eq!(post.header("etag"), tags[1].as_deref());
    // EXR options with another format change nothing, so they are refused.
    let r = s.get("/v1/envmap?sun_zenith_deg=60&width=64&format=hdr&compression=zip");
    assert_problem(&r, 422, "compression", "compression with hdr");
    let r = s.get(&format!("{q}&compression=lzw"));
    assert_problem(&r, 422, "compression", "unknown compression");
    let r = s.get(&format!("{q}&half=true&sun_disc=true"));
    assert_problem(&r, 422, "half", "the sun's disc in half floats");
}

#[test]
fn envmaps_decode_to_the_asked_size_with_finite_pixels() {
    let s = Server::quiet(&[]);
    let q = "sun_zenith_deg=60&sun_azimuth_deg=90&width=64&quality=draft";

    let exr = s.get(&format!("/v1/envmap?{q}&format=exr"));
    assert_eq!(exr.status, 200, "{}", exr.text());
    assert_eq!(exr.header("content-type"), Some("image/x-exr"));
    let (w, h, px) = decode_exr(&exr.body);
    assert_eq!((w, h), (64, 32));
    assert!(px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
    assert!(px.iter().flatten().any(|v| *v > 0.0), "a black sky");
    for name in [
        "x-sky-plan",
        "x-sky-orders",
        "x-sky-build-ms",
        "x-sky-cache",
        "etag",
    ] {
        assert!(exr.header(name).is_some(), "no {name} header");
    }
    assert_eq!(exr.header("cache-control"), Some("public, max-age=86400"));

    let hdr = s.get(&format!("/v1/envmap?{q}&format=hdr"));
    assert_eq!(hdr.status, 200, "{}", hdr.text());
    assert_eq!(hdr.header("content-type"), Some("image/vnd.radiance"));
    let img = image::load_from_memory_with_format(&hdr.body, image::ImageFormat::Hdr)
        .expect("decode hdr")
        .to_rgb32f();
    assert_eq!(img.dimensions(), (64, 32));
    assert!(img.pixels().flat_map(|p| p.0).all(f32::is_finite));

    let png = s.get(&format!("/v1/envmap?{q}&format=png&exposure=0.0002"));
    assert_eq!(png.status, 200, "{}", png.text());
    assert_eq!(png.header("content-type"), Some("image/png"));
    let img = image::load_from_memory_with_format(&png.body, image::ImageFormat::Png)
        .expect("decode png");
    assert_eq!((img.width(), img.height()), (64, 32));

    // The JSON body names the same scene: same tag, same bytes.
    let post = s.post(
        "/v1/envmap",
        &json!({"atmosphere": {"preset": "earth"}, "observer": {"altitude_m": 0},
                "sun": {"zenith_deg": 60, "azimuth_deg": 90}, "width": 64, "format": "exr",
                "quality": "draft"}),
    );
    assert_eq!(post.status, 200, "{}", post.text());
    assert_eq!(post.header("etag"), exr.header("etag"));
    assert!(post.body == exr.body, "POST and GET bodies differ");
    assert_eq!(s.metric("skyserve_lut_builds_total"), 1.0);
}

#[test]
fn a_second_request_is_a_hit_with_the_same_bytes_and_if_none_match_gives_304() {
    let s = Server::quiet(&[]);
    let path =
        "/v1/envmap?preset=rayleigh-only&sun_zenith_deg=80&width=32&format=hdr&quality=draft";
    let a = s.get(path);
    let b = s.get(path);
    assert_eq!((a.status, b.status), (200, 200));
    assert_eq!(a.header("x-sky-cache"), Some("miss"));
    assert_eq!(b.header("x-sky-cache"), Some("hit"));
    assert!(a.body == b.body, "bytes differ");
    let etag = a.header("etag").expect("etag").to_string();
    assert!(
        etag.starts_with('"') && etag.ends_with('"'),
        "strong tag: {etag}"
    );
    assert_eq!(b.header("etag"), Some(etag.as_str()));

    let c = s.request("GET", path, &[("If-None-Match", &etag)], b"");
    assert_eq!(c.status, 304);
    assert!(c.body.is_empty());
    assert_eq!(c.header("etag"), Some(etag.as_str()));
    let list = format!("\"other\", {etag}");
    assert_eq!(
        s.request("GET", path, &[("If-None-Match", &list)], b"")
            .status,
        304
    );
    let d = s.request("GET", path, &[("If-None-Match", "\"other\"")], b"");
    assert_eq!(d.status, 200);
    // Another format is another image, another tag.
    let png = s.get(&path.replace("format=hdr", "format=png"));
    assert_ne!(png.header("etag"), Some(etag.as_str()));
}

#[test]
fn fifty_concurrent_requests_for_a_new_atmosphere_build_once() {
    let s = Server::quiet(&[]);
    let req = radiance_request(earth_with_albedo(&s, 0.37), 3);
    let body = serde_json::to_vec(&req).expect("json");
    let barrier = std::sync::Barrier::new(50);
    let answers: Vec<Resp> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..50)
            .map(|_| {
                scope.spawn(|| {
                    barrier.wait();
                    s.request(
                        "POST",
                        "/v1/radiance",
                        &[("Content-Type", "application/json")],
                        &body,
                    )
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("client"))
            .collect()
    });
    let first = answers[0].json();
    for a in &answers {
        assert_eq!(a.status, 200, "{}", a.text());
        assert_eq!(a.json()["radiance"], first["radiance"]);
    }
    assert_eq!(s.metric("skyserve_lut_builds_total"), 1.0);
    let misses = s.metric("skyserve_lut_cache_misses_total");
    let coalesced = s.metric("skyserve_lut_cache_coalesced_total");
    let hits = s.metric("skyserve_lut_cache_hits_total");
    assert_eq!(misses - coalesced, 1.0, "one miss started the build");
    assert_eq!(misses + hits, 50.0);
}

#[test]
fn bad_input_gets_a_problem_naming_the_field() {
    let s = Server::quiet(&["--max-width", "1024", "--max-body-bytes", "16384"]);
    let ok_scene = |extra: Value| {
        let mut r =
            json!({"sun": {"zenith_deg": 30}, "views": [{"zenith_deg": 10}], "quality": "draft"});
        if let (Some(o), Some(e)) = (r.as_object_mut(), extra.as_object()) {
            for (k, v) in e {
                o.insert(k.clone(), v.clone());
            }
        }
        serde_json::to_vec(&r).expect("json")
    };
    let raw = |s: &str| s.as_bytes().to_vec();
    let cases: Vec<(&str, Vec<u8>, u16, &str)> = vec![
        (
            "non-finite number",
            raw(r#"{"sun": {"zenith_deg": 1e999}, "views": [{"zenith_deg": 1}]}"#),
            422,
            "sun.zenith_deg",
        ),
        (
            "non-finite in atmosphere",
            raw(
                r#"{"atmosphere": {"bottom_radius_m": -1e999}, "sun": {"zenith_deg": 1}, "views": [{"zenith_deg": 1}]}"#,
            ),
            422,
            "atmosphere.bottom_radius_m",
        ),
        (
            "string for a number",
            ok_scene(json!({"sun": {"zenith_deg": "thirty"}})),
            422,
            "sun.zenith_deg",
        ),
        (
            "out of range",
            ok_scene(json!({"sun": {"zenith_deg": 200}})),
            422,
            "sun.zenith_deg",
        ),
        (
            "view out of range",
            ok_scene(json!({"views": [{"zenith_deg": 10}, {"zenith_deg": -5}]})),
            422,
            "views[1].zenith_deg",
        ),
        (
            "unknown preset",
            ok_scene(json!({"atmosphere": {"preset": "mars"}})),
            422,
            "atmosphere.preset",
        ),
        (
            "unknown field",
            ok_scene(json!({"colour": "blue"})),
            422,
            "colour",
        ),
        (
            "unknown quality",
            ok_scene(json!({"quality": "ultra"})),
            422,
            "quality",
        ),
        (
            "missing field",
            raw(r#"{"sun": {"zenith_deg": 1}}"#),
            422,
            "views",
        ),
        ("wrong type", ok_scene(json!({"views": "up"})), 422, "views"),
        (
            "null for a number",
            ok_scene(json!({"tolerance": null})),
            422,
            "tolerance",
        ),
        (
            "null inside a view",
            ok_scene(json!({"views": [{"zenith_deg": 10}, {"zenith_deg": null}]})),
            422,
            "views[1].zenith_deg",
        ),
        (
            "a fraction for an integer",
            ok_scene(json!({"max_orders": 2.5})),
            422,
            "max_orders",
        ),
        ("no views", ok_scene(json!({"views": []})), 422, "views"),
        (
            "bad atmosphere",
            ok_scene(json!({"atmosphere": earth_bad_g(&s)})),
            422,
            "mie.g",
        ),
        (
            "malformed JSON",
            raw(r#"{"sun": {"zenith_deg": 1"#),
            400,
            "JSON",
        ),
        ("not JSON", raw("sun=1"), 400, "JSON"),
        // serde reads a struct from an array too; the schema says object.
        ("an array", raw("[]"), 422, "body"),
        (
            "an array of a sun",
            raw(r#"[{"zenith_deg": 1}]"#),
            422,
            "body",
        ),
        (
            "trailing garbage",
            raw(r#"{"sun": {"zenith_deg": 1}, "views": [{"zenith_deg": 1}]} x"#),
            400,
            "trailing",
        ),
    ];
    for (what, body, status, mentions) in cases {
        let r = s.request(
            "POST",
            "/v1/radiance",
            &[("Content-Type", "application/json")],
            &body,
        );
        assert_problem(&r, status, mentions, what);
        if status == 422 {
            assert!(
                r.json()["field"].as_str().is_some_and(
                    |f| f.contains(mentions.split('.').next_back().unwrap_or(mentions))
                ),
                "{what}: {}",
                r.text()
            );
        }
    }
    let r = s.request(
        "POST",
        "/v1/radiance",
        &[("Content-Type", "text/plain")],
        b"{}",
    );
    assert_problem(&r, 415, "Content-Type", "not declared JSON");
    let huge = radiance_request(json!({"preset": "earth"}), 600);
    let r = s.post("/v1/radiance", &huge);
    assert_problem(&r, 413, "body", "body over --max-body-bytes");

    let base = "/v1/envmap?sun_zenith_deg=30&quality=draft";
    let gets = [
        ("width 0", format!("{base}&width=0"), 422, "width"),
        (
            "width 1e9",
            format!("{base}&width=1000000000"),
            413,
            "width",
        ),
        (
            "width over the limit",
            format!("{base}&width=2048"),
            413,
            "1024",
        ),
        ("negative width", format!("{base}&width=-4"), 422, "width"),
        (
            "NaN",
            "/v1/envmap?sun_zenith_deg=NaN".to_string(),
            422,
            "sun_zenith_deg",
        ),
        (
            "inf",
            "/v1/envmap?sun_zenith_deg=10&altitude_m=inf".to_string(),
            422,
            "altitude_m",
        ),
        (
            "not a number",
            "/v1/envmap?sun_zenith_deg=high".to_string(),
            422,
            "sun_zenith_deg",
        ),
        (
            "missing sun",
            "/v1/envmap?width=64".to_string(),
            422,
            "sun_zenith_deg",
        ),
        (
            "unknown preset",
            format!("{base}&preset=mars"),
            422,
            "preset",
        ),
        (
            "unknown format",
            format!("{base}&format=gif"),
            422,
            "format",
        ),
        (
            "unknown parameter",
            format!("{base}&colour=blue"),
            422,
            "colour",
        ),
        (
            "repeated parameter",
            format!("{base}&width=64&width=32"),
            422,
            "width",
        ),
        (
            "bad exposure",
            format!("{base}&format=png&exposure=-1"),
            422,
            "exposure",
        ),
        (
            "bad bool",
            format!("{base}&sun_disc=maybe"),
            422,
            "sun_disc",
        ),
    ];
    for (what, path, status, mentions) in gets {
        assert_problem(&s.get(&path), status, mentions, what);
    }
    let posts = [
        (
            "width 0",
            json!({"sun": {"zenith_deg": 30}, "width": 0}),
            422,
            "width",
        ),
        (
            "width 1e9",
            json!({"sun": {"zenith_deg": 30}, "width": 1_000_000_000u64}),
            413,
            "width",
        ),
        (
            "fractional width",
            json!({"sun": {"zenith_deg": 30}, "width": 64.5}),
            422,
            "width",
        ),
        (
            "unknown format",
            json!({"sun": {"zenith_deg": 30}, "format": "gif"}),
            422,
            "format",
        ),
    ];
    for (what, body, status, mentions) in posts {
        assert_problem(&s.post("/v1/envmap", &body), status, mentions, what);
    }
    // Nothing above built anything, and the service still answers.
    assert_eq!(s.metric("skyserve_lut_builds_total"), 0.0);
    assert_eq!(s.get("/healthz").status, 200);
}

/// A full atmosphere whose Mie asymmetry breaks its rule.
fn earth_bad_g(s: &Server) -> Value {
    let mut a = earth_with_albedo(s, 0.1);
    a["mie"]["g"] = json!(1.5);
    a
}

#[test]
fn the_cache_stays_within_its_byte_bound() {
    // A cache smaller than one set: served, not kept.
    let tiny = Server::quiet(&["--cache-bytes", "1KiB"]);
    let first = tiny.post(
        "/v1/luts",
        &json!({"atmosphere": earth_with_albedo(&tiny, 0.11), "quality": "draft"}),
    );
    assert_eq!(first.status, 200, "{}", first.text());
    let first = first.json();
    assert_eq!(first["kept"], false);
    assert_eq!(tiny.metric("skyserve_lut_cache_bytes"), 0.0);
    assert_eq!(tiny.metric("skyserve_lut_cache_not_kept_total"), 1.0);
    let set_bytes = first["bytes"].as_u64().expect("bytes");

    // Room for two and a half sets: five atmospheres leave the last two.
    let bound = set_bytes * 5 / 2;
    let s = Server::quiet(&["--cache-bytes", &bound.to_string()]);
    let lut = |albedo: f64| {
        let r = s.post(
            "/v1/luts",
            &json!({"atmosphere": earth_with_albedo(&s, albedo), "quality": "draft"}),
        );
        assert_eq!(r.status, 200, "{}", r.text());
        r.json()
    };
    let albedos = [0.2, 0.3, 0.4, 0.5, 0.6];
    for a in albedos {
        let answer = lut(a);
        assert_eq!(answer["bytes"].as_u64(), Some(set_bytes));
        assert!(s.metric("skyserve_lut_cache_bytes") <= bound as f64);
        assert!(s.metric("skyserve_lut_cache_entries") <= 2.0);
    }
    assert_eq!(s.metric("skyserve_lut_cache_evictions_total"), 3.0);
    assert_eq!(s.metric("skyserve_lut_cache_bytes"), (2 * set_bytes) as f64);
    assert_eq!(lut(0.6)["cache"], "hit", "the most recent set is kept");
    assert_eq!(lut(0.2)["cache"], "miss", "the oldest set was evicted");
    assert!(s.metric("skyserve_lut_cache_bytes") <= bound as f64);
}

#[test]
fn a_full_queue_answers_503_with_retry_after() {
    let s = Server::quiet(&["--workers", "1", "--queue", "0"]);
    std::thread::scope(|scope| {
        // A balanced build (about a second or more here) holds the only worker.
        let slow = scope.spawn(|| s.post("/v1/luts", &json!({"atmosphere": {"preset": "earth"}})));
        s.wait_for_metric("skyserve_work_running", 30.0, |v| v == 1.0);
        // A scene request for the same set joins that build instead of queueing.
        let joined = scope.spawn(|| {
            s.post(
                "/v1/radiance",
                &json!({"sun": {"zenith_deg": 40}, "views": [{"zenith_deg": 0}]}),
            )
        });
        s.wait_for_metric("skyserve_lut_cache_coalesced_total", 30.0, |v| v == 1.0);
        let refused = s.post(
            "/v1/luts",
            &json!({"atmosphere": {"preset": "rayleigh-only"}, "quality": "draft"}),
        );
        assert_problem(&refused, 503, "busy", "queue full");
        // The backlog's expected time, whole seconds, at least 1.
        let retry: u64 = refused
            .header("retry-after")
            .and_then(|v| v.parse().ok())
            .expect("Retry-After in seconds");
        assert!(retry >= 1, "{retry}");
        let slow = slow.join().expect("slow");
        assert_eq!(slow.status, 200, "{}", slow.text());
        let joined = joined.join().expect("joined");
        assert_eq!(joined.status, 200, "{}", joined.text());
        assert_eq!(joined.json()["cache"], "miss");
    });
    assert_eq!(s.metric("skyserve_lut_builds_total"), 1.0);
    assert_eq!(s.metric("skyserve_work_rejected_total"), 1.0);
    let again = s.post(
        "/v1/luts",
        &json!({"atmosphere": {"preset": "rayleigh-only"}, "quality": "draft"}),
    );
    assert_eq!(again.status, 200, "{}", again.text());
}

#[test]
fn earth_is_ready_soon_after_start() {
    let s = Server::start(&[]);
    assert!(s.banner[0].contains("earth"), "{:?}", s.banner);
    s.wait_for_metric("skyserve_lut_cache_entries", 120.0, |v| v == 1.0);
    // Default quality (balanced), any sun: answered from the prebuilt full-domain set.
    let r = s.get("/v1/envmap?sun_zenith_deg=70&sun_azimuth_deg=200&width=32&format=hdr");
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.header("x-sky-cache"), Some("hit"));
    assert_eq!(s.metric("skyserve_lut_builds_total"), 1.0);
}

#[test]
fn sigterm_lets_in_flight_requests_finish_then_exits_zero() {
    let mut s = Server::quiet(&[]);
    let in_flight = s.post_in_background("/v1/luts", &json!({"atmosphere": {"preset": "earth"}}));
    s.wait_for_metric("skyserve_work_running", 30.0, |v| v == 1.0);
    let pid = s.child.id().to_string();
    let killed = Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .expect("kill");
    assert!(killed.success());
    let r = in_flight.join().expect("client");
    assert_eq!(r.status, 200, "{}", r.text());
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = s.child.try_wait().expect("wait") {
            break st;
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "did not exit");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(0));
}

/// (method, path) pairs of `openapi.yaml`: the keys under `paths:` and the HTTP methods
/// under each.
fn documented_routes(yaml: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut in_paths = false;
    let mut path = None;
    for line in yaml.lines() {
        let indent = line.len() - line.trim_start().len();
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        if indent == 0 {
            in_paths = t == "paths:";
            continue;
        }
        if !in_paths {
            continue;
        }
        if indent == 2 && t.ends_with(':') {
            path = Some(
                t.trim_end_matches(':')
                    .trim_matches(['"', '\''])
                    .to_string(),
            );
        } else if indent == 4 {
            let key = t.trim_end_matches(':');
            let methods = ["get", "post", "put", "patch", "delete", "head", "options"];
            if let (true, Some(p)) = (methods.contains(&key), &path) {
                out.push((key.to_ascii_uppercase(), p.clone()));
            }
        }
    }
    out
}

#[test]
fn openapi_documents_every_served_route_and_serves_every_documented_one() {
    let yaml = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
        .expect("openapi.yaml");
    assert!(yaml.starts_with("openapi: 3.1"), "OpenAPI 3.1");
    let mut documented = documented_routes(&yaml);
    documented.sort();
    let mut served: Vec<(String, String)> = skyserve::server::route_table()
        .into_iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    served.sort();
    assert_eq!(documented, served, "openapi.yaml and the router disagree");
    // Every preset enum of the spec lists exactly the presets served.
    let names = format!("[{}]", skyserve::atmosphere::PRESET_NAMES.join(", "));
    let enums: Vec<&str> = yaml
        .lines()
        .filter(|l| l.contains("enum: [earth"))
        .collect();
    assert!(enums.len() >= 3, "preset enums in openapi.yaml: {enums:?}");
    for line in enums {
        assert!(line.contains(&format!("enum: {names}")), "{line} ≠ {names}");
    }
    // And each is answered over HTTP by its route, not by the 404/405 fallbacks.
    let s = Server::quiet(&[]);
    for (method, path) in &documented {
        let r = s.request(method, path, &[("Content-Type", "application/json")], b"{}");
        assert!(
            ![404, 405].contains(&r.status),
            "{method} {path}: {}",
            r.status
        );
    }
}
