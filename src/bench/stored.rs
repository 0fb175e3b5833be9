//! The bench's reference, computed once and kept in the repository
//! (`benches/reference/bench.json`, made by `skyserve reference --out benches/reference`).
//!
//! The reference is the slow part of a bench run (a quarter of an hour on 2 cores at 2048
//! paths per view), and it changes only when the reference code or the scenes do. So it is
//! computed once, with its options and the code's version written next to the values, and
//! `skyserve bench` scores against it (and says so) for every scene it holds; a scene it does
//! not hold, or `--fresh-reference`, is computed as before.

use super::{
    BenchScene, SceneErrors, SceneReference, reference_for, scene_errors, scenes, view_grid,
};
use crate::atmosphere::{Atmosphere, AtmosphereSpec};
use crate::geometry::horizon_cosine;
use crate::lut::LutSet;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Bumped whenever the reference's physics or sampling changes, so that values made by an
/// older reference are not taken for this one's.
pub const REFERENCE_VERSION: u32 = 1;

/// The file `skyserve reference --out DIR` writes in DIR.
pub const FILE_NAME: &str = "bench.json";

/// Where `skyserve bench` looks for it by default: the repository's copy.
pub fn default_path() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/benches/reference/bench.json")
}

/// One scene's reference luminance per view of [`view_grid`], and its standard error.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StoredScene {
    pub family: String,
    pub altitude_m: f64,
    pub sun_zenith_deg: f64,
    /// Monte Carlo paths per view (orders ≥ 2; order 1 is an adaptive quadrature).
    pub paths: usize,
    /// Whether its paths estimated each next order in the lit part of the next ray
    /// ([`crate::reference::ReferenceOptions::line_estimates`]); files made before that
    /// estimator hold none.
    #[serde(default)]
    pub lit_estimates: bool,
    /// cd·m⁻², per view.
    pub luminance: Vec<f64>,
    pub luminance_std_error: Vec<f64>,
}

/// The whole stored reference.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StoredReference {
    /// [`REFERENCE_VERSION`] of the code that made it.
    pub reference_version: u32,
    /// The crate's version and commit, as `skyserve --version` prints them.
    pub made_by: String,
    /// The command that made it.
    pub command: String,
    /// Seconds it took.
    pub seconds: f64,
    pub seed: u64,
    /// Paths per view by day; twilight scenes (sun ≥ 90°) take `twilight_factor` times more,
    /// with lit-part estimates (each scene records its own).
    pub paths: usize,
    pub twilight_factor: usize,
    /// The views, as unit vectors (y up, the sun at azimuth 90°).
    pub views: Vec<[f64; 3]>,
    pub scenes: Vec<StoredScene>,
}

impl StoredReference {
    /// Reads a stored reference; `Err` says why it cannot be used (missing, unreadable, made
    /// by another reference version or for other views).
    pub fn read(path: &Path) -> Result<StoredReference, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let s: StoredReference =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if s.reference_version != REFERENCE_VERSION {
            return Err(format!(
                "{}: made by reference version {}, this code is version {REFERENCE_VERSION}",
                path.display(),
                s.reference_version
            ));
        }
        let views = view_grid();
        let same_views = s.views.len() == views.len()
            && s.views
                .iter()
                .zip(&views)
                .all(|(a, b)| (0..3).all(|k| (a[k] - b.to_array()[k]).abs() < 1e-12));
        if !same_views {
            return Err(format!("{}: made for another view grid", path.display()));
        }
        Ok(s)
    }

    /// The stored scene matching `scene`, if any.
    pub fn scene(&self, scene: &BenchScene) -> Option<&StoredScene> {
        self.scenes.iter().find(|s| {
            s.family == scene.family
                && s.altitude_m == scene.altitude_m
                && s.sun_zenith_deg == scene.sun_zenith_deg
                && s.luminance.len() == self.views.len()
        })
    }

    /// The bench's form of a stored scene (which views see the ground follows from the
    /// geometry).
    pub(super) fn scene_reference(&self, atm: &Atmosphere, s: &StoredScene) -> SceneReference {
        let r = atm.bottom_radius + s.altitude_m;
        let mu_h = horizon_cosine(r, atm.bottom_radius);
        SceneReference {
            luminance: s.luminance.clone(),
            noise: s.luminance_std_error.clone(),
            ground: self.views.iter().map(|v| v[1] < mu_h).collect(),
        }
    }
}

/// `lut`'s errors on `scene` against the stored reference, as the bench scores them; `None`
/// where the file does not hold the scene. Fast (no Monte Carlo), so tests can bound them.
pub fn score(lut: &LutSet, stored: &StoredReference, scene: &BenchScene) -> Option<SceneErrors> {
    let s = stored.scene(scene)?;
    let sref = stored.scene_reference(&lut.atmosphere, s);
    let views = view_grid();
    Some(scene_errors(lut, scene, &sref, &views))
}

/// Computes the reference for every scene of the bench (`quick`: its quick subset) at
/// `paths` per view, `progress(done, total, what)` after each scene. With `keep`, a stored
/// reference, each scene it holds made as this code would make it (the same paths and
/// estimator) is taken from it as it is and only the others are computed (a new scene added
/// to the bench costs its own reference, not the whole set's again).
pub fn compute(
    quick: bool,
    paths: usize,
    keep: Option<StoredReference>,
    command: String,
    made_by: String,
    mut progress: impl FnMut(usize, usize, &str),
) -> Result<StoredReference, String> {
    let t0 = std::time::Instant::now();
    let all = scenes(quick);
    let views = view_grid();
    let mut out = Vec::with_capacity(all.len());
    let mut atmospheres: Vec<(&str, Atmosphere)> = Vec::new();
    for (i, scene) in all.iter().enumerate() {
        let made_alike = |s: &&StoredScene| {
            s.paths == super::scene_paths(scene, paths)
                && s.lit_estimates == super::twilight_estimates(scene)
        };
        if let Some(kept) = keep
            .as_ref()
            .and_then(|k| k.scene(scene))
            .filter(made_alike)
        {
            out.push(kept.clone());
            progress(i + 1, all.len(), &scene.name());
            continue;
        }
        if !atmospheres.iter().any(|(f, _)| *f == scene.family) {
            let spec = AtmosphereSpec::Preset {
                preset: scene.family.to_string(),
            };
            let atm = Atmosphere::from_spec(&spec).map_err(|e| e.to_string())?;
            atmospheres.push((scene.family, atm));
        }
        let Some((_, atm)) = atmospheres.iter().find(|(f, _)| *f == scene.family) else {
            return Err(format!("no atmosphere {}", scene.family));
        };
        let r = reference_for(atm, scene, &views, paths);
        out.push(StoredScene {
            family: scene.family.to_string(),
            altitude_m: scene.altitude_m,
            sun_zenith_deg: scene.sun_zenith_deg,
            paths: super::scene_paths(scene, paths),
            lit_estimates: super::twilight_estimates(scene),
            luminance: r.luminance,
            luminance_std_error: r.noise,
        });
        progress(i + 1, all.len(), &scene.name());
    }
    let seconds = t0.elapsed().as_secs_f64();
    // What made a grown file: every command in turn, every version that ran one.
    let (made_by, command, seconds) = match keep {
        Some(k) => (
            format!("{}; then {made_by}", k.made_by),
            format!("{}; then {command}", k.command),
            k.seconds + seconds,
        ),
        None => (made_by, command, seconds),
    };
    Ok(StoredReference {
        reference_version: REFERENCE_VERSION,
        made_by,
        command,
        seconds,
        seed: super::REFERENCE_SEED,
        paths,
        twilight_factor: super::TWILIGHT_PATHS,
        views: views.iter().map(|v| v.to_array()).collect(),
        scenes: out,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file made by another reference version, or for another view grid, is refused with a
    /// reason, not scored against.
    #[test]
    fn a_reference_of_another_version_or_grid_is_refused() {
        let made = StoredReference {
            reference_version: REFERENCE_VERSION,
            made_by: "test".into(),
            command: "test".into(),
            seconds: 0.0,
            seed: 1,
            paths: 2,
            twilight_factor: 4,
            views: view_grid().iter().map(|v| v.to_array()).collect(),
            scenes: Vec::new(),
        };
        let path =
            std::env::temp_dir().join(format!("skyserve-stored-{}.json", std::process::id()));
        let write = |s: &StoredReference| {
            std::fs::write(&path, serde_json::to_string(s).expect("json")).expect("write")
        };
        write(&made);
        assert!(StoredReference::read(&path).is_ok());
        write(&StoredReference {
            reference_version: REFERENCE_VERSION + 1,
            ..made.clone()
        });
        let e = StoredReference::read(&path).expect_err("another version");
        assert!(e.contains("reference version"), "{e}");
        let mut other_views = made.clone();
        other_views.views[3][0] += 0.01;
        write(&other_views);
        let e = StoredReference::read(&path).expect_err("another view grid");
        assert!(e.contains("view grid"), "{e}");
        let _ = std::fs::remove_file(&path);
    }

    /// Adding to a stored reference keeps the scenes it holds that were made as this code
    /// makes them, value for value, and computes the bench's others and those made otherwise.
    #[test]
    fn adding_keeps_the_stored_scenes_and_computes_the_others() {
        let views = view_grid();
        let quick = scenes(true);
        let fake = |s: &BenchScene| StoredScene {
            family: s.family.to_string(),
            altitude_m: s.altitude_m,
            sun_zenith_deg: s.sun_zenith_deg,
            paths: super::super::scene_paths(s, 2),
            lit_estimates: super::super::twilight_estimates(s),
            luminance: vec![1.0; views.len()],
            luminance_std_error: vec![0.5; views.len()],
        };
        let keep = StoredReference {
            reference_version: REFERENCE_VERSION,
            made_by: "before".into(),
            command: "first".into(),
            seconds: 1.0,
            seed: 1,
            paths: 2,
            twilight_factor: super::super::TWILIGHT_PATHS,
            views: views.iter().map(|v| v.to_array()).collect(),
            // Every quick scene but the first, a day scene; the second made at other paths.
            scenes: quick[1..]
                .iter()
                .enumerate()
                .map(|(i, s)| StoredScene {
                    paths: if i == 0 { 3 } else { fake(s).paths },
                    ..fake(s)
                })
                .collect(),
        };
        let grown = compute(
            true,
            2,
            Some(keep),
            "second".into(),
            "after".into(),
            |_, _, _| {},
        )
        .expect("grown");
        assert_eq!(grown.scenes.len(), quick.len());
        assert_eq!(grown.command, "first; then second");
        assert_eq!(grown.made_by, "before; then after");
        for (i, scene) in quick.iter().enumerate() {
            let st = grown.scene(scene).expect("every quick scene");
            let kept = st.luminance.iter().all(|&l| l == 1.0);
            assert_eq!(kept, i > 1, "{}", scene.name());
        }
        // The computed one is a reference: finite, non-negative, and light in the sky.
        let new = grown.scene(&quick[0]).expect("first");
        assert!(new.luminance.iter().all(|l| l.is_finite() && *l >= 0.0));
        assert!(new.luminance.iter().any(|&l| l > 0.0));
    }

    /// The repository's stored reference is readable by this code, covers every scene of the
    /// bench, and is as sharp as it says: every stored value finite and non-negative, its
    /// standard error too.
    #[test]
    fn the_stored_reference_covers_the_bench() {
        let s = StoredReference::read(Path::new(default_path())).expect("stored reference");
        for scene in scenes(false) {
            let st = s
                .scene(&scene)
                .unwrap_or_else(|| panic!("{} not stored", scene.name()));
            for (l, e) in st.luminance.iter().zip(&st.luminance_std_error) {
                assert!(l.is_finite() && *l >= 0.0 && e.is_finite() && *e >= 0.0);
            }
        }
    }
}
