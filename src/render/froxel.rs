//! A froxel volume for one camera: the light scattered into each view between the camera and
//! a set of depths, and the transmittance over the same segments, on a W × H × D grid — the
//! form real-time engines read aerial perspective from (Hillaire 2020, "aerial perspective
//! LUT"), from the same tables as the sky.

use super::aerial::lanes;
use super::request::{Angles, KnownFields, NoUnknownFields, Scene, SceneRequest};
use super::units::{UnitConverter, Units};
use crate::atmosphere::ValidationError;
use crate::lut::LutSet;
use crate::lut::aerial::{SegmentLight, SegmentScratch};
use crate::lut::column::ColumnScratch;
use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The camera of an aerial volume.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Where the camera looks.
    pub forward: Angles,
    /// Rotation about the forward axis, clockwise as seen by the camera, degrees.
    #[serde(default)]
    pub roll_deg: f64,
    /// Vertical field of view, degrees.
    #[serde(default = "default_fov")]
    pub fov_y_deg: f64,
}

fn default_fov() -> f64 {
    60.0
}

fn default_size() -> [usize; 3] {
    [32, 32, 32]
}

fn default_near() -> f64 {
    10.0
}

fn default_far() -> f64 {
    100_000.0
}

/// `POST /v1/aerial-volume`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AerialVolumeRequest {
    #[serde(flatten)]
    pub scene: SceneRequest,
    pub camera: Camera,
    /// Froxels across, down and in depth.
    #[serde(default = "default_size")]
    pub size: [usize; 3],
    /// Depth of the nearest and farthest slice ends, m.
    #[serde(default = "default_near")]
    pub near_m: f64,
    #[serde(default = "default_far")]
    pub far_m: f64,
    #[serde(default)]
    pub units: Units,
    #[serde(flatten, skip_serializing)]
    pub unknown: NoUnknownFields<AerialVolumeRequest>,
}

impl KnownFields for AerialVolumeRequest {
    const FIELDS: &'static [&'static str] = &[
        "atmosphere",
        "observer",
        "sun",
        "camera",
        "size",
        "near_m",
        "far_m",
        "units",
        "quality",
        "max_orders",
        "tolerance",
    ];
}

/// A validated aerial-volume request.
#[derive(Clone, Debug)]
pub struct ValidAerialVolume {
    pub scene: Scene,
    pub size: [usize; 3],
    /// Unit vectors of the camera: forward, right, up.
    pub frame: [DVec3; 3],
    /// `tan(fov_y / 2)`.
    pub tan_half_fov: f64,
    pub slice_depths_m: Vec<f64>,
    pub camera: Camera,
    pub near_m: f64,
    pub far_m: f64,
}

impl AerialVolumeRequest {
    pub fn validate(&self) -> Result<ValidAerialVolume, ValidationError> {
        let scene = self.scene.validate(self.units, false)?;
        let forward = self.camera.forward.direction("camera.forward")?;
        let c = &self.camera;
        if !(c.fov_y_deg.is_finite() && c.fov_y_deg > 0.0 && c.fov_y_deg < 180.0) {
            return Err(ValidationError::new(
                "camera.fov_y_deg",
                format!("must be in (0, 180), is {}", c.fov_y_deg),
            ));
        }
        if !c.roll_deg.is_finite() {
            return Err(ValidationError::new(
                "camera.roll_deg",
                "must be a finite number",
            ));
        }
        let [w, h, d] = self.size;
        let cells = w.saturating_mul(h).saturating_mul(d);
        if w == 0 || h == 0 || d == 0 || cells > MAX_FROXELS {
            return Err(ValidationError::new(
                "size",
                format!("each side must be ≥ 1 and W·H·D ≤ {MAX_FROXELS}, is {w}×{h}×{d}"),
            ));
        }
        if !(self.near_m.is_finite() && self.near_m > 0.0) {
            return Err(ValidationError::new(
                "near_m",
                "must be a finite number > 0",
            ));
        }
        if !(self.far_m.is_finite() && self.far_m > self.near_m) {
            return Err(ValidationError::new(
                "far_m",
                format!("must be a finite number > near_m ({})", self.near_m),
            ));
        }
        // Camera frame: right from forward and the zenith (east when looking straight up or
        // down), then the roll.
        let world_up = DVec3::Y;
        let mut right = forward.cross(world_up);
        if right.length() < 1e-9 {
            right = DVec3::X;
        }
        let right = right.normalize();
        let up = right.cross(forward).normalize();
        let (sr, cr) = c.roll_deg.to_radians().sin_cos();
        let (right, up) = (right * cr - up * sr, up * cr + right * sr);
        let slice_depths_m = (0..d)
            .map(|k| slice_depth(k, d, self.near_m, self.far_m))
            .collect();
        Ok(ValidAerialVolume {
            scene,
            size: self.size,
            frame: [forward, right, up],
            tan_half_fov: (c.fov_y_deg.to_radians() / 2.0).tan(),
            slice_depths_m,
            camera: *c,
            near_m: self.near_m,
            far_m: self.far_m,
        })
    }
}

/// Most froxels one volume may hold.
pub const MAX_FROXELS: usize = 128 * 128 * 128;

/// Depth of the far end of slice k of d: `near + (far − near) ((k + 1)/d)²`, slices crowded
/// toward the camera, where aerial perspective changes fastest on screen.
pub fn slice_depth(k: usize, d: usize, near: f64, far: f64) -> f64 {
    let u = (k + 1) as f64 / d as f64;
    near + (far - near) * u * u
}

/// The layout of an aerial volume, sent ahead of its samples.
#[derive(Clone, Debug, Serialize)]
pub struct VolumeHeader {
    /// Froxels across (W), down (H) and in depth (D).
    pub size: [usize; 3],
    /// `index = ((k · H + j) · W + i) · C + c`: slice k (depth), row j (0 at the top of the
    /// image), column i (0 at the left), channel c; little-endian f32.
    pub layout: &'static str,
    /// The C channels of each froxel: in-scattered light (per wavelength or r, g, b), then the
    /// transmittance per wavelength.
    pub channels: Vec<String>,
    /// Each froxel holds the segment from the camera to the far end of its slice, m.
    pub slice_depths_m: Vec<f64>,
    pub distribution: &'static str,
    pub units: Units,
    pub camera: Camera,
    pub near_m: f64,
    pub far_m: f64,
    pub wavelengths_nm: Vec<f64>,
}

/// How a volume's froxels are integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Froxels {
    /// Each froxel as its own segment ([`LutSet::segment`]): the answer of `/v1/segments`
    /// for the same depth, to the bit.
    Segments,
    /// Each view once, its depths read as running sums ([`LutSet::column`]).
    Columns,
}

/// The volume: its header and its samples.
pub fn aerial_volume(
    req: &ValidAerialVolume,
    lut: &LutSet,
    method: Froxels,
) -> (VolumeHeader, Vec<f32>) {
    let scene = &req.scene;
    let conv = UnitConverter::new(&scene.atmosphere, scene.units);
    let n = scene.atmosphere.channels();
    let mut channels = super::request::channel_names(&scene.atmosphere, scene.units);
    channels.extend(
        scene
            .atmosphere
            .wavelengths_nm
            .iter()
            .map(|w| format!("transmittance_{w}nm")),
    );
    let c = channels.len();
    let [w, h, d] = req.size;
    let [forward, right, up] = req.frame;
    let aspect = w as f64 / h as f64;
    let t = req.tan_half_fov;
    let ng = lut.groups.len();
    // One task per image row; within it, one view per column and its D segments.
    let rows: Vec<Vec<f32>> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut scratch = SegmentScratch::default();
            let mut column = ColumnScratch::default();
            let mut out = vec![SegmentLight::default(); d * ng];
            let mut row = vec![0f32; d * w * c];
            let mut spectral = Vec::with_capacity(n);
            let y = (1.0 - 2.0 * (j as f64 + 0.5) / h as f64) * t;
            for i in 0..w {
                let x = (2.0 * (i as f64 + 0.5) / w as f64 - 1.0) * t * aspect;
                let view = (forward + right * x + up * y).normalize();
                let (r, rays) = (scene.observer_radius, (view, scene.sun));
                match method {
                    Froxels::Segments => {
                        for (depth, o) in req.slice_depths_m.iter().zip(out.chunks_mut(ng)) {
                            lut.segment(r, rays, *depth, &mut scratch, o);
                        }
                    }
                    Froxels::Columns => {
                        lut.column(r, rays, &req.slice_depths_m, &mut column, &mut out)
                    }
                }
                for (k, o) in out.chunks(ng).enumerate() {
                    let at = (k * w + i) * c;
                    let dst = &mut row[at..at + c];
                    if conv.units() == Units::Radiance {
                        for (d, v) in dst.iter_mut().zip(lanes(o, n, |s| s.inscatter)) {
                            *d = v as f32;
                        }
                    } else {
                        spectral.clear();
                        spectral.extend(lanes(o, n, |s| s.inscatter));
                        for (d, v) in dst.iter_mut().zip(conv.to_srgb(&spectral)) {
                            *d = v as f32;
                        }
                    }
                    let tr = lanes(o, n, |s| s.transmittance);
                    for (d, v) in dst[c - n..].iter_mut().zip(tr) {
                        *d = v as f32;
                    }
                }
            }
            row
        })
        .collect();
    // Rows were made per j; the layout is slice-major.
    let mut data = vec![0f32; w * h * d * c];
    for (j, row) in rows.iter().enumerate() {
        for k in 0..d {
            let src = &row[k * w * c..(k + 1) * w * c];
            let dst = ((k * h + j) * w) * c;
            data[dst..dst + w * c].copy_from_slice(src);
        }
    }
    let header = VolumeHeader {
        size: req.size,
        layout: "index = ((k * H + j) * W + i) * C + c; little-endian f32",
        channels,
        slice_depths_m: req.slice_depths_m.clone(),
        distribution: "quadratic: depth_k = near + (far - near) * ((k + 1) / D)^2",
        units: scene.units,
        camera: req.camera,
        near_m: req.near_m,
        far_m: req.far_m,
        wavelengths_nm: scene.atmosphere.wavelengths_nm.clone(),
    };
    (header, data)
}

/// The body of an aerial-volume answer: the header's length as a little-endian u32, the
/// header as JSON, then the samples.
pub fn encode_volume(header: &VolumeHeader, data: &[f32]) -> Vec<u8> {
    let json = serde_json::to_vec(header).unwrap_or_default();
    let mut out = Vec::with_capacity(4 + json.len() + 4 * data.len());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&json);
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}
