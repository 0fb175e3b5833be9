//! A scene's sky-view table in the three channels of the image a bake writes.
//!
//! A pixel is `out = M · L`, M the 3 × channels matrix of the output (the sRGB weights of the
//! spectral samples for luminance, a selection of three wavelengths for radiance), and
//! `L = R · p_R(ν) + M_ie · p_M(ν) + rest` per channel. Both the bilinear lookup and the phase
//! functions are linear in the components, so `out = (M·R) p_R + (M·M_ie) p_M + M·rest`: the
//! matrix is applied once per texel of the table instead of once per pixel, and a pixel reads
//! three 3-vectors whatever the number of wavelengths. The only per-channel step it skips is
//! the clamp of `L` at 0, a no-op for components that are sums of non-negative terms.

use crate::lut::skyview::SkyView;
use glam::{Vec3A, Vec4};

/// The rows of the output matrix for one channel: its weight in each of the three outputs.
pub type ChannelWeights = [f32; 3];

/// A [`SkyView`] whose components are already in the output's channels.
pub struct ColourView<'a> {
    view: &'a SkyView,
    /// Per texel: Rayleigh, Mie (no phase) and the rest, each as the three outputs.
    cells: Vec<[Vec3A; 3]>,
}

impl<'a> ColourView<'a> {
    /// `weights[c]`: what channel c (group c / 4, lane c % 4) adds to each output per unit
    /// radiance; channels beyond `weights` add nothing.
    pub fn new(view: &'a SkyView, weights: &[ChannelWeights]) -> ColourView<'a> {
        let g = view.groups;
        // Per group, the matrix as three columns of lanes: out_o = Σ_lanes m[o] · L.
        let matrix: Vec<[Vec4; 3]> = (0..g)
            .map(|k| {
                std::array::from_fn(|o| {
                    Vec4::from_array(std::array::from_fn(|lane| {
                        weights.get(4 * k + lane).map_or(0.0, |w| w[o])
                    }))
                })
            })
            .collect();
        // Per texel and part (Rayleigh, Mie, rest): out_o = Σ_groups m_k[o] · part_k.
        let cells = view
            .cells
            .chunks(g.max(1))
            .map(|texel| {
                let mut out = [[0.0f32; 3]; 3];
                for (m, c) in matrix.iter().zip(texel) {
                    for (part, l) in out.iter_mut().zip([c.rayleigh, c.mie, c.rest]) {
                        for (o, m) in part.iter_mut().zip(m) {
                            *o += m.dot(l);
                        }
                    }
                }
                out.map(Vec3A::from_array)
            })
            .collect();
        ColourView { view, cells }
    }

    /// The table this view was made from (for its axes: [`SkyView::zenith_at`],
    /// [`SkyView::azimuth_at`]).
    pub fn view(&self) -> &SkyView {
        self.view
    }

    /// Bilinear interpolation at precomputed axis positions, as [`SkyView::sample_at`].
    #[inline]
    pub fn sample_at(&self, (z0, wz): (usize, f32), (a0, wa): (usize, f32)) -> [Vec3A; 3] {
        let n = self.view.azimuth;
        let lerp = |a: &[Vec3A; 3], b: &[Vec3A; 3], w: f32| -> [Vec3A; 3] {
            std::array::from_fn(|k| a[k].lerp(b[k], w))
        };
        // The two texels of a zenith row side by side: one bounds check per row.
        let row = |iz: usize| {
            let pair = &self.cells[iz * n + a0..iz * n + a0 + 2];
            lerp(&pair[0], &pair[1], wa)
        };
        lerp(&row(z0), &row(z0 + 1), wz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lut::skyview::{Components, Shape, Viewpoint};
    use glam::DVec3;

    /// A baked map (through the colour view) against the same sky asked direction by
    /// direction through the spectral path ([`crate::bake::sky::Sky::pixel`]): radiance to
    /// the bit, luminance to float rounding (the sums run in another order).
    #[test]
    fn a_map_agrees_with_the_spectral_path() {
        use crate::atmosphere::{Atmosphere, preset};
        use crate::bake::{bake_equirect, equirect_direction, sky::Sky};
        use crate::lut::{Domain, LutOptions, LutSet, Quality};
        use crate::render::request::Scene;
        use crate::render::units::Units;
        use std::sync::Arc;
        let atm = Arc::new(Atmosphere::new(&preset("earth").expect("preset")).expect("valid"));
        let r = atm.bottom_radius + 2.0;
        let sun = DVec3::new(0.8, 0.6, 0.0);
        let options = LutOptions {
            quality: Quality::Draft,
            ..Default::default()
        };
        let domain = Domain::Scene {
            observer_radius: r,
            mu_s: sun.y,
            ground_views: true,
        };
        let lut = LutSet::build_domain(atm.clone(), options, domain);
        for units in [Units::Luminance, Units::Radiance] {
            let scene = Scene {
                atmosphere: atm.clone(),
                observer_radius: r,
                sun,
                options,
                units,
                sun_disc: true,
            };
            let map = bake_equirect(&lut, &scene, 64);
            let sky = Sky::new(&lut, &scene, true);
            let mut s = sky.scratch();
            for (k, got) in map.pixels.iter().enumerate() {
                let v = equirect_direction(k % map.width, k / map.width, map.width, map.height);
                let want = sky.pixel(v, &mut s);
                for c in 0..3 {
                    let tol = match units {
                        Units::Radiance => 0.0,
                        Units::Luminance => 2e-6 * want[c].abs().max(1e-3),
                    };
                    assert!(
                        (got[c] - want[c]).abs() <= tol,
                        "{units:?} {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    /// The colour view's pixel is the matrix applied to the spectral view's pixel.
    #[test]
    fn it_commutes_with_the_lookup_and_the_phase() {
        let at = Viewpoint {
            r: 6.361e6,
            bottom_radius: 6.36e6,
            mu_s: 0.5,
        };
        let shape = Shape {
            half: 8,
            azimuth: 6,
            groups: 2,
            ground_views: true,
        };
        // Components that vary with the direction and the channel.
        let sv = SkyView::fill(
            at,
            shape,
            |v: DVec3, _sun: DVec3, out: &mut [Components]| {
                for (k, o) in out.iter_mut().enumerate() {
                    let base = Vec4::new(1.0, 2.0, 3.0, 4.0) * (k as f32 + 1.0);
                    o.rayleigh = base * (1.5 + v.y as f32);
                    o.mie = base * (1.2 + v.x as f32);
                    o.rest = base * (2.0 + v.z as f32);
                }
            },
        );
        let weights: Vec<ChannelWeights> = (0..7)
            .map(|c| [0.1 * c as f32, -0.05 * c as f32 + 0.3, 0.02])
            .collect();
        let cv = ColourView::new(&sv, &weights);
        let mut comps = vec![Components::default(); 2];
        for (z, a) in [((3, 0.25f32), (2, 0.5f32)), ((9, 0.9), (0, 0.1))] {
            sv.sample_at(z, a, &mut comps);
            let c = cv.sample_at(z, a);
            let (p_r, p_m) = (0.07f32, 0.4f32);
            for o in 0..3 {
                let mut want = 0.0f32;
                for (ch, w) in weights.iter().enumerate() {
                    let k = &comps[ch / 4];
                    let l = k.rayleigh[ch % 4] * p_r + k.mie[ch % 4] * p_m + k.rest[ch % 4];
                    want += w[o] * l;
                }
                let got = c[0][o] * p_r + c[1][o] * p_m + c[2][o];
                assert!(
                    (got - want).abs() <= 1e-5 * want.abs().max(1.0),
                    "{got} vs {want}"
                );
            }
        }
    }
}
