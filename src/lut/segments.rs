//! A ray cut into segments, the common ground of the single- and multiple-scattering integrals.
//!
//! Along each segment the extinction is taken as constant, so a source S constant on it
//! contributes `T(x→s_i) · S · Δs · (1 − e^{−Δτ}) / Δτ` (the analytic integral of
//! `e^{−μe s}` over the segment) instead of a Riemann sum; thick media stay stable because the
//! weight saturates at `1 / μe` rather than growing with Δs.

use super::coords::integrated_length;
use super::medium::{
    Columns, GroupCoefficients, Media, ProfilesAt, segment_escape, transmittance_of,
};
use crate::geometry::param::Shell;
use crate::geometry::{mu_at, radius_at, ray_hits_sphere};
use glam::Vec4;

/// One segment of a ray: its middle, and the medium it holds.
#[derive(Clone, Copy, Debug)]
pub struct Segment {
    /// Distance from the ray's origin to the middle of the segment.
    pub d_mid: f64,
    pub r_mid: f64,
    pub mu_mid: f64,
    /// Length of the segment.
    pub ds: f64,
    /// Column densities inside the segment.
    pub columns: Columns,
    /// Column densities from the ray's origin to the start of the segment.
    pub columns_before: Columns,
}

impl Segment {
    /// The piece of the ray (r, μ) between distances `s0` (where the profiles are `p0`) and
    /// `s1`, after `before` of columns; and the profiles at `s1`, where the next piece starts.
    pub fn between(
        media: &Media,
        (r, mu): (f64, f64),
        (s0, p0): (f64, &ProfilesAt),
        s1: f64,
        before: Columns,
    ) -> (Segment, ProfilesAt) {
        let p1 = media.profiles_at(radius_at(r, mu, s1) - media.bottom_radius);
        let ds = s1 - s0;
        let d_mid = 0.5 * (s0 + s1);
        let r_mid = radius_at(r, mu, d_mid);
        let segment = Segment {
            d_mid,
            r_mid,
            mu_mid: mu_at(r, mu, d_mid, r_mid),
            ds,
            columns: media.columns_between(p0, &p1, ds),
            columns_before: before,
        };
        (segment, p1)
    }
}

/// Cuts the ray (r, μ) of length `d` into `n` segments crowded quadratically towards the
/// ray's lowest point (its start for upward rays, the ground for rays that hit it, the
/// perigee for rays that dip and rise again), where the density is highest: a 1.2 km Mie
/// layer under a 60 km ray gets segments of tens of metres, not 1.5 km. (With equal segments
/// the sun's transmittance at a segment's middle stands for a layer whose light comes from
/// its bottom, and a haze's single scattering comes out high.)
pub fn segments(media: &Media, r: f64, mu: f64, d: f64, n: usize, out: &mut Vec<Segment>) {
    segments_spaced(media, (r, mu, d), n, Spacing::TowardLowest, out);
}

/// How [`segments_spaced`] places a ray's segments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spacing {
    /// Crowded quadratically toward the ray's lowest point ([`segments`]).
    TowardLowest,
    /// Of equal length on each side of the lowest point: for a twilight view, whose light
    /// comes from the lit upper part of the ray, which the crowding leaves to a few long
    /// segments.
    Even,
}

/// [`segments`] with the segments placed by `spacing`.
pub fn segments_spaced(
    media: &Media,
    (r, mu, d): (f64, f64, f64),
    n: usize,
    spacing: Spacing,
    out: &mut Vec<Segment>,
) {
    out.clear();
    let n = n.max(1);
    let rb = media.bottom_radius;
    // Distance to the lowest point along the ray: s_p = −r μ (the perigee) clamped to [0, d].
    let s_p = (-r * mu).clamp(0.0, d);
    // Segments before and after the lowest point, in proportion to the lengths.
    let n_before = if s_p <= 0.0 {
        0
    } else if s_p >= d {
        n
    } else {
        (((s_p / d) * n as f64).round() as usize).clamp(1, n - 1)
    };
    let n_after = n - n_before;
    // Boundary k of n: dense near s_p on both sides, or even on each side.
    let even = spacing == Spacing::Even;
    let boundary = |k: usize| -> f64 {
        if k <= n_before {
            let u = k as f64 / n_before.max(1) as f64;
            if even {
                s_p * u
            } else {
                s_p * (1.0 - (1.0 - u) * (1.0 - u))
            }
        } else {
            let u = (k - n_before) as f64 / n_after.max(1) as f64;
            s_p + (d - s_p) * if even { u } else { u * u }
        }
    };
    let mut s0 = 0.0;
    let mut p0 = media.profiles_at(r - rb);
    let mut before = Vec4::ZERO;
    for k in 1..=n {
        let s1 = if k == n { d } else { boundary(k) };
        if s1 - s0 <= 0.0 {
            continue;
        }
        let (segment, p1) = Segment::between(media, (r, mu), (s0, &p0), s1, before);
        out.push(segment);
        before += segment.columns;
        s0 = s1;
        p0 = p1;
    }
}

/// The ray (r, μ) as the integrals take it, to the ground or to the top (at least
/// [`super::coords::MIN_RAY_LENGTH`]), cut into `steps` segments: whether it hits the ground,
/// its length, and its segments.
pub fn cut_ray(
    shell: &Shell,
    media: &Media,
    r: f64,
    mu: f64,
    steps: usize,
) -> (bool, f64, Vec<Segment>) {
    cut_ray_spaced(shell, media, (r, mu), steps, Spacing::TowardLowest)
}

/// [`cut_ray`] with the segments placed by `spacing`.
pub fn cut_ray_spaced(
    shell: &Shell,
    media: &Media,
    (r, mu): (f64, f64),
    steps: usize,
    spacing: Spacing,
) -> (bool, f64, Vec<Segment>) {
    let ground = ray_hits_sphere(r, mu, shell.bottom_radius);
    let d = integrated_length(shell, r, mu, ground);
    let mut segs = Vec::with_capacity(steps);
    segments_spaced(media, (r, mu, d), steps, spacing, &mut segs);
    (ground, d, segs)
}

/// Per-segment weights for one channel group: `T(x→s_i) · (1 − e^{−Δτ}) / Δτ`. A source term
/// `S` (per metre) constant on segment i contributes `weight_i · S · Δs`.
pub fn segment_weights(g: &GroupCoefficients, segs: &[Segment], out: &mut Vec<Vec4>) {
    out.clear();
    // T(x→s_i) as the running product of the segments' own transmittances: one exponential
    // per segment instead of two.
    let mut t_before = match segs.first() {
        Some(s) => transmittance_of(g.optical_depth(s.columns_before)),
        None => return,
    };
    out.extend(segs.iter().map(|s| {
        let tau = g.optical_depth(s.columns);
        let t = transmittance_of(tau);
        let w = t_before * segment_escape(tau, t);
        t_before *= t;
        w
    }));
}

/// Transmittance along the whole ray, from its segments.
pub fn total_transmittance(g: &GroupCoefficients, segs: &[Segment]) -> Vec4 {
    match segs.last() {
        Some(s) => transmittance_of(g.optical_depth(s.columns_before + s.columns)),
        None => Vec4::ONE,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::{Atmosphere, preset};

    /// Both spacings cover the ray exactly; even segments are of one length on each side of
    /// a perigee, the crowded ones shortest at the lowest point.
    #[test]
    fn even_and_crowded_segments_cover_the_ray() {
        let a = Atmosphere::new(&preset("earth").expect("preset")).expect("valid");
        let media = Media::new(&a);
        let r = a.bottom_radius + 2000.0;
        for (mu, d) in [(0.3, 150_000.0), (-0.01, 400_000.0)] {
            for spacing in [Spacing::Even, Spacing::TowardLowest] {
                let mut segs = Vec::new();
                segments_spaced(&media, (r, mu, d), 40, spacing, &mut segs);
                let total: f64 = segs.iter().map(|s| s.ds).sum();
                assert!((total / d - 1.0).abs() < 1e-12, "{spacing:?} {total}");
                let s_p = (-r * mu).clamp(0.0, d);
                let side = |s: &&Segment| s.d_mid < s_p;
                for part in [
                    segs.iter().filter(side).collect::<Vec<_>>(),
                    segs.iter().filter(|s| !side(s)).collect(),
                ] {
                    let (lo, hi) = part.iter().fold((f64::MAX, 0.0f64), |(lo, hi), s| {
                        (lo.min(s.ds), hi.max(s.ds))
                    });
                    if spacing == Spacing::Even && !part.is_empty() {
                        assert!(hi / lo - 1.0 < 1e-9, "{mu}: {lo} {hi}");
                    }
                }
            }
        }
        let mut crowded = Vec::new();
        segments(&media, r, 0.3, 150_000.0, 40, &mut crowded);
        assert!(crowded[0].ds * 10.0 < crowded[39].ds);
    }
}
