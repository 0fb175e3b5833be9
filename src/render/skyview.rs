//! The sky-view table filled from a LUT set's 4-D tables (see [`crate::lut::skyview`]).

pub use crate::lut::skyview::{
    Components, Shape, SkyView, Viewpoint, relative_azimuth, zero_components,
};

use super::components_groups;
use crate::lut::LutSet;

/// The sky-view table of an observer at radius `r` (inside the atmosphere) with the sun at
/// zenith cosine `mu_s`, read from the 4-D tables (an altitude set's: integrated per row).
pub fn from_luts(lut: &LutSet, r: f64, mu_s: f64, half: usize, azimuth: usize) -> SkyView {
    // An altitude set integrates its views; the scene's fill shares one ray per row.
    if let crate::lut::Domain::Altitude { .. } = lut.domain {
        return crate::lut::scene::altitude_skyview(lut, r, mu_s, (half, azimuth));
    }
    let at = Viewpoint {
        r,
        bottom_radius: lut.shell.bottom_radius,
        mu_s,
    };
    let shape = Shape {
        half,
        azimuth,
        groups: lut.groups.len(),
        ground_views: true,
    };
    SkyView::fill(at, shape, |v, sun, out| {
        components_groups(lut, r, v, sun, out);
    })
}
