//! The sky-view table of one scene: the components of the radiance over (view zenith, azimuth
//! from the sun) for one observer and one sun, so that a map needs a 2-D lookup per pixel
//! instead of three 4-D ones (Hillaire 2020, "sky-view LUT").
//!
//! The zenith axis is split at the horizon, as the 4-D tables are, with each half crowded
//! towards the horizon (`x = ½(1 − √(1 − t))` above, `x = ½ + ½√t` below, t the normalised
//! angle from the zenith or from the horizon): the radiance changes fastest there. The phase
//! functions are applied per pixel, so the sun's Mie glow stays as sharp as the phase function.

use crate::geometry::horizon_cosine;
use glam::{DVec3, Vec4};
use rayon::prelude::*;
use std::f64::consts::PI;

/// The parts of a view's radiance before the phase functions: `rayleigh` and `mie` are
/// single scattering without its phase function (`L = rayleigh · p_R(ν) + mie · p_M(ν) +
/// rest`), `rest` is multiple scattering plus the light the ground sends along the view.
/// Per channel group.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Components {
    pub rayleigh: Vec4,
    pub mie: Vec4,
    pub rest: Vec4,
}

/// A scene's sky-view table.
#[derive(Clone, Debug)]
pub struct SkyView {
    /// Texels per zenith half (sky, ground) and along the azimuth [0, π].
    pub half: usize,
    pub azimuth: usize,
    /// Zenith angle of the horizon seen by the observer, rad.
    pub horizon_zenith: f64,
    pub groups: usize,
    /// `[zenith][azimuth][group]`.
    pub cells: Vec<Components>,
}

/// Zenith angle of texel `i` of the zenith axis (`2·half` texels: sky half, then ground).
fn texel_zenith(i: usize, half: usize, theta_h: f64) -> f64 {
    let unit = |k: usize| {
        if half <= 1 {
            0.0
        } else {
            k as f64 / (half - 1) as f64
        }
    };
    if i < half {
        // x = ½(1 − √(1 − t)) ∈ [0, ½] over the sky: t = 1 − (1 − 2x)².
        let x = 0.5 * unit(i);
        let t = 1.0 - (1.0 - 2.0 * x).powi(2);
        t * theta_h
    } else {
        let x = 0.5 + 0.5 * unit(i - half);
        let t = (2.0 * x - 1.0).powi(2);
        theta_h + t * (PI - theta_h)
    }
}

/// Continuous texel coordinate within its half for a zenith angle; `ground` picks the half.
fn zenith_coord(theta: f64, ground: bool, half: usize, theta_h: f64) -> f64 {
    let n = (half.max(2) - 1) as f64;
    if !ground {
        let t = (theta / theta_h).clamp(0.0, 1.0);
        (1.0 - (1.0 - t).sqrt()) * n
    } else {
        let t = ((theta - theta_h) / (PI - theta_h)).clamp(0.0, 1.0);
        t.sqrt() * n
    }
}

/// The horizontal angle between `v` and the sun, in [0, π].
pub fn relative_azimuth(v: DVec3, sun: DVec3) -> f64 {
    let a = (v.x * v.x + v.z * v.z).sqrt();
    let b = (sun.x * sun.x + sun.z * sun.z).sqrt();
    if a < 1e-12 || b < 1e-12 {
        return 0.0;
    }
    ((v.x * sun.x + v.z * sun.z) / (a * b))
        .clamp(-1.0, 1.0)
        .acos()
}

/// The sun at zenith cosine μs, at azimuth 0 of the sky-view frame.
pub fn frame_sun(mu_s: f64) -> DVec3 {
    DVec3::new((1.0 - mu_s * mu_s).max(0.0).sqrt(), mu_s, 0.0)
}

/// A view at zenith θ, azimuth φ from the sun, in the sky-view frame.
pub fn frame_view(theta: f64, phi: f64) -> DVec3 {
    DVec3::new(
        theta.sin() * phi.cos(),
        theta.cos(),
        theta.sin() * phi.sin(),
    )
}

/// Where a sky-view table looks from: the observer's distance from the planet's centre
/// (inside the atmosphere), the ground's radius, and the sun's zenith cosine there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewpoint {
    pub r: f64,
    pub bottom_radius: f64,
    pub mu_s: f64,
}

/// The shape of a sky-view table: texels per zenith half (sky, ground) and along the azimuth
/// [0, π], channel groups per texel, and whether the ground half is filled (without, it
/// stays 0: no view asks for it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shape {
    pub half: usize,
    pub azimuth: usize,
    pub groups: usize,
    pub ground_views: bool,
}

impl SkyView {
    /// Fills the table: `cell(view, sun, out)` writes the components of one view, with both
    /// directions in a frame where the sun is at azimuth 0 and +Y is up.
    pub fn fill(
        at: Viewpoint,
        shape: Shape,
        cell: impl Fn(DVec3, DVec3, &mut [Components]) + Sync,
    ) -> SkyView {
        SkyView::fill_rows(
            at,
            shape,
            |_| (),
            |_, views, sun, out| {
                let groups = shape.groups;
                for (v, out) in views.iter().zip(out.chunks_mut(groups.max(1))) {
                    cell(*v, sun, out);
                }
            },
        )
    }

    /// [`SkyView::fill`] where the views of one zenith row share work: `prepare(μ)` runs
    /// once per row (every view of a row has the same zenith cosine, so the same ray
    /// through the atmosphere up to its azimuth), and `cells(made, views, sun, out)` writes
    /// the components of the row's every view, azimuth by azimuth, `groups` per view.
    pub fn fill_rows<P>(
        at: Viewpoint,
        shape: Shape,
        prepare: impl Fn(f64) -> P + Sync,
        cells: impl Fn(&P, &[DVec3], DVec3, &mut [Components]) + Sync,
    ) -> SkyView {
        let Shape {
            half,
            azimuth,
            groups,
            ground_views: ground,
        } = shape;
        let theta_h = horizon_cosine(at.r, at.bottom_radius).acos();
        let sun = frame_sun(at.mu_s);
        let rows: Vec<Vec<Components>> = (0..2 * half)
            .into_par_iter()
            .map(|iz| {
                let theta = texel_zenith(iz, half, theta_h);
                // The horizon texels themselves: nudged to their side of the split.
                let theta = if iz + 1 == half {
                    theta - 1e-9
                } else if iz == half {
                    theta + 1e-9
                } else {
                    theta
                };
                let mut row = vec![Components::default(); azimuth * groups];
                // The ground half stays 0 when no view asks for it.
                if !(ground || iz < half) {
                    return row;
                }
                let shared = prepare(frame_view(theta, 0.0).y);
                let views: Vec<DVec3> = (0..azimuth)
                    .map(|ia| frame_view(theta, PI * ia as f64 / (azimuth.max(2) - 1) as f64))
                    .collect();
                cells(&shared, &views, sun, &mut row);
                row
            })
            .collect();
        SkyView {
            half,
            azimuth,
            horizon_zenith: theta_h,
            groups,
            cells: rows.into_iter().flatten().collect(),
        }
    }

    /// Where a view zenith angle falls on the zenith axis (`ground` from the exact view).
    #[inline]
    pub fn zenith_at(&self, theta: f64, ground: bool) -> (usize, f32) {
        let z = zenith_coord(theta, ground, self.half, self.horizon_zenith);
        let n = self.half.max(2);
        let z0 = (z.floor() as usize).min(n - 2);
        let offset = if ground { self.half } else { 0 };
        (offset + z0, (z - z0 as f64).clamp(0.0, 1.0) as f32)
    }

    /// Where a view's horizontal angle from the sun (in [0, π]) falls on the azimuth axis.
    #[inline]
    pub fn azimuth_at(&self, phi: f64) -> (usize, f32) {
        let n = self.azimuth.max(2);
        let a = phi / PI * (n - 1) as f64;
        let a0 = (a.floor() as usize).min(n - 2);
        (a0, (a - a0 as f64).clamp(0.0, 1.0) as f32)
    }

    /// The components along the observer-frame direction `v` with the sun along `sun`, by
    /// bilinear interpolation within the half `v` falls in; `ground` is decided by the caller
    /// from the exact direction.
    #[inline]
    pub fn sample(&self, v: DVec3, sun: DVec3, ground: bool, out: &mut [Components]) {
        let z = self.zenith_at(v.y.clamp(-1.0, 1.0).acos(), ground);
        let a = self.azimuth_at(relative_azimuth(v, sun));
        self.sample_at(z, a, out);
    }

    /// Bilinear interpolation at precomputed axis positions (a map's rows and columns share
    /// them: see [`SkyView::zenith_at`], [`SkyView::azimuth_at`]).
    #[inline]
    pub fn sample_at(
        &self,
        (z0, wz): (usize, f32),
        (a0, wa): (usize, f32),
        out: &mut [Components],
    ) {
        let g = self.groups;
        let idx = |iz: usize, ia: usize| (iz * self.azimuth + ia) * g;
        let lerp = |a: &Components, b: &Components, w: f32| Components {
            rayleigh: a.rayleigh.lerp(b.rayleigh, w),
            mie: a.mie.lerp(b.mie, w),
            rest: a.rest.lerp(b.rest, w),
        };
        for (k, o) in out.iter_mut().enumerate().take(g) {
            let c00 = &self.cells[idx(z0, a0) + k];
            let c01 = &self.cells[idx(z0, a0 + 1) + k];
            let c10 = &self.cells[idx(z0 + 1, a0) + k];
            let c11 = &self.cells[idx(z0 + 1, a0 + 1) + k];
            *o = lerp(&lerp(c00, c01, wa), &lerp(c10, c11, wa), wz);
        }
    }

    pub fn bytes(&self) -> usize {
        self.cells.len() * std::mem::size_of::<Components>()
    }
}

/// Zero components for `n` groups.
pub fn zero_components(n: usize) -> Vec<Components> {
    vec![
        Components {
            rayleigh: Vec4::ZERO,
            mie: Vec4::ZERO,
            rest: Vec4::ZERO,
        };
        n
    ]
}
