//! Lighting a scene with the sky: cube maps, GGX chains, irradiance SH, the sun from a place and
//! a time, and the HTTP details tools expect (HEAD, file names, Vary). The core tests assert
//! closed forms and invariants; the server tests what the routes answer.
// Coefficient and channel indices are the formulas' own (L_k per channel c).
#![allow(clippy::needless_range_loop)]

mod common;

use common::Server;
use glam::DVec3;
use serde_json::{Value, json};
use skyserve::atmosphere::AtmosphereSpec;
use skyserve::bake::cubemap::{
    CubeMap, FACE_NAMES, bake_cubemap, cube_parts, encode_exr_parts, face_coords, texel_direction,
    texel_solid_angle,
};
use skyserve::bake::prefilter::prefilter_ggx;
use skyserve::bake::request::EnvmapRequest;
use skyserve::bake::sh::{
    COSINE_LOBE, SH_BAND, integrate, sh_basis, sh_eval, sky_integrals, sphere_quadrature,
    sun_direct_irradiance, truncation_constant,
};
use skyserve::bake::sky::Sky;
use skyserve::bake::{bake_equirect, equirect_direction};
use skyserve::lut::{LutSet, Quality};
use skyserve::render::request::{Angles, Scene};
use skyserve::render::units::Units;
use std::f64::consts::PI;
use std::sync::Arc;

fn scene(zenith_deg: f64, azimuth_deg: f64, units: Units) -> (LutSet, Scene) {
    let mut req = EnvmapRequest::new(
        AtmosphereSpec::default(),
        Angles {
            zenith_deg,
            azimuth_deg,
        },
    );
    req.scene.medium.quality = Quality::Draft;
    req.units = units;
    let valid = req.validate().expect("valid scene");
    let s = valid.scene;
    let lut = LutSet::build_domain(Arc::clone(&s.atmosphere), s.options, s.domain());
    (lut, s)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

// ---- cube geometry ----

#[test]
fn faces_follow_the_opengl_table_and_tile_the_sphere() {
    let n = 16;
    // Each face's centre looks along its axis, in the order px nx py ny pz nz.
    let axes = [
        DVec3::X,
        -DVec3::X,
        DVec3::Y,
        -DVec3::Y,
        DVec3::Z,
        -DVec3::Z,
    ];
    for (face, axis) in axes.iter().enumerate() {
        let c = (texel_direction(face, n / 2 - 1, n / 2 - 1, n)
            + texel_direction(face, n / 2, n / 2, n))
        .normalize();
        assert!(c.dot(*axis) > 0.9999, "{}: {c}", FACE_NAMES[face]);
    }
    // Up (row 0) and right (last column) of the table in the module docs.
    let up_right = [
        (DVec3::Y, -DVec3::Z),
        (DVec3::Y, DVec3::Z),
        (-DVec3::Z, DVec3::X),
        (DVec3::Z, DVec3::X),
        (DVec3::Y, DVec3::X),
        (DVec3::Y, -DVec3::X),
    ];
    for (face, (up, right)) in up_right.iter().enumerate() {
        let top = texel_direction(face, n / 2, 0, n);
        let rightmost = texel_direction(face, n - 1, n / 2, n);
        assert!(top.dot(*up) > 0.6, "{} up", FACE_NAMES[face]);
        assert!(rightmost.dot(*right) > 0.6, "{} right", FACE_NAMES[face]);
    }
    // Every texel maps back to itself, and the solid angles sum to 4π.
    let mut total = 0.0;
    for face in 0..6 {
        for j in 0..n {
            for i in 0..n {
                let d = texel_direction(face, i, j, n);
                let (f, a, b) = face_coords(d);
                assert_eq!(f, face);
                let ii = ((a + 1.0) * 0.5 * n as f64).floor() as usize;
                let jj = ((b + 1.0) * 0.5 * n as f64).floor() as usize;
                assert_eq!((ii, jj), (i, j));
                total += texel_solid_angle(i, j, n);
            }
        }
    }
    assert!(rel(total, 4.0 * PI) < 1e-12, "{total}");
}

#[test]
fn a_cube_texel_is_the_sky_the_equirect_map_sees_in_that_direction() {
    let (lut, s) = scene(60.0, 90.0, Units::Luminance);
    // The per-direction path gives the equirect bake's own pixels.
    let w = 64;
    let map = bake_equirect(&lut, &s, w);
    let sky = Sky::new(&lut, &s, s.sun_disc);
    let mut scratch = sky.scratch();
    let mut worst = 0.0f64;
    for j in 0..w / 2 {
        for i in 0..w {
            let p = sky.pixel(equirect_direction(i, j, w, w / 2), &mut scratch);
            let q = map.pixels[j * w + i];
            for k in 0..3 {
                worst = worst.max((p[k] - q[k]).abs() as f64 / (q[k].abs() as f64 + 1e-3));
            }
        }
    }
    assert!(worst < 1e-4, "per-direction vs equirect: {worst}");
    // And the cube's texels are that path, finite and ≥ 0.
    let cube = bake_cubemap(&lut, &s, 16);
    assert!(
        cube.faces
            .iter()
            .flatten()
            .flatten()
            .all(|v| v.is_finite() && *v >= 0.0)
    );
    let d = texel_direction(0, 3, 5, 16);
    let want = sky.pixel(d, &mut scratch);
    assert_eq!(cube.faces[0][5 * 16 + 3], want);
}

// ---- spherical harmonics ----

#[test]
fn a_uniform_sky_projects_to_l00_alone() {
    let nodes = sphere_quadrature(&[-0.03, 0.0], 16, 32);
    let weight: f64 = nodes.iter().map(|(_, w)| w).sum();
    assert!(rel(weight, 4.0 * PI) < 1e-12);
    let values = vec![vec![2.5]; nodes.len()];
    let i = integrate(&nodes, &values);
    // ∫ c Y00 dω = c · 4π / √(4π) = c √(4π).
    assert!(rel(i.sh[0][0], 2.5 * (4.0 * PI).sqrt()) < 1e-12);
    for k in 1..9 {
        assert!(i.sh[k][0].abs() < 1e-9 * i.sh[0][0], "{k}: {}", i.sh[k][0]);
    }
    // The irradiance of a uniform radiance c on any surface is π c.
    let e = sh_eval(&i.sh, DVec3::new(0.3, 0.5, -0.2), true);
    assert!(rel(e[0], PI * 2.5) < 1e-12, "{}", e[0]);
    assert!(rel(i.horizontal_irradiance[0], PI * 2.5) < 1e-9);
}

#[test]
fn the_basis_is_orthonormal_under_the_quadrature() {
    let nodes = sphere_quadrature(&[0.0], 12, 24);
    for a in 0..9 {
        for b in 0..9 {
            let g: f64 = nodes
                .iter()
                .map(|(d, w)| w * sh_basis(*d)[a] * sh_basis(*d)[b])
                .sum();
            let want = if a == b { 1.0 } else { 0.0 };
            assert!((g - want).abs() < 1e-12, "⟨Y{a}, Y{b}⟩ = {g}");
        }
    }
    assert_eq!(COSINE_LOBE, [PI, 2.0 * PI / 3.0, PI / 4.0]);
    assert_eq!(SH_BAND, [0, 1, 1, 1, 2, 2, 2, 2, 2]);
    assert!(
        (truncation_constant() - 0.1279).abs() < 5e-4,
        "{}",
        truncation_constant()
    );
}

#[test]
fn the_sh_of_a_baked_map_matches_the_quadrature_of_the_sky() {
    let (lut, s) = scene(55.0, 120.0, Units::Luminance);
    let sky = sky_integrals(&lut, &s);
    let w = 1024;
    let h = w / 2;
    let map = bake_equirect(&lut, &s, w);
    // Each pixel weighted by its exact solid angle, (cos θ₀ − cos θ₁) Δφ.
    let mut sh = [[0.0f64; 3]; 9];
    for j in 0..h {
        let t0 = j as f64 / h as f64 * PI;
        let t1 = (j + 1) as f64 / h as f64 * PI;
        let dw = (t0.cos() - t1.cos()) * 2.0 * PI / w as f64;
        for i in 0..w {
            let y = sh_basis(equirect_direction(i, j, w, h));
            let p = map.pixels[j * w + i];
            for k in 0..9 {
                for c in 0..3 {
                    sh[k][c] += dw * y[k] * p[c] as f64;
                }
            }
        }
    }
    for c in 0..3 {
        let scale = sky.sh[0][c].abs();
        for k in 0..9 {
            let d = (sh[k][c] - sky.sh[k][c]).abs() / scale;
            assert!(
                d < 0.01,
                "channel {c}, coefficient {k}: map {} vs sky {} ({d})",
                sh[k][c],
                sky.sh[k][c]
            );
        }
    }
}

#[test]
fn horizontal_irradiance_is_the_convolved_sh_at_the_zenith_within_the_truncation_bound() {
    for (zenith, azimuth) in [(30.0, 0.0), (75.0, 200.0), (93.0, 90.0)] {
        let (lut, s) = scene(zenith, azimuth, Units::Radiance);
        let i = sky_integrals(&lut, &s);
        let e2 = sh_eval(&i.sh, DVec3::Y, true);
        let bound = i.truncation_bound();
        for c in 0..e2.len() {
            let e = i.horizontal_irradiance[c];
            let d = (e - e2[c]).abs();
            assert!(
                d <= bound[c] * 1.01 + 1e-9 * e.abs(),
                "sun {zenith}°, channel {c}: E {e}, E₂ {}, |Δ| {d} > bound {}",
                e2[c],
                bound[c]
            );
            assert!(
                bound[c] < 0.25 * e,
                "the bound is useful: {} vs {e}",
                bound[c]
            );
        }
    }
}

#[test]
fn the_suns_direct_irradiance_follows_beer_lambert_and_is_zero_below_the_horizon() {
    let (lut0, s0) = scene(0.0, 0.0, Units::Radiance);
    let (lut60, s60) = scene(60.0, 0.0, Units::Radiance);
    let e0 = sun_direct_irradiance(&lut0, &s0);
    let e60 = sun_direct_irradiance(&lut60, &s60);
    let top = &s0.atmosphere.solar_irradiance;
    for c in 0..e0.len() {
        let t0 = e0[c] / top[c];
        let t60 = e60[c] / top[c];
        assert!(0.3 < t0 && t0 < 1.0, "{t0}");
        // Air mass 1 / cos 60° = 2 on a nearly plane-parallel atmosphere: T(60°) = T(0)².
        assert!(rel(t60.ln(), 2.0 * t0.ln()) < 0.01, "{t60} vs {t0}²");
    }
    let (lut, s) = scene(100.0, 0.0, Units::Radiance);
    assert!(sun_direct_irradiance(&lut, &s).iter().all(|&e| e == 0.0));
}

// ---- prefiltered specular ----

#[test]
fn mip_zero_is_the_cube_map_and_a_uniform_sky_stays_uniform() {
    let uniform = CubeMap {
        size: 16,
        faces: vec![vec![[3.0, 2.0, 1.0]; 256]; 6],
    };
    let chain = prefilter_ggx(&uniform, 5);
    assert_eq!(chain.len(), 5);
    for (k, level) in chain.iter().enumerate() {
        assert_eq!(level.size, 16 >> k);
        for p in level.faces.iter().flatten() {
            for (c, want) in [3.0f32, 2.0, 1.0].iter().enumerate() {
                assert!((p[c] - want).abs() < 1e-5 * want, "mip {k}: {p:?}");
            }
        }
    }
    let (lut, s) = scene(60.0, 90.0, Units::Luminance);
    let cube = bake_cubemap(&lut, &s, 32);
    let chain = prefilter_ggx(&cube, 4);
    assert_eq!(chain[0], cube);
    // Rougher is smoother: the spread of the zenith face's texels shrinks with roughness.
    let spread = |c: &CubeMap| {
        let v: Vec<f64> = c.faces.iter().flatten().map(|p| p[1] as f64).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt() / m
    };
    assert!(spread(&chain[3]) < spread(&chain[1]));
    assert!(spread(&chain[1]) < spread(&chain[0]) * 1.001);
}

/// (name, width, height, pixels) of every part of a multi-part EXR.
fn read_parts(bytes: &[u8]) -> Vec<(String, usize, usize, Vec<[f32; 3]>)> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes.to_vec()))
        .expect("decode multi-part exr");
    image
        .layer_data
        .iter()
        .map(|l| {
            let name = l
                .attributes
                .layer_name
                .as_ref()
                .map(|t| t.to_string())
                .unwrap_or_default();
            let (w, h) = (l.size.width(), l.size.height());
            let chan = |n: &str| -> Vec<f32> {
                l.channel_data
                    .list
                    .iter()
                    .find(|c| c.name.to_string() == n)
                    .expect("channel")
                    .sample_data
                    .values_as_f32()
                    .collect()
            };
            let (r, g, b) = (chan("R"), chan("G"), chan("B"));
            let px = (0..w * h).map(|i| [r[i], g[i], b[i]]).collect();
            (name, w, h, px)
        })
        .collect()
}

#[test]
fn a_multi_part_exr_reads_back_part_by_part() {
    let (lut, s) = scene(70.0, 30.0, Units::Luminance);
    let cube = bake_cubemap(&lut, &s, 8);
    let bytes = encode_exr_parts(&cube_parts(&cube, ""), Default::default()).unwrap();
    let parts = read_parts(&bytes);
    let names: Vec<&str> = parts.iter().map(|p| p.0.as_str()).collect();
    assert_eq!(names, FACE_NAMES);
    for (k, (_, w, h, px)) in parts.iter().enumerate() {
        assert_eq!((*w, *h), (8, 8));
        assert_eq!(px, &cube.faces[k]);
    }
}

// ---- over HTTP ----

fn assert_problem(r: &common::Resp, status: u16, field: &str) {
    assert_eq!(r.status, status, "{}", r.text());
    let p = r.json();
    assert_eq!(p["field"], json!(field), "{p}");
}

#[test]
fn cube_layouts_are_served_as_documented() {
    let s = Server::start(&[]);
    let q = "/v1/envmap?sun_zenith_deg=60&sun_azimuth_deg=90&quality=draft";
    let r = s.get(&format!("{q}&layout=cubemap&face_size=16"));
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.header("content-type"), Some("image/x-exr"));
    assert_eq!(
        r.header("content-disposition"),
        Some("inline; filename=\"earth_sun60_az90_0m_cubemap16.exr\"")
    );
    let parts = read_parts(&r.body);
    let names: Vec<&str> = parts.iter().map(|p| p.0.as_str()).collect();
    assert_eq!(names, FACE_NAMES);
    assert!(parts.iter().all(|p| p.1 == 16 && p.2 == 16));
    // The same cube as a POST body: the same bytes.
    let body = json!({"sun": {"zenith_deg": 60, "azimuth_deg": 90}, "quality": "draft",
                      "layout": "cubemap", "face_size": 16});
    let p = s.post("/v1/envmap", &body);
    assert_eq!(p.status, 200, "{}", p.text());
    assert_eq!(p.body, r.body);
    assert_eq!(p.header("etag"), r.header("etag"));
    // A cross in PNG: 4n × 3n.
    let c = s.get(&format!("{q}&layout=cross&face_size=16&format=png"));
    assert_eq!(c.status, 200, "{}", c.text());
    let img = image::load_from_memory(&c.body).expect("png");
    assert_eq!((img.width(), img.height()), (64, 48));
    // A GGX chain: parts px_m0 … nz_m2, halving.
    let g = s.get(&format!("{q}&prefilter=ggx&face_size=16&mips=3"));
    assert_eq!(g.status, 200, "{}", g.text());
    let parts = read_parts(&g.body);
    assert_eq!(parts.len(), 18);
    for (k, p) in parts.iter().enumerate() {
        let (m, f) = (k / 6, k % 6);
        assert_eq!(p.0, format!("{}_m{m}", FACE_NAMES[f]));
        assert_eq!(p.1, 16 >> m);
    }
    // Mip 0 of the chain is the plain cube map.
    let plain = read_parts(&r.body);
    for f in 0..6 {
        assert_eq!(parts[f].3, plain[f].3);
    }
    // The default equirect map keeps its name scheme.
    let e = s.get(&format!("{q}&width=16&format=png"));
    assert_eq!(
        e.header("content-disposition"),
        Some("inline; filename=\"earth_sun60_az90_0m.png\"")
    );
    // Rules, named by their field.
    for (query, status, field) in [
        ("&layout=cubemap&format=png", 422, "format"),
        ("&layout=cubemap&face_size=2", 422, "face_size"),
        ("&layout=cubemap&face_size=100000", 413, "face_size"),
        ("&layout=sphere", 422, "layout"),
        ("&face_size=16", 422, "face_size"),
        ("&prefilter=ggx&layout=cross", 422, "prefilter"),
        ("&prefilter=ggx&face_size=16&mips=9", 422, "mips"),
        ("&prefilter=blinn", 422, "prefilter"),
        ("&layout=cubemap&mips=3", 422, "mips"),
    ] {
        assert_problem(&s.get(&format!("{q}{query}")), status, field);
    }
}

#[test]
fn head_answers_the_headers_of_a_map_without_baking_it() {
    let s = Server::quiet(&[]);
    let q = "/v1/envmap?sun_zenith_deg=60&sun_azimuth_deg=90&quality=draft&width=64";
    let t0 = std::time::Instant::now();
    let h = s.request("HEAD", &format!("{q}&preset=earth-hazy"), &[], b"");
    assert_eq!(h.status, 200);
    assert!(h.body.is_empty());
    // No LUT set was built for it.
    assert_eq!(s.metric("skyserve_lut_builds_total"), 0.0);
    assert!(t0.elapsed().as_secs_f64() < 1.0);
    let g = s.get(&format!("{q}&preset=earth-hazy"));
    assert_eq!(g.status, 200);
    for k in [
        "etag",
        "content-type",
        "content-disposition",
        "cache-control",
    ] {
        assert_eq!(h.header(k), g.header(k), "{k}");
    }
    assert_eq!(
        h.header("content-disposition"),
        Some("inline; filename=\"earth-hazy_sun60_az90_0m.exr\"")
    );
    // If-None-Match on HEAD is 304 as on GET; HEAD of other GET routes has no body either.
    let etag = g.header("etag").unwrap().to_string();
    let n = s.request("HEAD", q, &[("If-None-Match", &etag)], b"");
    assert!(n.status == 304 || n.status == 200);
    let n = s.request(
        "HEAD",
        &format!("{q}&preset=earth-hazy"),
        &[("If-None-Match", &etag)],
        b"",
    );
    assert_eq!(n.status, 304);
    for path in [
        "/",
        "/v1/presets",
        "/v1/sun?latitude_deg=0&longitude_deg=0&time=2024-03-20T12:00:00Z",
    ] {
        let r = s.request("HEAD", path, &[], b"");
        assert_eq!(r.status, 200, "{path}");
        assert!(r.body.is_empty(), "{path}");
    }
}

#[test]
fn json_answers_vary_on_accept_encoding() {
    let s = Server::quiet(&[]);
    for enc in [None, Some("gzip")] {
        let headers: Vec<(&str, &str)> = enc.map(|e| ("Accept-Encoding", e)).into_iter().collect();
        let r = s.request("GET", "/v1/presets", &headers, b"");
        assert_eq!(r.status, 200);
        let vary = r.header("vary").unwrap_or("").to_ascii_lowercase();
        assert!(vary.contains("accept-encoding"), "{enc:?}: vary {vary:?}");
    }
}

fn sh_row(v: &Value, k: usize) -> Vec<f64> {
    v["sh"][k]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn irradiance_answers_sh_sun_and_horizontal_irradiance() {
    let s = Server::start(&[]);
    let body = json!({"sun": {"zenith_deg": 50, "azimuth_deg": 135}, "quality": "draft"});
    let r = s.post("/v1/irradiance", &body);
    assert_eq!(r.status, 200, "{}", r.text());
    let a = r.json();
    assert_eq!(a["units"], "luminance");
    assert_eq!(a["channels"], json!(["r", "g", "b"]));
    assert_eq!(a["sh_order"][0], "L00");
    assert_eq!(a["sh"].as_array().unwrap().len(), 9);
    assert_eq!(a["convolved"], false);
    // Sun direction: zenith 50°, azimuth 135° (south-east): +X and +Z.
    let d = &a["sun"]["direction"];
    assert!((d[1].as_f64().unwrap() - 50f64.to_radians().cos()).abs() < 1e-9);
    assert!(d[0].as_f64().unwrap() > 0.0 && d[2].as_f64().unwrap() > 0.0);
    assert_eq!(a["sun"]["above_horizon"], true);
    // Daylight: tens of klux of direct sun, ~10–20 klux of sky on a horizontal surface.
    let lux = |v: &Value| {
        let c: Vec<f64> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    };
    let sun = lux(&a["sun"]["direct_irradiance"]);
    let sky = lux(&a["sky_horizontal_irradiance"]);
    assert!((5e4..1.3e5).contains(&sun), "sun {sun} lx");
    assert!((3e3..4e4).contains(&sky), "sky {sky} lx");
    // GET with the envmap's parameters is the same scene; convolve=true scales band l by Â_l.
    let g =
        s.get("/v1/irradiance?sun_zenith_deg=50&sun_azimuth_deg=135&quality=draft&convolve=true");
    assert_eq!(g.status, 200, "{}", g.text());
    let b = g.json();
    assert_eq!(b["convolved"], true);
    for (k, lobe) in [(0, PI), (2, 2.0 * PI / 3.0), (6, PI / 4.0)] {
        for (x, y) in sh_row(&a, k).iter().zip(sh_row(&b, k)) {
            assert!(rel(y, lobe * x) < 1e-9, "{k}: {y} vs {lobe}·{x}");
        }
    }
    // A sun below the horizon is a twilight sky, not an error.
    let t = s.post(
        "/v1/irradiance",
        &json!({"sun": {"zenith_deg": 96}, "quality": "draft", "units": "radiance"}),
    );
    assert_eq!(t.status, 200, "{}", t.text());
    let t = t.json();
    assert_eq!(t["sun"]["above_horizon"], false);
    assert!(
        t["sun"]["direct_irradiance"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v == 0.0)
    );
    assert!(sh_row(&t, 0).iter().all(|&v| v > 0.0));
    // Rules.
    assert_problem(
        &s.get("/v1/irradiance?sun_zenith_deg=50&convolve=maybe"),
        422,
        "convolve",
    );
    assert_problem(
        &s.post(
            "/v1/irradiance",
            &json!({"sun": {"zenith_deg": 50}, "colour": 1}),
        ),
        422,
        "colour",
    );
}

#[test]
fn the_sun_from_place_and_time_matches_spa_and_the_almanac() {
    let s = Server::quiet(&[]);
    // The SPA report's example (NREL/TP-560-34302, appendix A.5).
    let r = s.get("/v1/sun?latitude_deg=39.742476&longitude_deg=-105.1786&time=2003-10-17T12:30:30-07:00&elevation_m=1830.14&pressure_mbar=820&temperature_c=11&delta_t_s=67");
    assert_eq!(r.status, 200, "{}", r.text());
    let a = r.json();
    let ap = &a["apparent"];
    assert!(
        (ap["zenith_deg"].as_f64().unwrap() - 50.11162).abs() < 1e-4,
        "{a}"
    );
    assert!(
        (ap["azimuth_deg"].as_f64().unwrap() - 194.34024).abs() < 1e-4,
        "{a}"
    );
    assert!(a["geometric"]["zenith_deg"].as_f64().unwrap() > ap["zenith_deg"].as_f64().unwrap());
    // USNO seasons 2024: the March equinox at 03:06 UTC (declination 0: the sun on the pole's
    // horizon) and the June solstice at 20:51 UTC (declination +23.44°).
    for (time, zenith) in [
        ("2024-03-20T03:06:00Z", 90.0),
        ("2024-06-20T20:51:00Z", 90.0 - 23.44),
    ] {
        let r = s.get(&format!(
            "/v1/sun?latitude_deg=90&longitude_deg=0&time={time}"
        ));
        let z = r.json()["geometric"]["zenith_deg"].as_f64().unwrap();
        assert!((z - zenith).abs() < 0.01, "{time}: {z}");
    }
    // Rules.
    for (q, field) in [
        (
            "latitude_deg=91&longitude_deg=0&time=2024-03-20T03:06:00Z",
            "latitude_deg",
        ),
        (
            "latitude_deg=0&longitude_deg=0&time=2024-03-20T03:06:00",
            "time",
        ),
        ("latitude_deg=0&longitude_deg=0", "time"),
        (
            "latitude_deg=0&longitude_deg=0&time=2024-03-20T03:06:00Z&colour=1",
            "colour",
        ),
    ] {
        assert_problem(&s.get(&format!("/v1/sun?{q}")), 422, field);
    }
}

#[test]
fn every_scene_endpoint_takes_a_place_and_time_for_the_sun() {
    let s = Server::start(&[]);
    let place =
        json!({"latitude_deg": 48.21, "longitude_deg": 16.37, "time": "2025-06-21T12:00:00+02:00"});
    let time = "2025-06-21T12:00:00%2B02:00";
    let pos = s
        .get(&format!(
            "/v1/sun?latitude_deg=48.21&longitude_deg=16.37&time={time}"
        ))
        .json();
    let z = pos["geometric"]["zenith_deg"].as_f64().unwrap();
    let az = pos["geometric"]["azimuth_deg"].as_f64().unwrap();
    assert!((25.0..35.0).contains(&z), "{z}");
    let views = json!([{"zenith_deg": 0}, {"zenith_deg": 80, "azimuth_deg": 90}]);
    let by_place = s.post(
        "/v1/radiance",
        &json!({"sun": place, "views": views, "quality": "draft"}),
    );
    assert_eq!(by_place.status, 200, "{}", by_place.text());
    let by_angles = s.post(
        "/v1/radiance",
        &json!({"sun": {"zenith_deg": z, "azimuth_deg": az}, "views": views, "quality": "draft"}),
    );
    assert_eq!(by_place.json()["radiance"], by_angles.json()["radiance"]);
    let m = s.get(&format!(
        "/v1/envmap?latitude_deg=48.21&longitude_deg=16.37&time={time}&width=16&quality=draft"
    ));
    assert_eq!(m.status, 200, "{}", m.text());
    let i = s.post("/v1/irradiance", &json!({"sun": place, "quality": "draft"}));
    assert_eq!(i.status, 200, "{}", i.text());
    // A scene set built for a place and time is the set of the sun's angles there.
    let luts = s.post(
        "/v1/luts",
        &json!({"domain": "scene", "sun": place, "quality": "draft"}),
    );
    assert_eq!(luts.status, 200, "{}", luts.text());
    let mu_s = luts.json()["scene"]["mu_s"].as_f64().unwrap();
    assert!(
        (mu_s - z.to_radians().cos()).abs() < 1e-9,
        "{mu_s} vs cos {z}°"
    );
    // Errors name the field inside `sun` (or the query parameter), and mixing is refused.
    let bad = s.post(
        "/v1/radiance",
        &json!({"sun": {"latitude_deg": 48.21, "longitude_deg": 16.37, "time": "noon"}, "views": views}),
    );
    assert_problem(&bad, 422, "sun.time");
    assert_problem(
        &s.get("/v1/envmap?latitude_deg=95&longitude_deg=0&time=2025-06-21T12:00:00Z"),
        422,
        "latitude_deg",
    );
    assert_problem(
        &s.get(&format!(
            "/v1/envmap?sun_zenith_deg=30&latitude_deg=48&longitude_deg=16&time={time}"
        )),
        422,
        "sun_zenith_deg",
    );
}

#[test]
fn the_preview_page_and_the_example_are_served() {
    let s = Server::quiet(&[]);
    let p = s.get("/");
    assert_eq!(p.status, 200);
    assert!(p.header("content-type").unwrap().starts_with("text/html"));
    assert!(p.text().contains("/v1/envmap"));
    let e = s.get("/examples/threejs/");
    assert_eq!(e.status, 200);
    assert!(e.text().contains("three"));
}
