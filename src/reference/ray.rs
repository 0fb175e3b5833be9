//! Straight rays in a spherically symmetric atmosphere, and where they meet its two spheres.
//!
//! A ray from a point at radius `r₀` with zenith cosine `μ` is, by symmetry, described by the
//! distance `s` along it alone: `r(s)² = r₀² + 2 r₀ μ s + s² = r_p² + (s − s_p)²`, where
//! `s_p = −r₀ μ` is where it passes closest to the centre and `r_p = r₀ √(1 − μ²)` is that
//! closest radius. Writing `r(s)` around the closest point avoids cancellation on long rays.

use glam::DVec3;

/// A ray reduced to its radial geometry.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Line {
    pub r0: f64,
    pub mu: f64,
    /// Distance to the point of closest approach, `s_p = −r₀ μ` (negative: already past it).
    pub sp: f64,
    /// Closest radius squared, `r_p² = r₀² (1 − μ)(1 + μ)`.
    pub rp2: f64,
    pub rp: f64,
}

impl Line {
    pub(crate) fn new(r0: f64, mu: f64) -> Line {
        let mu = mu.clamp(-1.0, 1.0);
        let rp2 = r0 * r0 * ((1.0 - mu) * (1.0 + mu));
        Line {
            r0,
            mu,
            sp: -r0 * mu,
            rp2,
            rp: rp2.sqrt(),
        }
    }

    /// The ray from the point `x` along the unit vector `dir`.
    pub(crate) fn from_point(x: DVec3, dir: DVec3) -> Line {
        let r0 = x.length();
        let mu = if r0 > 0.0 { x.dot(dir) / r0 } else { 1.0 };
        Line::new(r0, mu)
    }

    /// `r(s) = √(r_p² + (s − s_p)²)`.
    #[inline]
    pub(crate) fn radius(&self, s: f64) -> f64 {
        let u = s - self.sp;
        (self.rp2 + u * u).sqrt()
    }

    /// The distance from the closest point at which the ray has radius `rho ≥ r_p`:
    /// `√(ρ² − r_p²) = √((ρ − r_p)(ρ + r_p))`.
    #[inline]
    pub(crate) fn half_chord(&self, rho: f64) -> f64 {
        ((rho - self.rp) * (rho + self.rp)).max(0.0).sqrt()
    }
}

/// The part of a ray inside the atmosphere: `s ∈ [s0, s1]`, ending on the ground or not.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Segment {
    pub s0: f64,
    pub s1: f64,
    pub ground: bool,
}

impl Segment {
    /// The segment cut at distance `d` from the line's origin: what lies beyond it is left
    /// out, and for a finite `d` the ground's own light too (a segment to a point on the ground
    /// holds what is scattered into the view before it); `None` when nothing is left.
    pub fn clipped(self, d: f64) -> Option<Segment> {
        if d.is_infinite() {
            return Some(self);
        }
        if d >= self.s1 {
            return Some(Segment {
                ground: false,
                ..self
            });
        }
        (d > self.s0).then_some(Segment {
            s0: self.s0,
            s1: d,
            ground: false,
        })
    }
}

/// The two roots of `s² + 2bs + c = 0` in the stable form `q = −(b + sign(b)√(b² − c))`,
/// roots `q` and `c/q` (Press et al., Numerical Recipes §5.6), with the discriminant given
/// separately as `D = b² − c ≥ 0` computed without cancellation by the caller.
#[inline]
fn roots(b: f64, c: f64, disc: f64) -> (f64, f64) {
    let sq = disc.max(0.0).sqrt();
    let q = -(b + sq.copysign(b));
    if q == 0.0 {
        return (0.0, 0.0);
    }
    let (x, y) = (q, c / q);
    if x <= y { (x, y) } else { (y, x) }
}

/// Intersections of a line with the sphere of radius ρ, as (near, far) distances, or `None`
/// if it misses. `b = r₀ μ`, `c = (r₀ − ρ)(r₀ + ρ)`, `D = (ρ − r_p)(ρ + r_p)`.
pub(crate) fn sphere(line: &Line, rho: f64) -> Option<(f64, f64)> {
    if line.rp > rho {
        return None;
    }
    let b = line.r0 * line.mu;
    let c = (line.r0 - rho) * (line.r0 + rho);
    let disc = (rho - line.rp) * (rho + line.rp);
    Some(roots(b, c, disc))
}

/// Where a ray from radius `r₀ ≥ bottom` runs inside the atmosphere (forward, s ≥ 0), or
/// `None` when it never enters it. A ray starting on the ground and pointing down (μ < 0)
/// hits the ground at s = 0; one tangent to the ground (μ = 0) grazes it and goes on.
pub(crate) fn segment(line: &Line, bottom: f64, top: f64) -> Option<Segment> {
    let r0 = line.r0;
    let downward = line.mu < 0.0;
    let s0 = if r0 > top {
        if !downward {
            return None;
        }
        let (near, _) = sphere(line, top)?;
        near.max(0.0)
    } else {
        0.0
    };
    // The ground, met only going down with the closest approach below it.
    if downward && line.rp < bottom {
        let b = r0 * line.mu;
        let c = ((r0 - bottom) * (r0 + bottom)).max(0.0);
        let disc = (bottom - line.rp) * (bottom + line.rp);
        let q = -b + disc.max(0.0).sqrt(); // > 0 since b < 0
        let near = if q > 0.0 { c / q } else { 0.0 };
        return Some(Segment {
            s0,
            s1: near.max(s0),
            ground: true,
        });
    }
    let (_, far) = sphere(line, top)?;
    (far > s0).then_some(Segment {
        s0,
        s1: far,
        ground: false,
    })
}

/// Where the line `x(s) = o + s v` crosses the planet's shadow cylinder (axis through the
/// centre along the sun direction `sun`, radius `bottom`), on the night side `x · sun < 0`:
/// `|o⊥ + s v⊥|² = R²` with `⊥` the part perpendicular to `sun`.
pub(crate) fn shadow_crossings(o: DVec3, v: DVec3, sun: DVec3, bottom: f64) -> Vec<f64> {
    let op = o - sun * o.dot(sun);
    let vp = v - sun * v.dot(sun);
    let a = vp.length_squared();
    let mut out = Vec::new();
    if a <= 1e-24 {
        return out;
    }
    // s² + 2 (b/a) s + c/a = 0
    let b = op.dot(vp) / a;
    let c = (op.length_squared() - bottom * bottom) / a;
    let disc = b * b - c;
    if disc <= 0.0 {
        return out;
    }
    let (s1, s2) = roots(b, c, disc);
    for s in [s1, s2] {
        if s.is_finite() && (o + v * s).dot(sun) < 0.0 {
            out.push(s);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f64 = 6_360_000.0;
    const TOP: f64 = 6_420_000.0;

    #[test]
    fn vertical_and_horizontal_segments() {
        let up = segment(&Line::new(R, 1.0), R, TOP).expect("up");
        assert!((up.s1 - 60_000.0).abs() < 1e-6 && !up.ground);
        let down = segment(&Line::new(R + 1000.0, -1.0), R, TOP).expect("down");
        assert!((down.s1 - 1000.0).abs() < 1e-9 && down.ground);
        let horizon = segment(&Line::new(R, 0.0), R, TOP).expect("horizontal");
        let expected = ((TOP - R) * (TOP + R)).sqrt();
        assert!((horizon.s1 - expected).abs() < 1e-6 && !horizon.ground);
        let on_ground_down = segment(&Line::new(R, -1e-3), R, TOP).expect("ground");
        assert!(on_ground_down.ground && on_ground_down.s1 == 0.0);
    }

    #[test]
    fn from_space() {
        // 1000 km up, looking straight down: enters at 940 km, lands at 1000 km.
        let s = segment(&Line::new(R + 1e6, -1.0), R, TOP).expect("hit");
        assert!((s.s0 - 940_000.0).abs() < 1e-6 && (s.s1 - 1e6).abs() < 1e-6 && s.ground);
        assert!(segment(&Line::new(R + 1e6, 0.0), R, TOP).is_none());
        assert!(segment(&Line::new(R + 1e6, 1.0), R, TOP).is_none());
    }

    #[test]
    fn grazing_near_root_is_accurate() {
        // A ray 1 m above the ground, slightly down: the quadratic's small root without
        // cancellation. μ = −√(1 − (R/(R+1))²) · 1.5 hits the ground at a finite distance.
        let r0 = R + 1.0;
        let mu_h = -((r0 - R) * (r0 + R)).sqrt() / r0;
        let seg = segment(&Line::new(r0, 1.5 * mu_h), R, TOP).expect("ground");
        assert!(seg.ground);
        let line = Line::new(r0, 1.5 * mu_h);
        assert!(
            (line.radius(seg.s1) - R).abs() < 1e-6,
            "{}",
            line.radius(seg.s1) - R
        );
    }
}
