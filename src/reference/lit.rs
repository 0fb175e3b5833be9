//! The lit-part estimate of a camera path's next order ([`super::ReferenceOptions::line_estimates`]):
//! instead of a next-event estimate at the path's next collision, which the planet's shadow
//! leaves dark for nearly every path in twilight, one point drawn in the lit part of the next
//! ray (docs/accuracy.md, "Twilight paths estimate in the lit part of their next ray").

use super::medium::{Media, SLOTS};
use super::montecarlo::{
    Event, Kind, above_ground, nee_ground, nee_volume, on_ground, pick, positive,
};
use super::quadrature::Track;
use super::ray::{Line, segment};
use super::rng::Rng;
use glam::DVec3;

/// Radii of the shadows a lit-part estimate samples outside of, beyond the planet's own (its
/// umbra less the penumbra): a point just outside the planet's shadow sees the sun through
/// the densest air, so most of the light comes from above the shadow of a sphere a little
/// larger than the planet.
const LIT_LAYERS_M: [f64; 3] = [8_000.0, 18_000.0, 35_000.0];

/// How often [`nee_lit`] draws in each cylinder's lit part (of those holding any mass): half
/// the time the planet's own, whose lit part holds all the light (a sunset's light comes
/// mostly from low air where the sun is still up), the rest above the larger shadows (a
/// twilight's from high air: a point just outside the planet's shadow sees the sun through
/// the densest air). docs/accuracy.md has the noise of each choice.
const LIT_MIXTURE: [f64; 4] = [0.5, 1.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0];

/// The radii of the shadow cylinders of [`nee_lit`]'s mixture: the planet's less the
/// penumbra, then those of [`LIT_LAYERS_M`]. A point `d` behind the terminator's plane sees
/// part of the disc down to `R − d tan α` from the axis, and the atmosphere's points reach
/// `d = √(r_top² − R²)` (a few percent more at the very top of the night side, where the
/// sliver of disc such a point could see is seen along a ray grazing the ground, so what
/// the cylinder leaves out there is dark).
fn shadow_radii(m: &Media) -> [f64; 4] {
    let reach = ((m.top - m.bottom) * (m.top + m.bottom)).max(0.0).sqrt();
    let umbra = m.bottom - 1.01 * reach * m.sun_radius.tan() - 1.0;
    [
        umbra,
        m.bottom + LIT_LAYERS_M[0],
        m.bottom + LIT_LAYERS_M[1],
        m.bottom + LIT_LAYERS_M[2],
    ]
}

/// Whether the point y lies in the shadow cylinder of `radius` behind the planet.
fn in_shadow(y: DVec3, sun: DVec3, radius: f64) -> bool {
    y.dot(sun) < 0.0 && (y - sun * y.dot(sun)).length() < radius
}

/// The parts of the ray from `x` along `dir` within `[s0, s1]` outside the shadow cylinder
/// of `radius` (axis through the centre along the sun).
fn lit_intervals(
    (x, dir): (DVec3, DVec3),
    sun: DVec3,
    radius: f64,
    (s0, s1): (f64, f64),
) -> Vec<(f64, f64)> {
    // |x⊥ + s dir⊥|² = radius², ⊥ perpendicular to the sun.
    let (xp, vp) = (x - sun * x.dot(sun), dir - sun * dir.dot(sun));
    let mut cuts = vec![s0];
    let a = vp.length_squared();
    if a > 1e-24 {
        let b = xp.dot(vp) / a;
        let c = (xp.length_squared() - radius * radius) / a;
        let disc = b * b - c;
        if disc > 0.0 {
            let q = disc.sqrt();
            cuts.extend([-b - q, -b + q].into_iter().filter(|&t| t > s0 && t < s1));
        }
    }
    cuts.push(s1);
    cuts.windows(2)
        .map(|w| (w[0], w[1]))
        .filter(|&(a, b)| b > a && !in_shadow(x + dir * (0.5 * (a + b)), sun, radius))
        .collect()
}

/// One lit part of a ray: its bounds, and per channel the optical depth at its start and its
/// collision mass `T(a) − T(b)`.
struct Span {
    a: f64,
    b: f64,
    tau_a: Vec<f64>,
    mass: Vec<f64>,
}

/// The expectation, over the next collision, of that collision's NEE, estimated with one point
/// drawn in the lit part of the next ray only, for a path leaving `x` along `dir` with weight
/// `w`: `out_c += w_c T_c(x→y) Σ_j μs_{j,c}(y) p_j E_c T_c(y→sun) / q(y)`. The density `q`
/// is a mixture: a shadow cylinder of [`shadow_radii`] drawn uniformly among those whose lit
/// part holds any collision mass, then within its lit part `μe_k T_k / M_k` for a channel k
/// drawn ∝ w (one-sample MIS over channels and cylinders, as the camera's flights over
/// channels). Every point that sees the sun lies outside the first cylinder, so `q > 0`
/// wherever the NEE is. Where the ray ends on the ground, the ground's NEE times
/// `T(x→ground)` is added: the expectation of the ground collision's.
pub(super) fn nee_lit(
    m: &Media,
    (x, dir): (DVec3, DVec3),
    w: &[f64],
    sun: DVec3,
    rng: &mut Rng,
    out: &mut [f64],
) {
    let n = m.channels;
    let line = Line::from_point(x, dir);
    let Some(seg) = segment(&line, m.bottom, m.top) else {
        return;
    };
    let track = Track::new(m, line, seg);
    if seg.ground {
        let total = track.total();
        let u: Vec<f64> = (0..n)
            .map(|c| w[c] * (-m.optical_depth(c, &total)).exp())
            .collect();
        let ground = Event {
            kind: Kind::Ground,
            x: on_ground(m, x + dir * seg.s1),
            u,
            d: [0.0; SLOTS],
        };
        nee_ground(m, &ground, sun, rng, out);
    }
    if !m.any_scattering() {
        return;
    }
    // Optical depths of every channel from x to s: one column quadrature per boundary.
    let tau_at = |s: f64| {
        let col = track.columns_at(m, s);
        (0..n)
            .map(|c| m.optical_depth(c, &col))
            .collect::<Vec<f64>>()
    };
    let radii = shadow_radii(m);
    // Per cylinder: its lit spans, and per channel their total mass.
    let layers: Vec<(Vec<Span>, Vec<f64>)> = radii
        .iter()
        .map(|&radius| {
            let spans: Vec<Span> = lit_intervals((x, dir), sun, radius, (seg.s0, seg.s1))
                .into_iter()
                .map(|(a, b)| {
                    let (tau_a, tau_b) = (tau_at(a), tau_at(b));
                    let mass = (0..n)
                        .map(|c| {
                            let dtau = (tau_b[c] - tau_a[c]).max(0.0);
                            (-tau_a[c]).exp() * -(-dtau).exp_m1()
                        })
                        .collect();
                    Span { a, b, tau_a, mass }
                })
                .collect();
            let total = (0..n)
                .map(|c| spans.iter().map(|sp| sp.mass[c]).sum())
                .collect();
            (spans, total)
        })
        .collect();
    // Channel k ∝ w among those with mass in the widest lit part (every other is inside it).
    let q: Vec<f64> = (0..n)
        .map(|c| {
            if layers[0].1[c] > 0.0 {
                w[c].max(0.0)
            } else {
                0.0
            }
        })
        .collect();
    let qsum: f64 = q.iter().sum();
    if !positive(qsum) {
        return;
    }
    let k = pick(&q, rng.uniform() * qsum);
    let mix = LIT_MIXTURE;
    let beta = |c: usize, i: usize| if layers[i].1[c] > 0.0 { mix[i] } else { 0.0 };
    let live = |c: usize| (0..layers.len()).map(|i| beta(c, i)).sum::<f64>();
    let which: Vec<f64> = (0..layers.len()).map(|i| beta(k, i)).collect();
    let layer = &layers[pick(&which, rng.uniform() * live(k))];
    let masses: Vec<f64> = layer.0.iter().map(|sp| sp.mass[k]).collect();
    let span = &layer.0[pick(&masses, rng.uniform() * layer.1[k])];
    // τ* = τ(a) − ln(1 − ξ (1 − e^{−Δτ})) inside the span, stable for thin ones.
    let dtau_mass = span.mass[k] / (-span.tau_a[k]).exp();
    let tau_star = span.tau_a[k] - (-(rng.uniform() * dtau_mass)).ln_1p();
    let s = track
        .invert(m, k, tau_star.min(m.optical_depth(k, &track.total())))
        .clamp(span.a, span.b);
    let mut t = vec![0.0; n];
    m.transmittance(&track.columns_at(m, s), &mut t);
    let d = m.densities(line.radius(s) - m.bottom);
    let y = x + dir * s;
    // The mixture's density at s: Σ_c π_c Σ_cylinders (1/live_c) 1[s lit] μe_c T_c / M_c.
    let pdf = (0..n)
        .filter(|&c| q[c] > 0.0)
        .map(|c| {
            let lit: f64 = (0..layers.len())
                .filter(|&i| layers[i].1[c] > 0.0 && !in_shadow(y, sun, radii[i]))
                .map(|i| beta(c, i) / layers[i].1[c])
                .sum();
            q[c] * m.extinction(c, &d) * t[c] * lit / live(c)
        })
        .sum::<f64>()
        / qsum;
    if !positive(pdf) {
        return;
    }
    let ev = Event {
        kind: Kind::Volume,
        x: above_ground(m, y),
        u: (0..n).map(|c| w[c] * t[c] / pdf).collect(),
        d,
    };
    nee_volume(m, &ev, dir, sun, rng, out);
}
