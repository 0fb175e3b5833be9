//! A ray cut into segments, the common ground of the single- and multiple-scattering integrals.
//!
//! Along each segment the extinction is taken as constant, so a source S constant on it
//! contributes `T(x→s_i) · S · Δs · (1 − e^{−Δτ}) / Δτ` (the analytic integral of
//! `e^{−μe s}` over the segment) instead of a Riemann sum; thick media stay stable because the
//! weight saturates at `1 / μe` rather than growing with Δs.

use super::medium::{Columns, GroupCoefficients, Media, segment_escape, transmittance_of};
use crate::geometry::{mu_at, radius_at};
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

/// Cuts the ray (r, μ) of length `d` into `n` equal segments.
pub fn segments(media: &Media, r: f64, mu: f64, d: f64, n: usize, out: &mut Vec<Segment>) {
    out.clear();
    let rb = media.bottom_radius;
    let ds = d / n as f64;
    let mut h0 = r - rb;
    let mut before = Vec4::ZERO;
    for i in 0..n {
        let d1 = ds * (i + 1) as f64;
        let h1 = radius_at(r, mu, d1) - rb;
        let d_mid = ds * (i as f64 + 0.5);
        let r_mid = radius_at(r, mu, d_mid);
        let columns = media.segment_columns(h0, h1, ds);
        out.push(Segment {
            d_mid,
            r_mid,
            mu_mid: mu_at(r, mu, d_mid, r_mid),
            ds,
            columns,
            columns_before: before,
        });
        before += columns;
        h0 = h1;
    }
}

/// Per-segment weights for one channel group: `T(x→s_i) · (1 − e^{−Δτ}) / Δτ`. A source term
/// `S` (per metre) constant on segment i contributes `weight_i · S · Δs`.
pub fn segment_weights(g: &GroupCoefficients, segs: &[Segment], out: &mut Vec<Vec4>) {
    out.clear();
    out.extend(segs.iter().map(|s| {
        transmittance_of(g.optical_depth(s.columns_before))
            * segment_escape(g.optical_depth(s.columns))
    }));
}

/// Transmittance along the whole ray, from its segments.
pub fn total_transmittance(g: &GroupCoefficients, segs: &[Segment]) -> Vec4 {
    match segs.last() {
        Some(s) => transmittance_of(g.optical_depth(s.columns_before + s.columns)),
        None => Vec4::ONE,
    }
}
