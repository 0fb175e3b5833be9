//! Golden answers: a fixed list of requests whose answers are stored under `tests/golden/`.
//!
//! A change to the code's shape must leave every answer as it was. A change that moves answers
//! on purpose regenerates the store (`SKYSERVE_GOLDEN_UPDATE=1 cargo test --release --test
//! golden`) and says in its commit by how much and why.
//!
//! The requests run in a fixed order on one server that builds nothing at start, so the
//! cache holds the same sets at each step on every run. JSON answers are compared field by
//! field: strings, booleans and integers exactly, floats to 1e-6 relative (a reordered sum
//! may move the last bits; anything larger is a change of answer). Maps are stored as the
//! files the server sent: the same bytes pass; otherwise the decoded pixels must agree to
//! the format's own precision (EXR 1e-6 relative, PNG ±1 level, RGBE one mantissa step).

mod common;

use common::{Resp, Server};
use serde_json::{Value, json};
use std::path::PathBuf;

/// Relative change of a float that still counts as the same answer.
const REL: f64 = 1e-6;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn updating() -> bool {
    std::env::var_os("SKYSERVE_GOLDEN_UPDATE").is_some()
}

/// Views every radiance request asks for: zenith, high and low sky, the horizon band on both
/// sides of the sun's vertical, toward and away from the sun, and the ground.
fn views() -> Value {
    json!([
        {"zenith_deg": 0},
        {"zenith_deg": 30, "azimuth_deg": 90},
        {"zenith_deg": 60, "azimuth_deg": 200},
        {"zenith_deg": 85, "azimuth_deg": 90},
        {"zenith_deg": 89.5, "azimuth_deg": 270},
        {"zenith_deg": 90.5, "azimuth_deg": 45},
        {"zenith_deg": 120, "azimuth_deg": 90},
        {"zenith_deg": 180}
    ])
}

fn radiance(atmosphere: Value, extra: Value) -> Value {
    let mut body = json!({
        "atmosphere": atmosphere,
        "sun": {"zenith_deg": 50, "azimuth_deg": 90},
        "views": views(),
    });
    for (k, v) in extra.as_object().into_iter().flatten() {
        body[k] = v.clone();
    }
    body
}

fn preset(name: &str) -> Value {
    json!({"preset": name})
}

/// One golden request: a name (the key in the store), the path, and the JSON body of a POST
/// (none for a GET).
struct Case {
    name: &'static str,
    path: String,
    body: Option<Value>,
}

fn post(name: &'static str, path: &str, body: Value) -> Case {
    Case {
        name,
        path: path.to_string(),
        body: Some(body),
    }
}

fn get(name: &'static str, path: &str) -> Case {
    Case {
        name,
        path: path.to_string(),
        body: None,
    }
}

fn cases() -> Vec<Case> {
    let sun = |z: f64, az: f64| json!({"zenith_deg": z, "azimuth_deg": az});
    let mut custom = json!({
        "bottom_radius_m": 6.36e6, "top_radius_m": 6.42e6,
        "wavelengths_nm": [680, 550, 440],
        "solar_irradiance": [1.5, 1.9, 1.8],
        "sun_angular_radius_rad": 0.004675,
        "ground_albedo": [0.3, 0.3, 0.3],
        "rayleigh": {"scattering_per_m": [5.8e-6, 1.35e-5, 3.31e-5], "scale_height_m": 8000},
    });
    custom["mie"] = json!({"scattering_per_m": [4e-6, 4e-6, 4e-6],
                           "extinction_per_m": [4.4e-6, 4.4e-6, 4.4e-6], "g": 0.76,
                           "scale_height_m": 1200});
    vec![
        // Radiance, every preset at every quality (scene plan: one observer, one sun).
        post(
            "earth-draft",
            "/v1/radiance",
            radiance(preset("earth"), json!({"quality": "draft"})),
        ),
        post(
            "earth-balanced",
            "/v1/radiance",
            radiance(preset("earth"), json!({})),
        ),
        post(
            "earth-high",
            "/v1/radiance",
            radiance(preset("earth"), json!({"quality": "high"})),
        ),
        post(
            "earth-balanced-luminance",
            "/v1/radiance",
            radiance(
                preset("earth"),
                json!({"units": "luminance", "include_sun_disc": true}),
            ),
        ),
        post(
            "hazy-draft",
            "/v1/radiance",
            radiance(preset("earth-hazy"), json!({"quality": "draft"})),
        ),
        post(
            "hazy-balanced",
            "/v1/radiance",
            radiance(preset("earth-hazy"), json!({})),
        ),
        post(
            "hazy-high-from-2km",
            "/v1/radiance",
            radiance(
                preset("earth-hazy"),
                json!({"quality": "high", "observer": {"altitude_m": 2000}, "sun": sun(70.0, 10.0)}),
            ),
        ),
        post(
            "rayleigh-draft",
            "/v1/radiance",
            radiance(preset("rayleigh-only"), json!({"quality": "draft"})),
        ),
        post(
            "rayleigh-balanced",
            "/v1/radiance",
            radiance(preset("rayleigh-only"), json!({})),
        ),
        post(
            "rayleigh-high",
            "/v1/radiance",
            radiance(preset("rayleigh-only"), json!({"quality": "high"})),
        ),
        post(
            "spectral-balanced-luminance",
            "/v1/radiance",
            radiance(preset("earth-spectral"), json!({"units": "luminance"})),
        ),
        // Twilight, from the ground and from 30 km.
        post(
            "earth-twilight-96",
            "/v1/radiance",
            radiance(preset("earth"), json!({"sun": sun(96.0, 90.0)})),
        ),
        post(
            "earth-sunset-90-30km",
            "/v1/radiance",
            radiance(
                preset("earth"),
                json!({"sun": sun(90.0, 0.0), "observer": {"altitude_m": 30000}}),
            ),
        ),
        // Orders asked for explicitly, and a user's own atmosphere object.
        post(
            "earth-single-scattering",
            "/v1/radiance",
            radiance(preset("earth"), json!({"max_orders": 1})),
        ),
        post(
            "earth-four-orders",
            "/v1/radiance",
            radiance(
                preset("earth"),
                json!({"max_orders": 4, "quality": "draft"}),
            ),
        ),
        post(
            "custom-balanced",
            "/v1/radiance",
            radiance(custom, json!({})),
        ),
        // An altitude set, then a sun it serves.
        post(
            "altitude-set",
            "/v1/luts",
            json!({"atmosphere": preset("rayleigh-only"), "domain": "altitude",
                   "observer": {"altitude_m": 1500}}),
        ),
        post(
            "altitude-set-radiance",
            "/v1/radiance",
            radiance(
                preset("rayleigh-only"),
                json!({"observer": {"altitude_m": 1500}, "sun": sun(75.0, 30.0)}),
            ),
        ),
        // Full sets: a hazy draft set, then views it answers (scene requests use a cached full set).
        post(
            "hazy-full-draft",
            "/v1/luts",
            json!({"atmosphere": preset("earth-hazy"), "quality": "draft"}),
        ),
        post(
            "hazy-full-draft-radiance",
            "/v1/radiance",
            radiance(
                preset("earth-hazy"),
                json!({"quality": "draft", "observer": {"altitude_m": 10000}}),
            ),
        ),
        post(
            "hazy-full-draft-space",
            "/v1/radiance",
            radiance(
                preset("earth-hazy"),
                json!({"quality": "draft", "observer": {"altitude_m": 400000},
                                                 "sun": sun(80.0, 0.0)}),
            ),
        ),
        post(
            "earth-space-balanced",
            "/v1/radiance",
            radiance(
                preset("earth"),
                json!({"observer": {"altitude_m": 100000}, "sun": sun(40.0, 180.0)}),
            ),
        ),
        // Transmittance: to the edge of the atmosphere or the ground, and over a distance.
        post(
            "transmittance-hazy",
            "/v1/transmittance",
            json!({"atmosphere": preset("earth-hazy"), "observer": {"altitude_m": 2},
                   "views": views()}),
        ),
        post(
            "transmittance-distance",
            "/v1/transmittance",
            json!({"atmosphere": preset("earth"), "observer": {"altitude_m": 500},
                   "views": views(), "distance_m": 20000}),
        ),
        // Maps: two small ones in each format.
        get(
            "map-earth-60.exr",
            "/v1/envmap?preset=earth&sun_zenith_deg=60&sun_azimuth_deg=90&width=64&format=exr",
        ),
        get(
            "map-hazy-85-disc.exr",
            "/v1/envmap?preset=earth-hazy&sun_zenith_deg=85&sun_azimuth_deg=250&width=48&format=exr&sun_disc=true&quality=draft",
        ),
        get(
            "map-earth-30-10km.hdr",
            "/v1/envmap?preset=earth&sun_zenith_deg=30&altitude_m=10000&width=64&format=hdr",
        ),
        get(
            "map-rayleigh-92.hdr",
            "/v1/envmap?preset=rayleigh-only&sun_zenith_deg=92&sun_azimuth_deg=180&width=64&format=hdr",
        ),
        get(
            "map-earth-45-luminance.png",
            "/v1/envmap?preset=earth&sun_zenith_deg=45&width=64&format=png&units=luminance",
        ),
        post(
            "map-hazy-post.png",
            "/v1/envmap",
            json!({"atmosphere": preset("earth-hazy"), "observer": {"altitude_m": 100},
                   "sun": sun(70.0, 300.0), "width": 64, "format": "png", "quality": "draft",
                   "exposure": 0.0002}),
        ),
    ]
}

fn send(s: &Server, c: &Case) -> Resp {
    match &c.body {
        Some(b) => s.post(&c.path, b),
        None => s.get(&c.path),
    }
}

/// What of a JSON answer is the answer: everything but the timings and the cache's state.
fn answer_of(mut v: Value) -> Value {
    if let Some(o) = v.as_object_mut() {
        for k in ["timing_ms", "build_ms", "cache", "kept"] {
            o.remove(k);
        }
    }
    v
}

/// The headers of a map that belong to its answer.
fn map_headers(r: &Resp) -> Value {
    let mut h = serde_json::Map::new();
    for k in ["content-type", "etag", "x-sky-plan", "x-sky-orders"] {
        h.insert(k.into(), json!(r.header(k)));
    }
    Value::Object(h)
}

/// Differences between `got` and `want`, as "path: what" lines; floats within [`REL`] pass
/// and only raise `max_rel`.
fn diff(path: &str, got: &Value, want: &Value, max_rel: &mut f64, out: &mut Vec<String>) {
    match (got, want) {
        (Value::Number(a), Value::Number(b)) if !(a.is_f64() || b.is_f64()) => {
            if a != b {
                out.push(format!("{path}: {a} (golden {b})"));
            }
        }
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (
                a.as_f64().unwrap_or(f64::NAN),
                b.as_f64().unwrap_or(f64::NAN),
            );
            let rel = if a == b {
                0.0
            } else {
                (a - b).abs() / a.abs().max(b.abs())
            };
            *max_rel = max_rel.max(rel);
            if rel.is_nan() || rel > REL {
                out.push(format!("{path}: {a} (golden {b}, {rel:.2e} relative)"));
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                diff(&format!("{path}[{i}]"), x, y, max_rel, out);
            }
        }
        (Value::Object(a), Value::Object(b)) => {
            for k in a.keys().chain(b.keys().filter(|k| !a.contains_key(*k))) {
                let (x, y) = (
                    a.get(k).unwrap_or(&Value::Null),
                    b.get(k).unwrap_or(&Value::Null),
                );
                diff(&format!("{path}.{k}"), x, y, max_rel, out);
            }
        }
        _ if got == want => {}
        _ => out.push(format!("{path}: {got} (golden {want})")),
    }
}

/// Decoded samples of a map, as floats, and the precision its format holds them to.
fn decode(name: &str, bytes: &[u8]) -> (Vec<f32>, Precision) {
    if name.ends_with(".exr") {
        let img = exr_decode::samples(bytes);
        return (img, Precision::Relative(REL as f32));
    }
    let format = if name.ends_with(".png") {
        image::ImageFormat::Png
    } else {
        image::ImageFormat::Hdr
    };
    let img = image::load_from_memory_with_format(bytes, format).expect("decode map");
    match format {
        image::ImageFormat::Png => (
            img.to_rgb8()
                .into_raw()
                .into_iter()
                .map(f32::from)
                .collect(),
            Precision::Absolute(1.0),
        ),
        // RGBE keeps 8 mantissa bits of the largest channel.
        _ => (img.to_rgb32f().into_raw(), Precision::Relative(1.0 / 128.0)),
    }
}

#[derive(Clone, Copy)]
enum Precision {
    Relative(f32),
    Absolute(f32),
}

/// The first RGB layer of an EXR file as a flat list of samples.
mod exr_decode {
    pub fn samples(bytes: &[u8]) -> Vec<f32> {
        use exr::prelude::*;
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .rgb_channels(
                |res, _| (res.width(), vec![0f32; res.width() * res.height() * 3]),
                |(w, px), pos, (r, g, b): (f32, f32, f32)| {
                    let i = (pos.y() * *w + pos.x()) * 3;
                    px[i] = r;
                    px[i + 1] = g;
                    px[i + 2] = b;
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(std::io::Cursor::new(bytes.to_vec()))
            .expect("decode exr");
        image.layer_data.channel_data.pixels.1
    }
}

fn compare_maps(name: &str, got: &[u8], want: &[u8], out: &mut Vec<String>) {
    if got == want {
        return;
    }
    let (a, precision) = decode(name, got);
    let (b, _) = decode(name, want);
    if a.len() != b.len() {
        out.push(format!("{name}: {} samples (golden {})", a.len(), b.len()));
        return;
    }
    let mut worst = 0f32;
    let mut bad = 0usize;
    for (x, y) in a.iter().zip(&b) {
        let off = match precision {
            Precision::Relative(p) => (x - y).abs() / (x.abs().max(y.abs()).max(1e-30) * p),
            Precision::Absolute(p) => (x - y).abs() / p,
        };
        worst = worst.max(off);
        bad += usize::from(off.is_nan() || off > 1.0);
    }
    if bad > 0 {
        out.push(format!(
            "{name}: {bad} of {} samples differ by more than the format's precision (worst {worst:.1}×)",
            a.len()
        ));
    }
}

#[test]
fn every_golden_request_answers_as_stored() {
    let dir = golden_dir();
    let store_path = dir.join("answers.json");
    // The answers are the point, not the latency: a hazy `high` scene takes several seconds
    // alone and more with other test binaries on the same two cores.
    let s = Server::quiet(&["--request-timeout", "300s"]);
    let mut store = serde_json::Map::new();
    let golden: Value = if updating() {
        Value::Null
    } else {
        let text = std::fs::read_to_string(&store_path)
            .expect("tests/golden/answers.json (make it with SKYSERVE_GOLDEN_UPDATE=1)");
        serde_json::from_str(&text).expect("golden JSON")
    };
    let mut problems = Vec::new();
    let mut max_rel = 0f64;
    for c in cases() {
        let r = send(&s, &c);
        assert_eq!(r.status, 200, "{}: {}", c.name, r.text());
        let is_map = c.path.starts_with("/v1/envmap");
        let answer = if is_map {
            let file = dir.join(c.name);
            std::fs::create_dir_all(&dir).expect("golden dir");
            if updating() {
                std::fs::write(&file, &r.body).expect("write golden map");
            } else {
                let want = std::fs::read(&file).expect("golden map");
                compare_maps(c.name, &r.body, &want, &mut problems);
            }
            map_headers(&r)
        } else {
            answer_of(r.json())
        };
        if !updating() {
            diff(
                c.name,
                &answer,
                &golden[c.name],
                &mut max_rel,
                &mut problems,
            );
        }
        store.insert(c.name.to_string(), answer);
    }
    if updating() {
        std::fs::create_dir_all(&dir).expect("golden dir");
        let text = serde_json::to_string_pretty(&Value::Object(store)).expect("json");
        std::fs::write(&store_path, text + "\n").expect("write golden answers");
        eprintln!("golden answers written to {}", store_path.display());
        return;
    }
    eprintln!("golden: largest relative change of a float {max_rel:.2e}");
    assert!(
        problems.is_empty(),
        "{} golden answers changed:\n{}",
        problems.len(),
        problems.join("\n")
    );
}
