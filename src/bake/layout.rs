//! How a map is laid out: the equirectangular map (the default), the six faces of a cube map
//! as one multi-part EXR, a horizontal cross of them in any format, or the cube map's GGX
//! mip chain for split-sum specular lighting.

use super::cubemap::{CubeMap, Part, bake_cubemap, cube_parts, encode_exr_parts};
use super::encode::{ExrOptions, Format, encode};
use super::prefilter::prefilter_ggx;
use super::{EnvMap, bake_equirect};
use crate::atmosphere::ValidationError;
use crate::lut::LutSet;
use crate::render::request::Scene;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    Equirect,
    Cubemap,
    Cross,
}

impl Layout {
    pub fn parse(s: &str) -> Option<Layout> {
        match s {
            "equirect" => Some(Layout::Equirect),
            "cubemap" => Some(Layout::Cubemap),
            "cross" => Some(Layout::Cross),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Prefilter {
    Ggx,
}

impl Prefilter {
    pub fn parse(s: &str) -> Option<Prefilter> {
        (s == "ggx").then_some(Prefilter::Ggx)
    }
}

/// Default face size of the cube layouts.
pub const DEFAULT_FACE_SIZE: u64 = 256;
/// Smallest face served (a 4 × 4 face still has a texel on each side of its centre lines).
pub const MIN_FACE_SIZE: u64 = 4;
/// Default number of levels of a GGX chain.
pub const DEFAULT_MIPS: u64 = 6;

/// A validated layout, with its sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ValidLayout {
    Equirect,
    Cubemap {
        face_size: usize,
    },
    Cross {
        face_size: usize,
    },
    /// A cube map's GGX chain: `mips` levels from `face_size` down.
    Ggx {
        face_size: usize,
        mips: usize,
    },
}

impl ValidLayout {
    /// The face size of a cube layout.
    pub fn face_size(self) -> Option<usize> {
        match self {
            ValidLayout::Equirect => None,
            ValidLayout::Cubemap { face_size }
            | ValidLayout::Cross { face_size }
            | ValidLayout::Ggx { face_size, .. } => Some(face_size),
        }
    }

    /// What the layout adds to a file name (`_cubemap256`), empty for the equirect map.
    pub fn label(self) -> String {
        match self {
            ValidLayout::Equirect => String::new(),
            ValidLayout::Cubemap { face_size } => format!("_cubemap{face_size}"),
            ValidLayout::Cross { face_size } => format!("_cross{face_size}"),
            ValidLayout::Ggx { face_size, mips } => format!("_ggx{face_size}x{mips}"),
        }
    }
}

/// Checks the layout fields of a map request (`format` decides what a cube may be sent as).
pub fn validate_layout(
    layout: Option<Layout>,
    face_size: Option<u64>,
    prefilter: Option<Prefilter>,
    mips: Option<u64>,
    format: Format,
) -> Result<ValidLayout, ValidationError> {
    let layout = match (layout, prefilter) {
        (None, Some(_)) => Layout::Cubemap,
        (None, None) => Layout::Equirect,
        (Some(l), _) => l,
    };
    if layout == Layout::Equirect {
        for (given, name) in [(face_size.is_some(), "face_size"), (mips.is_some(), "mips")] {
            if given {
                return Err(ValidationError::new(
                    name,
                    "is only allowed with layout cubemap or cross",
                ));
            }
        }
    }
    if prefilter.is_some() && layout != Layout::Cubemap {
        return Err(ValidationError::new(
            "prefilter",
            "needs layout cubemap (a prefiltered chain is a cube map's mip levels)",
        ));
    }
    if prefilter.is_none() && mips.is_some() {
        return Err(ValidationError::new(
            "mips",
            "is only allowed with prefilter ggx",
        ));
    }
    if layout == Layout::Equirect {
        return Ok(ValidLayout::Equirect);
    }
    let n = face_size.unwrap_or(DEFAULT_FACE_SIZE);
    if n < MIN_FACE_SIZE {
        return Err(ValidationError::new(
            "face_size",
            format!("must be at least {MIN_FACE_SIZE}, is {n}"),
        ));
    }
    let face_size = usize::try_from(n)
        .map_err(|_| ValidationError::new("face_size", format!("is too large, is {n}")))?;
    if layout == Layout::Cubemap && format != Format::Exr {
        return Err(ValidationError::new(
            "format",
            "a cube map is one multi-part EXR (parts px nx py ny pz nz); use format exr, or layout cross for hdr or png",
        ));
    }
    match (layout, prefilter) {
        (Layout::Cross, _) => Ok(ValidLayout::Cross { face_size }),
        (_, None) => Ok(ValidLayout::Cubemap { face_size }),
        (_, Some(Prefilter::Ggx)) => {
            let most = u64::from(usize::BITS - face_size.leading_zeros());
            let m = mips.unwrap_or(DEFAULT_MIPS.min(most));
            if !(1..=most).contains(&m) {
                return Err(ValidationError::new(
                    "mips",
                    format!(
                        "must be in [1, {most}] for face_size {face_size} (down to 1 × 1), is {m}"
                    ),
                ));
            }
            Ok(ValidLayout::Ggx {
                face_size,
                mips: m as usize,
            })
        }
    }
}

/// A baked image in its layout.
pub enum Baked {
    Map(EnvMap),
    Cube(CubeMap),
    Chain(Vec<CubeMap>),
}

/// Bakes `scene` in `layout` (`width` is the equirect map's).
pub fn bake_layout(lut: &LutSet, scene: &Scene, layout: ValidLayout, width: usize) -> Baked {
    match layout {
        ValidLayout::Equirect => Baked::Map(bake_equirect(lut, scene, width)),
        ValidLayout::Cubemap { face_size } => Baked::Cube(bake_cubemap(lut, scene, face_size)),
        ValidLayout::Cross { face_size } => Baked::Map(bake_cubemap(lut, scene, face_size).cross()),
        ValidLayout::Ggx { face_size, mips } => {
            Baked::Chain(prefilter_ggx(&bake_cubemap(lut, scene, face_size), mips))
        }
    }
}

/// Encodes a baked image: maps in any format, cubes and chains as multi-part EXR (parts
/// `px … nz`, or `px_m0 … nz_m{M−1}` level by level).
pub fn encode_baked(
    baked: &Baked,
    format: Format,
    exposure: f64,
    exr: ExrOptions,
) -> Result<Vec<u8>, String> {
    match baked {
        Baked::Map(m) => encode(m, format, exposure, exr),
        Baked::Cube(c) => encode_exr_parts(&cube_parts(c, ""), exr),
        Baked::Chain(levels) => {
            let parts: Vec<Part> = levels
                .iter()
                .enumerate()
                .flat_map(|(k, c)| cube_parts(c, &format!("_m{k}")))
                .collect();
            encode_exr_parts(&parts, exr)
        }
    }
}
