//! Shading a distant sphere (a hill, a moon low over the horizon) with nothing but skyserve's
//! HTTP answers, as a path tracer or rasteriser would: the sun's light transmitted to the hit
//! point (`/v1/segments` `sun_transmittance` × the solar irradiance of `/v1/medium`), the
//! sky's light on it from the convolved SH (`/v1/irradiance`), the aerial perspective in front
//! of it (`/v1/segments` transmittance and in-scatter), and the sky where nothing is hit
//! (`/v1/radiance`). Writes `sphere.ppm` (the 680/550/440 nm channels as R, G, B, exposed).
//!
//! ```sh
//! cargo run --release -- serve &
//! cargo run --release --example distant_sphere -- 127.0.0.1:8080
//! ```

use serde_json::{Value, json};
use std::io::{Read, Write};
use std::net::TcpStream;

/// One POST over HTTP/1.1 (`Connection: close`), the JSON answer.
fn post(addr: &str, path: &str, body: &Value) -> Result<Value, String> {
    let body = body.to_string();
    let mut s = TcpStream::connect(addr).map_err(|e| format!("{addr}: {e}"))?;
    write!(
        s,
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .map_err(|e| e.to_string())?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).map_err(|e| e.to_string())?;
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or("no end of head")?;
    let head = String::from_utf8_lossy(&raw[..split]).to_ascii_lowercase();
    let mut rest = &raw[split + 4..];
    let mut body = Vec::new();
    if head.contains("transfer-encoding: chunked") {
        while let Some(eol) = rest.windows(2).position(|w| w == b"\r\n") {
            let n = usize::from_str_radix(String::from_utf8_lossy(&rest[..eol]).trim(), 16)
                .map_err(|e| e.to_string())?;
            if n == 0 || rest.len() < eol + 2 + n {
                break;
            }
            body.extend_from_slice(&rest[eol + 2..eol + 2 + n]);
            rest = &rest[(eol + 4 + n).min(rest.len())..];
        }
    } else {
        body = rest.to_vec();
    }
    if !head.starts_with("http/1.1 200") {
        return Err(format!("{path}: {}", String::from_utf8_lossy(&body)));
    }
    serde_json::from_slice(&body).map_err(|e| e.to_string())
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// The real SH basis of `/v1/irradiance` (Ramamoorthi & Hanrahan, design frame +Y up).
fn sh_basis([x, y, z]: [f64; 3]) -> [f64; 9] {
    [
        0.282095,
        0.488603 * y,
        0.488603 * z,
        0.488603 * x,
        1.092548 * x * y,
        1.092548 * y * z,
        0.315392 * (3.0 * z * z - 1.0),
        1.092548 * x * z,
        0.546274 * (x * x - y * y),
    ]
}

fn angles([x, y, z]: [f64; 3]) -> Value {
    let zenith = y.clamp(-1.0, 1.0).acos().to_degrees();
    let azimuth = x.atan2(-z).to_degrees().rem_euclid(360.0);
    json!({"zenith_deg": zenith, "azimuth_deg": azimuth})
}

fn main() -> Result<(), String> {
    let addr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "127.0.0.1:8080".into());
    let (w, h, fov_deg, albedo) = (64usize, 32usize, 6.0f64, 0.3);
    let scene = json!({"atmosphere": {"preset": "earth"}, "observer": {"altitude_m": 2},
                       "sun": {"zenith_deg": 75, "azimuth_deg": 120}});
    // The sphere: 2 km in radius, 40 km east, its centre 1.5 km up (observer frame; at 40 km
    // the planet's curvature lowers it by 125 m, left out here).
    let (centre, radius) = ([40_000.0, 1_500.0, 0.0], 2_000.0);
    let medium = post(&addr, "/v1/medium", &json!({"altitudes_m": [0]}))?;
    let solar = floats(&medium["atmosphere"]["solar_irradiance"]);
    let mut body = scene.clone();
    body["units"] = json!("radiance");
    body["convolve"] = json!(true);
    let irr = post(&addr, "/v1/irradiance", &body)?;
    let sun = floats(&irr["sun"]["direction"]);
    let sh: Vec<Vec<f64>> = irr["sh"]
        .as_array()
        .ok_or("sh")?
        .iter()
        .map(floats)
        .collect();
    // One ray per pixel: a camera looking east, 3° up.
    let (fwd, right, up) = (
        [0.998630, 0.052336, 0.0],
        [0.0, 0.0, 1.0],
        [-0.052336, 0.998630, 0.0],
    );
    let t = (fov_deg.to_radians() / 2.0).tan();
    let mut rays = Vec::new();
    for j in 0..h {
        for i in 0..w {
            let x = (2.0 * (i as f64 + 0.5) / w as f64 - 1.0) * t * w as f64 / h as f64;
            let y = (1.0 - 2.0 * (j as f64 + 0.5) / h as f64) * t;
            let d: Vec<f64> = (0..3).map(|k| fwd[k] + right[k] * x + up[k] * y).collect();
            let n = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            rays.push([d[0] / n, d[1] / n, d[2] / n]);
        }
    }
    // Where each ray meets the sphere (|t d − c|² = R²), if it does.
    let hits: Vec<Option<f64>> = rays
        .iter()
        .map(|d| {
            let b: f64 = (0..3).map(|k| d[k] * centre[k]).sum();
            let c: f64 = centre.iter().map(|v| v * v).sum::<f64>() - radius * radius;
            let disc = b * b - c;
            (disc > 0.0 && b > disc.sqrt()).then(|| b - disc.sqrt())
        })
        .collect();
    let mut body = scene.clone();
    body["segments"] = json!(
        rays.iter()
            .zip(&hits)
            .map(|(d, t)| {
                let mut v = angles(*d);
                v["distance_m"] = json!(t.unwrap_or(1e9));
                v
            })
            .collect::<Vec<_>>()
    );
    let segs = post(&addr, "/v1/segments", &body)?;
    let mut body = scene.clone();
    body["views"] = json!(rays.iter().map(|d| angles(*d)).collect::<Vec<_>>());
    let sky = post(&addr, "/v1/radiance", &body)?;
    // L = T · L_surface + in-scatter on the sphere; the sky elsewhere.
    let mut image = Vec::with_capacity(w * h * 3);
    for (p, (d, hit)) in rays.iter().zip(&hits).enumerate() {
        let l: Vec<f64> = match hit {
            Some(t) => {
                let seg = &segs["segments"][p];
                let (tr, ins, sun_t) = (
                    floats(&seg["transmittance"]),
                    floats(&seg["inscatter"]),
                    floats(&seg["sun_transmittance"]),
                );
                let n: Vec<f64> = (0..3).map(|k| (d[k] * t - centre[k]) / radius).collect();
                let cos_s = (0..3).map(|k| n[k] * sun[k]).sum::<f64>().max(0.0);
                let y = sh_basis([n[0], n[1], n[2]]);
                (0..solar.len())
                    .map(|c| {
                        let e_sky: f64 = (0..9).map(|i| sh[i][c] * y[i]).sum::<f64>().max(0.0);
                        let surface =
                            albedo / std::f64::consts::PI * (cos_s * sun_t[c] * solar[c] + e_sky);
                        tr[c] * surface + ins[c]
                    })
                    .collect()
            }
            None => floats(&sky["radiance"][p]),
        };
        for v in l.iter().take(3) {
            image.push((255.0 * (1.0 - (-8.0 * v).exp())).round() as u8);
        }
    }
    let mut out = format!("P6\n{w} {h}\n255\n").into_bytes();
    out.extend_from_slice(&image);
    std::fs::write("sphere.ppm", out).map_err(|e| e.to_string())?;
    println!(
        "sphere.ppm: {w}×{h}, {} pixels on the sphere",
        hits.iter().flatten().count()
    );
    Ok(())
}
