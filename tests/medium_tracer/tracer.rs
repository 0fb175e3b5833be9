//! The tracer of `tests/medium_tracer`: the medium of a `/v1/medium` answer, its geometry and
//! phase functions, and the light of a view by quadrature (order 1) and Monte Carlo (orders
//! ≥ 2). Nothing here reads the crate.

use rayon::prelude::*;
use serde_json::Value;
use std::f64::consts::PI;

pub type V3 = [f64; 3];

fn add(a: V3, b: V3, s: f64) -> V3 {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn norm(a: V3) -> V3 {
    scale(a, 1.0 / dot(a, a).sqrt())
}
/// A unit vector from the API's angles: +Y up, −Z north, azimuth clockwise from north.
pub fn dir(zenith_deg: f64, azimuth_deg: f64) -> V3 {
    let (t, p) = (zenith_deg.to_radians(), azimuth_deg.to_radians());
    [t.sin() * p.sin(), t.cos(), -t.sin() * p.cos()]
}
/// Two unit vectors completing `n` to an orthonormal frame.
fn basis(n: V3) -> (V3, V3) {
    let a = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let t = norm(add(a, n, -dot(a, n)));
    let b = [
        n[1] * t[2] - n[2] * t[1],
        n[2] * t[0] - n[0] * t[2],
        n[0] * t[1] - n[1] * t[0],
    ];
    (t, b)
}
/// The direction at cosine `mu` and azimuth `phi` about `n`.
fn around(n: V3, mu: f64, phi: f64) -> V3 {
    let (t, b) = basis(n);
    let s = (1.0 - mu * mu).max(0.0).sqrt();
    norm(add(add(scale(n, mu), t, s * phi.cos()), b, s * phi.sin()))
}

/// The medium as `/v1/medium` states it, per channel.
pub struct Medium {
    pub rb: f64,
    rt: f64,
    pub channels: usize,
    solar: Vec<f64>,
    albedo: Vec<f64>,
    /// Rayleigh: βs per channel and scale height (no absorption).
    rayleigh: Option<(Vec<f64>, f64)>,
    /// Mie: βs, βe per channel, scale height, g.
    mie: Option<(Vec<f64>, Vec<f64>, f64, f64)>,
    /// Ozone: βa at the peak, peak altitude, half width.
    ozone: Option<(Vec<f64>, f64, f64)>,
}

pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

impl Medium {
    pub fn from_answer(m: &Value) -> Medium {
        let a = &m["atmosphere"];
        let f = |v: &Value| v.as_f64().expect("number");
        Medium {
            rb: f(&m["bottom_radius_m"]),
            rt: f(&m["top_radius_m"]),
            channels: floats(&m["wavelengths_nm"]).len(),
            solar: floats(&a["solar_irradiance"]),
            albedo: floats(&a["ground_albedo"]),
            rayleigh: a
                .get("rayleigh")
                .map(|r| (floats(&r["scattering_per_m"]), f(&r["scale_height_m"]))),
            mie: a.get("mie").map(|r| {
                (
                    floats(&r["scattering_per_m"]),
                    floats(&r["extinction_per_m"]),
                    f(&r["scale_height_m"]),
                    f(&m["phase"]["mie_g"]),
                )
            }),
            ozone: a.get("ozone").map(|o| {
                (
                    floats(&o["absorption_per_m"]),
                    f(&o["peak_altitude_m"]),
                    f(&o["half_width_m"]),
                )
            }),
        }
    }

    /// Densities (Rayleigh, Mie, ozone) at altitude h: the profiles without their βs.
    pub fn densities(&self, h: f64) -> V3 {
        if h > self.rt - self.rb {
            return [0.0; 3];
        }
        [
            self.rayleigh.as_ref().map_or(0.0, |r| (-h / r.1).exp()),
            self.mie.as_ref().map_or(0.0, |m| (-h / m.2).exp()),
            self.ozone
                .as_ref()
                .map_or(0.0, |o| (1.0 - (h - o.1).abs() / o.2).max(0.0)),
        ]
    }

    /// (σs Rayleigh, σs Mie, σt) of channel c at densities d.
    pub fn coefficients(&self, c: usize, d: V3) -> V3 {
        let sr = self.rayleigh.as_ref().map_or(0.0, |r| r.0[c] * d[0]);
        let (sm, em) = self
            .mie
            .as_ref()
            .map_or((0.0, 0.0), |m| (m.0[c] * d[1], m.1[c] * d[1]));
        let ao = self.ozone.as_ref().map_or(0.0, |o| o.0[c] * d[2]);
        [sr, sm, sr + em + ao]
    }

    fn optical_depth(&self, c: usize, columns: V3) -> f64 {
        self.coefficients(c, columns)[2]
    }

    fn mie_g(&self) -> f64 {
        self.mie.as_ref().map_or(0.0, |m| m.3)
    }

    /// Distance from p along the unit w to the ground (`Some`, if the ray meets it) or to the
    /// top of the atmosphere.
    fn boundary(&self, p: V3, w: V3) -> (f64, bool) {
        let b = dot(p, w);
        let pp = dot(p, p);
        let cg = (pp.sqrt() - self.rb) * (pp.sqrt() + self.rb);
        let dg = b * b - cg;
        if b < 0.0 && dg > 0.0 {
            return (cg / (-b + dg.sqrt()), true);
        }
        let ct = pp - self.rt * self.rt;
        let dt = (b * b - ct).max(0.0);
        ((-b + dt.sqrt()).max(0.0), false)
    }

    /// The ray from p along w over [0, len], cut into n pieces crowded quadratically toward
    /// its lowest point: (distance to the piece's middle, its length, its densities).
    fn pieces(&self, p: V3, w: V3, len: f64, n: usize) -> impl Iterator<Item = (f64, f64, V3)> {
        let sp = (-dot(p, w)).clamp(0.0, len);
        let nb = if sp <= 0.0 {
            0
        } else if sp >= len {
            n
        } else {
            ((sp / len * n as f64).round() as usize).clamp(1, n - 1)
        };
        let na = n - nb;
        let edge = move |k: usize| -> f64 {
            if k <= nb {
                let u = k as f64 / nb.max(1) as f64;
                sp * (1.0 - (1.0 - u) * (1.0 - u))
            } else {
                let u = (k - nb) as f64 / na.max(1) as f64;
                sp + (len - sp) * u * u
            }
        };
        (0..n).filter_map(move |k| {
            let (s0, s1) = (edge(k), if k + 1 == n { len } else { edge(k + 1) });
            let ds = s1 - s0;
            let s = 0.5 * (s0 + s1);
            let h = dot(add(p, w, s), add(p, w, s)).sqrt() - self.rb;
            (ds > 0.0).then(|| (s, ds, self.densities(h)))
        })
    }

    /// Column densities from p along w to the top (None where the ground is in the way).
    fn columns_to_top(&self, p: V3, w: V3, n: usize) -> Option<V3> {
        let (len, ground) = self.boundary(p, w);
        if ground {
            return None;
        }
        Some(
            self.pieces(p, w, len, n)
                .fold([0.0; 3], |a, (_, ds, d)| add(a, d, ds)),
        )
    }
}

/// Rayleigh's phase, `3/(16π) (1 + ν²)`.
fn phase_rayleigh(nu: f64) -> f64 {
    3.0 / (16.0 * PI) * (1.0 + nu * nu)
}
/// Cornette–Shanks.
fn phase_mie(nu: f64, g: f64) -> f64 {
    let k = 3.0 / (8.0 * PI) * (1.0 - g * g) / (2.0 + g * g);
    k * (1.0 + nu * nu) / (1.0 + g * g - 2.0 * g * nu).powf(1.5)
}

/// splitmix64: one generator per path, seeded by (scene, channel, path).
struct Rng(u64);
impl Rng {
    fn new(seed: u64) -> Rng {
        let mut r = Rng(seed ^ 0x9e37_79b9_7f4a_7c15);
        r.next();
        r
    }
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A direction scattered from `w`: Rayleigh (exact inversion of its cubic CDF) or Mie (drawn
/// from Henyey–Greenstein, weighted by Cornette–Shanks / HG = 3/2 (1 + μ²)/(2 + g²)), the
/// component chosen by its share of σs; returns the direction and its weight.
fn scatter(w: V3, coef: V3, g: f64, rng: &mut Rng) -> (V3, f64) {
    let phi = 2.0 * PI * rng.next();
    if rng.next() * (coef[0] + coef[1]) < coef[0] {
        let u = 4.0 * rng.next() - 2.0;
        let s = (u * u + 1.0).sqrt();
        let mu = ((u + s).cbrt() + (u - s).cbrt()).clamp(-1.0, 1.0);
        (around(w, mu, phi), 1.0)
    } else {
        let xi = rng.next();
        let mu = if g.abs() < 1e-3 {
            2.0 * xi - 1.0
        } else {
            let q = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi);
            ((1.0 + g * g - q * q) / (2.0 * g)).clamp(-1.0, 1.0)
        };
        (around(w, mu, phi), 1.5 * (1.0 + mu * mu) / (2.0 + g * g))
    }
}

/// Pieces of every march along a path (free flight, shadow ray).
const PATH_PIECES: usize = 48;
/// Pieces of the view and of its shadow rays, order 1.
const VIEW_PIECES: usize = 400;
const SHADOW_PIECES: usize = 96;

/// One scene as the tracer sees it.
pub struct Scene<'a> {
    pub m: &'a Medium,
    pub eye: V3,
    pub sun: V3,
}

impl Scene<'_> {
    /// Sunlight that reaches p (channel c), point sun: `E T(p→sun)`.
    fn sunlight(&self, c: usize, p: V3, n: usize) -> f64 {
        self.m.columns_to_top(p, self.sun, n).map_or(0.0, |col| {
            self.m.solar[c] * (-self.m.optical_depth(c, col)).exp()
        })
    }

    /// Radiance arriving at p against the unit w (the path goes on along w), scattered at
    /// least once, sun excluded: free flights, NEE toward the sun at every vertex, Lambertian
    /// bounces on the ground, Russian roulette at low throughput.
    fn trace(&self, c: usize, mut p: V3, mut w: V3, rng: &mut Rng) -> f64 {
        let (m, g) = (self.m, self.m.mie_g());
        let (mut thr, mut l) = (1.0, 0.0);
        for _ in 0..200 {
            let (len, ground) = m.boundary(p, w);
            let target = -(1.0 - rng.next()).ln();
            let (mut tau, mut hit) = (0.0, None);
            for (s, ds, d) in m.pieces(p, w, len, PATH_PIECES) {
                let k = m.coefficients(c, d);
                if tau + k[2] * ds >= target {
                    hit = Some((s - 0.5 * ds + (target - tau) / k[2], k));
                    break;
                }
                tau += k[2] * ds;
            }
            match hit {
                Some((s, k)) => {
                    p = add(p, w, s);
                    let nu = dot(w, self.sun);
                    let phase = k[0] * phase_rayleigh(nu) + k[1] * phase_mie(nu, g);
                    l += thr * phase / k[2] * self.sunlight(c, p, PATH_PIECES);
                    thr *= (k[0] + k[1]) / k[2];
                    let (nw, weight) = scatter(w, k, g, rng);
                    (w, thr) = (nw, thr * weight);
                }
                None if ground => {
                    // The ground point, nudged above the sphere.
                    let n = norm(add(p, w, len));
                    p = scale(n, m.rb + 1e-3);
                    let a = m.albedo[c];
                    let cos_s = dot(n, self.sun).max(0.0);
                    l += thr * a / PI * cos_s * self.sunlight(c, p, PATH_PIECES);
                    thr *= a;
                    let u = rng.next();
                    w = around(n, u.sqrt(), 2.0 * PI * rng.next());
                }
                None => break,
            }
            if thr < 0.1 {
                if rng.next() > thr / 0.1 {
                    break;
                }
                thr = 0.1;
            }
        }
        l
    }

    /// The light scattered into the view (unit `view`) over its first `dist` metres (to the
    /// ground or the top at most), per channel: (order 1, orders ≥ 2, their standard error).
    /// `with_ground`: a view that ends on the ground holds the ground's light too (the sky's
    /// radiance); a segment does not.
    pub fn inscatter(
        &self,
        view: V3,
        dist: f64,
        with_ground: bool,
        paths: usize,
        seed: u64,
    ) -> Vec<V3> {
        let m = self.m;
        let (len, ground) = m.boundary(self.eye, view);
        let (len, ground) = if dist < len {
            (dist, false)
        } else {
            (len, ground && with_ground)
        };
        let nu = dot(view, self.sun);
        let gp = add(self.eye, view, len);
        let n_g = norm(gp);
        (0..m.channels)
            .map(|c| {
                // The view's pieces: T σs Δs at each middle (Monte Carlo's first vertices)
                // and order 1 with the shadow ray's transmittance.
                let (mut tau, mut single) = (0.0, 0.0);
                let mut first = Vec::with_capacity(VIEW_PIECES);
                for (s, ds, d) in m.pieces(self.eye, view, len, VIEW_PIECES) {
                    let k = m.coefficients(c, d);
                    let t = (-(tau + 0.5 * k[2] * ds)).exp();
                    tau += k[2] * ds;
                    let x = add(self.eye, view, s);
                    let phase = k[0] * phase_rayleigh(nu) + k[1] * phase_mie(nu, m.mie_g());
                    single += t * phase * ds * self.sunlight(c, x, SHADOW_PIECES);
                    first.push((s, t * (k[0] + k[1]) * ds, k));
                }
                let t_end = (-tau).exp();
                if ground {
                    let cos_s = dot(n_g, self.sun).max(0.0);
                    let e = self.sunlight(c, scale(n_g, m.rb + 1e-3), SHADOW_PIECES);
                    single += t_end * m.albedo[c] / PI * cos_s * e;
                }
                let total: f64 = first.iter().map(|f| f.1).sum();
                let mut cdf = Vec::with_capacity(first.len());
                first.iter().fold(0.0, |a, f| {
                    cdf.push(a + f.1);
                    a + f.1
                });
                let estimates: Vec<f64> = (0..paths)
                    .into_par_iter()
                    .map(|i| {
                        let mut rng = Rng::new(seed ^ ((c as u64) << 40) ^ (i as u64 * 0x51_7cc1));
                        // A volume vertex on the view, then (a view to the ground) the ground.
                        let u = rng.next() * total;
                        let j = cdf.partition_point(|&x| x < u).min(first.len() - 1);
                        let (s, _, k) = first[j];
                        let (w, weight) = scatter(view, k, m.mie_g(), &mut rng);
                        let mut est =
                            total * weight * self.trace(c, add(self.eye, view, s), w, &mut rng);
                        if ground {
                            let w = around(n_g, rng.next().sqrt(), 2.0 * PI * rng.next());
                            let p = scale(n_g, m.rb + 1e-3);
                            est += t_end * m.albedo[c] * self.trace(c, p, w, &mut rng);
                        }
                        est
                    })
                    .collect();
                let mean = estimates.iter().sum::<f64>() / paths as f64;
                let var =
                    estimates.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (paths - 1) as f64;
                [single, mean, (var / paths as f64).sqrt()]
            })
            .collect()
    }
}
