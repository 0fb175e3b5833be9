//! The medium for ray tracers: segments (aerial perspective) against the reference and against
//! the sky, composition of segments, transmittance against the medium's own coefficients, and
//! the three endpoints over HTTP.

mod common;

use common::Server;
use glam::{DQuat, DVec3};
use serde_json::{Value, json};
use skyserve::atmosphere::{Atmosphere, preset};
use skyserve::geometry::direction_from_angles;
use skyserve::lut::aerial::{SegmentLight, SegmentScratch};
use skyserve::lut::{Domain, LutOptions, LutSet};
use skyserve::reference::{self, ReferenceOptions};
use skyserve::render::units::{UnitConverter, Units};
use std::sync::{Arc, Mutex, OnceLock};

/// How many wavelengths a preset has.
fn channels_of(name: &str) -> usize {
    preset(name).map_or(0, |p| p.wavelengths_nm.len())
}

fn dir(zenith_deg: f64, azimuth_deg: f64) -> DVec3 {
    DVec3::from_array(direction_from_angles(
        zenith_deg.to_radians(),
        azimuth_deg.to_radians(),
    ))
}

fn atmosphere(name: &str) -> Arc<Atmosphere> {
    Arc::new(Atmosphere::new(&preset(name).expect("preset")).expect("valid"))
}

/// The set `/v1/segments` answers from: the full set at `balanced`, built once per preset for
/// every test of this file.
fn full_set(a: &Arc<Atmosphere>) -> &'static LutSet {
    static SETS: OnceLock<Mutex<Vec<(String, &'static LutSet)>>> = OnceLock::new();
    let key = a.key().as_str().to_string();
    let mut sets = SETS.get_or_init(Default::default).lock().expect("sets");
    if let Some((_, set)) = sets.iter().find(|(k, _)| *k == key) {
        return set;
    }
    let set: &'static LutSet = Box::leak(Box::new(LutSet::build_domain(
        Arc::clone(a),
        LutOptions::default(),
        Domain::Full,
    )));
    sets.push((key, set));
    set
}

/// Per channel: (transmittance, in-scatter, sun transmittance at the end).
fn segment(lut: &LutSet, r: f64, view: DVec3, sun: DVec3, d: f64) -> [Vec<f64>; 3] {
    let mut out = vec![SegmentLight::default(); lut.groups.len()];
    lut.segment(r, (view, sun), d, &mut SegmentScratch::default(), &mut out);
    let n = lut.atmosphere.channels();
    let lanes = |f: fn(&SegmentLight) -> glam::Vec4| -> Vec<f64> {
        out.iter()
            .flat_map(|s| f(s).to_array())
            .take(n)
            .map(f64::from)
            .collect()
    };
    [
        lanes(|s| s.transmittance),
        lanes(|s| s.inscatter),
        lanes(|s| s.sun_transmittance),
    ]
}

/// The end point of the segment of length d from (0, r, 0) along `view`, and the view and the
/// sun in the frame of that point (the planet is a sphere: its frame is the observer's rotated
/// so that the local up is +Y).
fn at_end(r: f64, view: DVec3, sun: DVec3, d: f64) -> (f64, DVec3, DVec3) {
    let y = DVec3::new(0.0, r, 0.0) + view * d;
    let rot = DQuat::from_rotation_arc(y.normalize(), DVec3::Y);
    (
        y.length(),
        (rot * view).normalize(),
        (rot * sun).normalize(),
    )
}

fn luminance(a: &Atmosphere, spectral: &[f64]) -> f64 {
    UnitConverter::new(a, Units::Luminance).to_srgb(spectral)[1]
}

/// The segments the bench checks too: horizontal, slanted up, up, and one that ends on the
/// ground; (zenith°, azimuth° from north, length m), the sun at azimuth 90°.
fn reference_segments() -> [(f64, f64, f64); 6] {
    skyserve::bench::aerial::CHECKED
}

/// In-scattered luminance of segments against the reference extended to finite segments
/// (its view ray stops at the segment's end): by day and at sunset, clear and hazy. The
/// reference's noise is stated and allowed for.
#[test]
fn segments_match_the_reference() {
    // (sky RMS by day, worst by day beyond 3σ, worst at sunset or on the ground beyond 3σ)
    let mut day_sq = (0f64, 0usize);
    let (mut day_worst, mut other_worst) = (0f64, 0f64);
    for name in ["earth", "earth-hazy"] {
        let a = atmosphere(name);
        let lut = full_set(&a);
        for sun_zenith in [50.0, 88.0] {
            let sun = dir(sun_zenith, 90.0);
            let r = a.bottom_radius + 10.0;
            for (z, az, d) in reference_segments() {
                let view = dir(z, az);
                let [_, inscatter, _] = segment(lut, r, view, sun, d);
                let opts = ReferenceOptions {
                    paths: 2048,
                    segment_m: Some(d),
                    ..Default::default()
                };
                let truth = reference::radiance(&a, r, view.to_array(), sun.to_array(), &opts);
                let (got, want) = (luminance(&a, &inscatter), luminance(&a, &truth.radiance));
                let sigma = luminance(&a, &truth.std_error).abs() / want;
                let err = got / want - 1.0;
                eprintln!(
                    "{name} sun {sun_zenith}° view ({z}°, {az}°) {d} m: segment {got:.4} \
                     reference {want:.4} ({:+.2} %, noise {:.2} %)",
                    100.0 * err,
                    100.0 * sigma
                );
                let beyond = err.abs() - 3.0 * sigma;
                if sun_zenith < 80.0 && z <= 90.0 {
                    day_sq = (day_sq.0 + err * err, day_sq.1 + 1);
                    day_worst = day_worst.max(beyond);
                } else {
                    other_worst = other_worst.max(beyond);
                }
            }
        }
    }
    let day_rms = (day_sq.0 / day_sq.1 as f64).sqrt();
    eprintln!(
        "segments: by day RMS {:.2} %, worst beyond 3σ {:.2} %; sunset and ground-ending \
         worst beyond 3σ {:.2} %",
        100.0 * day_rms,
        100.0 * day_worst,
        100.0 * other_worst
    );
    // docs/accuracy.md, "Aerial perspective", has the figures these bounds hold.
    assert!(day_rms < 0.025, "by day RMS {day_rms}");
    assert!(day_worst < 0.02, "by day worst {day_worst}");
    assert!(other_worst < 0.15, "sunset and ground worst {other_worst}");
}

/// A segment from x to z is the segment to y and, seen through it, the segment from y to z:
/// `L(x→z) = L(x→y) + T(x→y) L(y→z)` and `T(x→z) = T(x→y) T(y→z)` — what a renderer
/// relies on when it splits a ray, and what the textbook difference gets wrong when it cancels.
#[test]
fn segments_compose() {
    for name in ["earth", "earth-hazy"] {
        let a = atmosphere(name);
        let sun = dir(60.0, 90.0);
        let r = a.bottom_radius + 100.0;
        let lut = full_set(&a);
        for (z, az, d) in [
            (90.0, 90.0, 100.0),
            (90.0, 270.0, 1_000.0),
            (85.0, 0.0, 20_000.0),
            (60.0, 90.0, 40_000.0),
        ] {
            let view = dir(z, az);
            let [t_xz, l_xz, _] = segment(lut, r, view, sun, 2.0 * d);
            let [t_xy, l_xy, _] = segment(lut, r, view, sun, d);
            let (r_y, view_y, sun_y) = at_end(r, view, sun, d);
            // The far half from y: the full set serves every observer.
            let [t_yz, l_yz, _] = segment(lut, r_y, view_y, sun_y, d);
            for c in 0..a.channels() {
                let t = t_xy[c] * t_yz[c];
                assert!(
                    (t / t_xz[c] - 1.0).abs() < 2e-3,
                    "{name} T {t} vs {}",
                    t_xz[c]
                );
                let l = l_xy[c] + t_xy[c] * l_yz[c];
                let rel = l / l_xz[c] - 1.0;
                assert!(
                    rel.abs() < 0.02,
                    "{name} ({z}°, {az}°) {d} m channel {c}: halves {l} vs whole {} ({rel:+.4})",
                    l_xz[c]
                );
            }
        }
    }
}

/// A segment that reaches past the top of the atmosphere holds the sky's light along its view.
#[test]
fn a_segment_out_of_the_atmosphere_is_the_sky() {
    for name in ["earth", "earth-hazy"] {
        let a = atmosphere(name);
        let sun = dir(40.0, 90.0);
        let r = a.bottom_radius + 10.0;
        let lut = full_set(&a);
        for (z, az) in [
            (0.0, 0.0),
            (45.0, 90.0),
            (70.0, 200.0),
            (85.0, 90.0),
            (88.0, 270.0),
        ] {
            let view = dir(z, az);
            let [_, l, _] = segment(lut, r, view, sun, 1e9);
            let sky = skyserve::render::radiance(
                lut,
                r,
                view,
                sun,
                skyserve::render::RadianceParts { sun_disc: false },
            );
            let (got, want) = (luminance(&a, &l), luminance(&a, &sky));
            assert!(
                (got / want - 1.0).abs() < 0.02,
                "{name} ({z}°, {az}°): segment {got} vs sky {want}"
            );
        }
    }
}

/// A volume integrated by columns (each view once, its depths as running sums) holds the
/// per-segment froxels to the placement of the pieces: 0.07 % by day and 0.39 % at sunset over
/// every channel of this volume (docs/accuracy.md: 0.34 % at 550 nm over a 32³ one).
#[test]
fn columns_hold_the_segments_of_the_volume() {
    use skyserve::render::froxel::{AerialVolumeRequest, Froxels, aerial_volume};
    let a = atmosphere("earth");
    let lut = full_set(&a);
    for sun_zenith in [60.0, 88.0] {
        let body = json!({"sun": {"zenith_deg": sun_zenith, "azimuth_deg": 90},
                          "observer": {"altitude_m": 2}, "size": [8, 8, 16],
                          "camera": {"forward": {"zenith_deg": 85, "azimuth_deg": 90}}});
        let req: AerialVolumeRequest = serde_json::from_value(body).expect("request");
        let req = req.validate().expect("valid");
        let (_, by_segment) = aerial_volume(&req, lut, Froxels::Segments);
        let (_, by_column) = aerial_volume(&req, lut, Froxels::Columns);
        let worst = by_segment
            .iter()
            .zip(&by_column)
            .map(|(s, c)| ((*c as f64) / (*s as f64).max(1e-30) - 1.0).abs())
            .fold(0f64, f64::max);
        eprintln!("sun {sun_zenith}°: columns within {:.3} %", 100.0 * worst);
        assert!(
            worst < 5e-3,
            "sun {sun_zenith}°: columns differ by {worst:e}"
        );
    }
}

/// Segments that start in space, have no length, or end on the ground answer sensibly.
#[test]
fn edge_segments_answer_sensibly() {
    let a = atmosphere("earth");
    let sun = dir(30.0, 0.0);
    let lut = LutSet::build_domain(Arc::clone(&a), LutOptions::default(), Domain::Full);
    let r = a.bottom_radius + 10.0;
    // Zero length: nothing scattered, nothing lost.
    let [t, l, s] = segment(&lut, r, dir(80.0, 0.0), sun, 0.0);
    assert!(t.iter().all(|&v| (v - 1.0).abs() < 1e-6), "{t:?}");
    assert!(l.iter().all(|&v| v.abs() < 1e-9), "{l:?}");
    assert!(s.iter().all(|&v| v > 0.5 && v <= 1.0), "{s:?}");
    // Toward the ground, longer than the way to it: it stops there.
    let mut out = vec![SegmentLight::default(); lut.groups.len()];
    let end = lut.segment(
        r,
        (dir(180.0, 0.0), sun),
        1e6,
        &mut SegmentScratch::default(),
        &mut out,
    );
    assert!(
        end.on_ground && (end.distance - 10.0).abs() < 1e-6,
        "{end:?}"
    );
    // From space, away from the planet: nothing at all.
    let far = a.top_radius + 1e6;
    let [t, l, _] = segment(&lut, far, dir(0.0, 0.0), sun, 1e5);
    assert!(t.iter().all(|&v| v == 1.0) && l.iter().all(|&v| v == 0.0));
    // From space, down through the atmosphere: the light of the whole path.
    let [t, l, _] = segment(&lut, far, dir(180.0, 0.0), sun, 1e9);
    assert!(t.iter().all(|&v| v > 0.0 && v < 1.0), "{t:?}");
    assert!(l.iter().all(|&v| v > 0.0 && v.is_finite()), "{l:?}");
    // At night the end point sees no sun.
    let night = dir(120.0, 0.0);
    let [_, _, s] = segment(&lut, r, dir(90.0, 0.0), night, 1_000.0);
    assert!(s.iter().all(|&v| v == 0.0), "{s:?}");
}

fn medium_at(s: &Server, atmosphere: &Value, altitudes: &[f64]) -> Value {
    let r = s.post(
        "/v1/medium",
        &json!({"atmosphere": atmosphere, "altitudes_m": altitudes}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    r.json()
}

/// Over HTTP: the transmittance of a segment is `exp(−∫σt ds)` integrated from the
/// `/v1/medium` answer alone; the in-scatter of a segment to the top equals `/v1/radiance`; the
/// froxel volume's deepest slice along the camera's axis equals the segment of that depth.
#[test]
fn the_endpoints_agree_with_each_other() {
    let s = Server::quiet(&[]);
    let earth = json!({"preset": "earth"});
    let sun = json!({"zenith_deg": 60, "azimuth_deg": 90});
    // A segment 30 km long, slanted 5° up from 100 m.
    let (z, d, h0) = (85.0f64, 30_000.0f64, 100.0f64);
    let seg = s.post(
        "/v1/segments",
        &json!({"atmosphere": earth, "observer": {"altitude_m": h0}, "sun": sun,
                "segments": [{"zenith_deg": z, "azimuth_deg": 0, "distance_m": d},
                             {"zenith_deg": z, "azimuth_deg": 0, "distance_m": 1e9}]}),
    );
    assert_eq!(seg.status, 200, "{}", seg.text());
    let seg = seg.json();
    // ∫σt ds by the midpoint rule over 3000 pieces, σt from /v1/medium.
    let pieces = 3000;
    let m = medium_at(&s, &earth, &[0.0]);
    let rb = m["bottom_radius_m"].as_f64().expect("radius");
    let mu = z.to_radians().cos();
    let heights: Vec<f64> = (0..pieces)
        .map(|i| {
            let t = (i as f64 + 0.5) / pieces as f64 * d;
            let r0 = rb + h0;
            (t * t + 2.0 * r0 * mu * t + r0 * r0).sqrt() - rb
        })
        .collect();
    let m = medium_at(&s, &earth, &heights);
    for c in 0..3 {
        let tau: f64 = m["altitudes"]
            .as_array()
            .expect("altitudes")
            .iter()
            .map(|a| a["extinction"][c].as_f64().expect("σt") * d / pieces as f64)
            .sum();
        let t = seg["segments"][0]["transmittance"][c].as_f64().expect("T");
        assert!(
            ((-tau).exp() / t - 1.0).abs() < 2e-3,
            "channel {c}: exp(−τ) {} vs segment {t}",
            (-tau).exp()
        );
    }
    // To the top of the atmosphere: the sky's radiance along the same view.
    let sky = s.post(
        "/v1/radiance",
        &json!({"atmosphere": earth, "observer": {"altitude_m": h0}, "sun": sun,
                "views": [{"zenith_deg": z, "azimuth_deg": 0}]}),
    );
    let sky = sky.json();
    for c in 0..3 {
        let l = seg["segments"][1]["inscatter"][c].as_f64().expect("L");
        let want = sky["radiance"][0][c].as_f64().expect("sky");
        assert!((l / want - 1.0).abs() < 0.02, "channel {c}: {l} vs {want}");
    }
    // A 4×4×8 volume looking along that view: the centre ray's deepest slice.
    let vol = s.post(
        "/v1/aerial-volume",
        &json!({"atmosphere": earth, "observer": {"altitude_m": h0}, "sun": sun,
                "camera": {"forward": {"zenith_deg": z, "azimuth_deg": 0}, "fov_y_deg": 1e-3},
                "size": [1, 1, 8], "near_m": 100, "far_m": d, "units": "radiance"}),
    );
    assert_eq!(vol.status, 200, "{}", vol.text());
    assert_eq!(vol.header("content-type"), Some("application/octet-stream"));
    let n = u32::from_le_bytes(vol.body[..4].try_into().expect("length")) as usize;
    let header: Value = serde_json::from_slice(&vol.body[4..4 + n]).expect("header");
    assert_eq!(header["size"], json!([1, 1, 8]));
    let channels = header["channels"].as_array().expect("channels").len();
    // In-scatter then transmittance, per wavelength.
    let k = channels_of("earth");
    assert_eq!(channels, 2 * k);
    let data: Vec<f32> = vol.body[4 + n..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().expect("f32")))
        .collect();
    assert_eq!(data.len(), 8 * channels);
    // The volume integrates each view once and reads its depths as running sums, so it
    // differs from the segment by the placement of the pieces alone (docs/accuracy.md: at
    // most 0.34 % over a 32³ volume of `earth`).
    let last = &data[7 * channels..];
    for c in 0..3 {
        let l = seg["segments"][0]["inscatter"][c].as_f64().expect("L");
        let t = seg["segments"][0]["transmittance"][c].as_f64().expect("T");
        let (dl, dt) = (last[c] as f64 / l - 1.0, last[k + c] as f64 / t - 1.0);
        assert!(dl.abs() < 5e-3, "in-scatter {c}: {dl:+e}");
        assert!(dt.abs() < 2e-3, "transmittance {c}: {dt:+e}");
    }
    // Slices deepen and so do their light and their loss.
    for i in 1..8 {
        assert!(data[i * channels] >= data[(i - 1) * channels]);
        assert!(data[i * channels + k] <= data[(i - 1) * channels + k]);
    }
}

/// A volume of an atmosphere the server did not prewarm is answered from the camera's own
/// scene set (built in tens of milliseconds, not the full set's seconds), and stays near the
/// full set's segment of the same depth: its orders ≥ 2 are the transfer series'.
#[test]
fn a_cold_volume_is_answered_from_the_cameras_scene_set() {
    let s = Server::quiet(&[]);
    let common = json!({"atmosphere": {"preset": "rayleigh-only"}, "observer": {"altitude_m": 2},
                        "sun": {"zenith_deg": 50, "azimuth_deg": 90}});
    let mut body = common.clone();
    body["camera"] = json!({"forward": {"zenith_deg": 80, "azimuth_deg": 90}, "fov_y_deg": 1e-3});
    body["size"] = json!([1, 1, 4]);
    body["far_m"] = json!(20_000);
    let vol = s.post("/v1/aerial-volume", &body);
    assert_eq!(vol.status, 200, "{}", vol.text());
    let k = channels_of("rayleigh-only");
    let plan = vol.header("x-sky-plan").unwrap_or_default().to_string();
    assert!(plan.contains("sky view"), "not a scene plan: {plan}");
    let n = u32::from_le_bytes(vol.body[..4].try_into().expect("length")) as usize;
    let data: Vec<f32> = vol.body[4 + n..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().expect("f32")))
        .collect();
    let mut body = common;
    body["segments"] = json!([{"zenith_deg": 80, "azimuth_deg": 90, "distance_m": 20_000}]);
    let seg = s.post("/v1/segments", &body).json();
    for c in 0..3 {
        let l = seg["segments"][0]["inscatter"][c].as_f64().expect("L");
        let t = seg["segments"][0]["transmittance"][c].as_f64().expect("T");
        let (dl, dt) = (
            data[3 * 2 * k + c] as f64 / l - 1.0,
            data[3 * 2 * k + k + c] as f64 / t - 1.0,
        );
        assert!(dl.abs() < 0.05, "in-scatter {c}: {dl:+}");
        assert!(dt.abs() < 2e-3, "transmittance {c}: {dt:+e}");
    }
}

#[test]
fn bad_segments_and_media_are_refused_naming_the_field() {
    let s = Server::quiet(&[]);
    let base = json!({"sun": {"zenith_deg": 30}});
    for (body, field) in [
        (json!({"sun": base["sun"], "segments": []}), "segments"),
        (
            json!({"sun": base["sun"], "segments": [{"zenith_deg": 90, "distance_m": -1}]}),
            "segments[0].distance_m",
        ),
        (
            json!({"sun": base["sun"], "segments": [{"zenith_deg": 190, "distance_m": 1}]}),
            "segments[0].zenith_deg",
        ),
        (
            json!({"sun": base["sun"], "segments": [{"zenith_deg": 9, "distance_m": 1}], "colour": 1}),
            "colour",
        ),
    ] {
        let r = s.post("/v1/segments", &body);
        assert_eq!(r.status, 422, "{field}: {}", r.text());
        assert!(r.text().contains(field), "{field}: {}", r.text());
    }
    let r = s.post("/v1/medium", &json!({"altitudes_m": [1.0, -5.0]}));
    assert_eq!(r.status, 422);
    assert!(r.text().contains("altitudes_m[1]"), "{}", r.text());
    let r = s.post(
        "/v1/aerial-volume",
        &json!({"sun": base["sun"], "camera": {"forward": {"zenith_deg": 80}}, "size": [0, 4, 4]}),
    );
    assert_eq!(r.status, 422);
    assert!(r.text().contains("size"), "{}", r.text());
}
