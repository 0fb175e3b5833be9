//! Spectral data embedded in the crate and the conversion of spectral radiance to colour.
//!
//! Tables (copied from the project's shared data; never read from disk at run time):
//! - CIE 1931 2° colour matching functions, 5 nm steps, 360–830 nm;
//! - ASTM G-173 extraterrestrial solar spectral irradiance, 10 nm bins;
//! - ozone absorption cross sections at 233 K (IUP Bremen), 10 nm bins.

use std::sync::OnceLock;

/// Luminous efficacy of the CIE photopic curve, lm/W.
pub const MAX_LUMINOUS_EFFICACY: f64 = 683.0;

/// Shortest and longest wavelength the model accepts, nm.
pub const MIN_WAVELENGTH_NM: f64 = 360.0;
pub const MAX_WAVELENGTH_NM: f64 = 830.0;

/// XYZ → linear sRGB (Rec. 709 primaries, D65), IEC 61966-2-1.
pub const XYZ_TO_SRGB: [[f64; 3]; 3] = [
    [3.2406, -1.5372, -0.4986],
    [-0.9689, 1.8758, 0.0415],
    [0.0557, -0.2040, 1.0570],
];

/// Total ozone column of the `earth` preset: 300 Dobson units, molecules·m⁻².
pub const OZONE_COLUMN_PER_M2: f64 = 300.0 * 2.687e20;

const CMF_CSV: &str = include_str!("../data/cie1931_2deg_cmf.csv");
const SOLAR_CSV: &str = include_str!("../data/solar_irradiance_astm_g173.csv");
const OZONE_CSV: &str = include_str!("../data/ozone_cross_section.csv");

/// A sampled function of wavelength with linear interpolation and clamped ends.
struct Sampled {
    wavelengths: Vec<f64>,
    values: Vec<Vec<f64>>, // one column per value
}

impl Sampled {
    /// Parses `wavelength,value[,value...]` rows; `#` comments and the header are skipped.
    /// The files are part of the crate, so a malformed row is a build defect: the unit tests
    /// below parse every table.
    fn parse(csv: &str) -> Sampled {
        let mut wavelengths = Vec::new();
        let mut values: Vec<Vec<f64>> = Vec::new();
        for line in csv.lines() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') || line.starts_with("wavelength") {
                continue;
            }
            let cols: Vec<f64> = line
                .split(',')
                .filter_map(|c| c.trim().parse::<f64>().ok())
                .collect();
            if cols.len() < 2 {
                continue;
            }
            if values.is_empty() {
                values = vec![Vec::new(); cols.len() - 1];
            }
            wavelengths.push(cols[0]);
            for (v, c) in values.iter_mut().zip(&cols[1..]) {
                v.push(*c);
            }
        }
        Sampled {
            wavelengths,
            values,
        }
    }

    fn at(&self, column: usize, lambda: f64) -> f64 {
        let w = &self.wavelengths;
        let v = &self.values[column];
        if lambda <= w[0] {
            return v[0];
        }
        if lambda >= w[w.len() - 1] {
            return v[v.len() - 1];
        }
        let i = w.partition_point(|&x| x <= lambda) - 1;
        let t = (lambda - w[i]) / (w[i + 1] - w[i]);
        v[i] + t * (v[i + 1] - v[i])
    }
}

fn cmf_table() -> &'static Sampled {
    static T: OnceLock<Sampled> = OnceLock::new();
    T.get_or_init(|| Sampled::parse(CMF_CSV))
}

fn solar_table() -> &'static Sampled {
    static T: OnceLock<Sampled> = OnceLock::new();
    T.get_or_init(|| Sampled::parse(SOLAR_CSV))
}

fn ozone_table() -> &'static Sampled {
    static T: OnceLock<Sampled> = OnceLock::new();
    T.get_or_init(|| Sampled::parse(OZONE_CSV))
}

/// ASTM G-173 extraterrestrial solar spectral irradiance at `lambda_nm`, W·m⁻²·nm⁻¹.
pub fn solar_irradiance_astm(lambda_nm: f64) -> f64 {
    solar_table().at(0, lambda_nm)
}

/// Ozone absorption cross section at `lambda_nm`, m².
pub fn ozone_cross_section(lambda_nm: f64) -> f64 {
    ozone_table().at(0, lambda_nm)
}

/// CIE 1931 2° colour matching functions (x̄, ȳ, z̄) at `lambda_nm`.
pub fn cmf(lambda_nm: f64) -> [f64; 3] {
    let t = cmf_table();
    [t.at(0, lambda_nm), t.at(1, lambda_nm), t.at(2, lambda_nm)]
}

/// Rayleigh scattering of the `earth` preset: `βs(λ) = 1.24062e-6 · λ[µm]⁻⁴` m⁻¹.
pub fn rayleigh_scattering_earth(lambda_nm: f64) -> f64 {
    1.24062e-6 * (lambda_nm * 1e-3).powi(-4)
}

/// Per-channel weights that turn spectral radiance samples into linear sRGB with Y in cd/m².
///
/// The spectrum between the sample wavelengths is taken as piecewise linear (constant beyond
/// the first and last sample), so `rgb = Σ_i weight_i · L_i` with
/// `weight_i = 683 · M · ∫ h_i(λ) · (x̄, ȳ, z̄)(λ) dλ`, `h_i` the hat function of sample i and
/// `M` the XYZ→sRGB matrix. With ≥ 15 samples this is the spectral integral; with the three RGB
/// wavelengths it is the usual approximation (Bruneton 2017, "spectral to luminance").
pub fn srgb_luminance_weights(wavelengths_nm: &[f64]) -> Vec<[f64; 3]> {
    // A pure function of the wavelengths, asked for by every luminance request (the load
    // test's radiance request spent a sixth of its time here): each thread keeps the last few.
    /// (wavelengths, their weights), oldest first.
    type Recent = Vec<(Vec<f64>, Vec<[f64; 3]>)>;
    thread_local! {
        static RECENT: std::cell::RefCell<Recent> = const { std::cell::RefCell::new(Vec::new()) };
    }
    const KEPT: usize = 4;
    if let Some(w) = RECENT.with_borrow(|r| {
        r.iter()
            .find(|(k, _)| k.as_slice() == wavelengths_nm)
            .map(|(_, w)| w.clone())
    }) {
        return w;
    }
    let weights = luminance_weights_of(wavelengths_nm);
    RECENT.with_borrow_mut(|r| {
        if r.len() == KEPT {
            r.remove(0);
        }
        r.push((wavelengths_nm.to_vec(), weights.clone()));
    });
    weights
}

/// [`srgb_luminance_weights`], computed.
fn luminance_weights_of(wavelengths_nm: &[f64]) -> Vec<[f64; 3]> {
    xyz_weights_for(wavelengths_nm)
        .iter()
        .map(xyz_to_srgb)
        .collect()
}

/// Per-channel weights that turn spectral radiance samples into CIE XYZ (unitless CMF
/// integral, nm): `XYZ = Σ_i weight_i · L_i` with `weight_i = ∫ h_i(λ) · (x̄, ȳ, z̄)(λ) dλ`, the
/// spectrum taken as piecewise linear between the samples (constant beyond the ends).
pub fn xyz_weights(wavelengths_nm: &[f64]) -> Vec<[f64; 3]> {
    let n = wavelengths_nm.len();
    // The hats are built over the wavelengths in increasing order, then mapped back.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| wavelengths_nm[a].total_cmp(&wavelengths_nm[b]));
    let sorted: Vec<f64> = order.iter().map(|&i| wavelengths_nm[i]).collect();
    let mut xyz = vec![[0.0f64; 3]; n];
    let step = 1.0; // nm; the CMF table is 5 nm, interpolated linearly.
    let mut lambda = MIN_WAVELENGTH_NM + 0.5 * step;
    while lambda < MAX_WAVELENGTH_NM {
        let c = cmf(lambda);
        for (i, h) in hat_weights(&sorted, lambda) {
            for k in 0..3 {
                xyz[order[i]][k] += h * c[k] * step;
            }
        }
        lambda += step;
    }
    xyz
}

/// The three RGB wavelengths of the Earth presets (`earth-rgb` has them alone; the others put
/// them first), and the channels a `radiance` image shows as red, green and blue.
pub const RGB_NM: [f64; 3] = [680.0, 550.0, 440.0];

/// The spectral sampling of the Earth presets: eight wavelengths (two channel groups), the
/// three RGB wavelengths first so that radiance answers keep their first three channels.
pub const SKY_SAMPLING_NM: [f64; 8] = [680.0, 550.0, 440.0, 400.0, 470.0, 520.0, 600.0, 640.0];

/// The quadrature `XYZ ≈ Σ_i w_i L(λ_i)` for [`SKY_SAMPLING_NM`], fitted to the presets' own
/// skies against the 48-wavelength truth (every view of every family from the ground and from
/// 30 km, sun 0°–102°, at `draft` and `balanced`): `skyserve bench --colour-fit 8`, which also
/// chose the five wavelengths after the RGB three. Its worst training view is 0.21 of the
/// targets (Δxy 0.003, ΔY 1 %); the hat weights of the same wavelengths are 9.8 times the
/// targets (docs/accuracy.md, colour).
pub const SKY_SAMPLING_XYZ: [[f64; 3]; 8] = [
    [
        1.4695490882400446e0,
        7.4856576737121e-1,
        1.8051740899419114e-1,
    ],
    [
        2.591635999838398e1,
        4.17728300762634e1,
        -7.784456690924871e-1,
    ],
    [1.04573282569658e1, 7.56709951166181e-1, 4.963477592440448e1],
    [
        1.1984885562265615e0,
        -9.765717519329996e-3,
        6.268139725764584e0,
    ],
    [
        5.305726205672454e0,
        4.580654482095507e0,
        4.2153048581345125e1,
    ],
    [
        2.758770585536434e-1,
        2.2073320208074684e1,
        7.198000330607816e0,
    ],
    [
        4.081274778881013e1,
        2.9671799860903537e1,
        5.42888757973536e-1,
    ],
    [
        2.112189607293959e1,
        7.161886393209175e0,
        -5.330669840786644e-1,
    ],
];

/// How a sampling's spectrum becomes colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpectralRule {
    /// [`SKY_SAMPLING_XYZ`]: a quadrature fitted to sky spectra.
    SkyFitted,
    /// The spectrum piecewise linear between the samples ([`xyz_weights`]).
    Hat,
}

impl SpectralRule {
    pub fn of(wavelengths_nm: &[f64]) -> SpectralRule {
        if wavelengths_nm == SKY_SAMPLING_NM {
            SpectralRule::SkyFitted
        } else {
            SpectralRule::Hat
        }
    }

    /// What the plan says about it.
    pub fn describe(self, wavelengths: usize) -> String {
        match self {
            SpectralRule::SkyFitted => {
                format!("{wavelengths} wavelengths, sky-fitted quadrature to CIE XYZ")
            }
            SpectralRule::Hat => {
                format!("{wavelengths} wavelengths, piecewise-linear spectrum to CIE XYZ")
            }
        }
    }
}

/// The XYZ weights the service uses for a sampling: the fitted quadrature for the Earth
/// presets' sampling, the hat-function quadrature of [`xyz_weights`] for any other.
pub fn xyz_weights_for(wavelengths_nm: &[f64]) -> Vec<[f64; 3]> {
    match SpectralRule::of(wavelengths_nm) {
        SpectralRule::SkyFitted => SKY_SAMPLING_XYZ.to_vec(),
        SpectralRule::Hat => xyz_weights(wavelengths_nm),
    }
}

/// `683 · M · xyz`: CMF-integral XYZ to linear sRGB with Y in cd/m².
pub fn xyz_to_srgb(xyz: &[f64; 3]) -> [f64; 3] {
    let mut rgb = [0.0; 3];
    for (r, row) in rgb.iter_mut().zip(XYZ_TO_SRGB.iter()) {
        *r = MAX_LUMINOUS_EFFICACY * (row[0] * xyz[0] + row[1] * xyz[1] + row[2] * xyz[2]);
    }
    rgb
}

/// CIE 1931 chromaticity `(x, y) = (X, Y) / (X + Y + Z)`.
pub fn chromaticity(xyz: &[f64; 3]) -> [f64; 2] {
    let s = xyz[0] + xyz[1] + xyz[2];
    [xyz[0] / s, xyz[1] / s]
}

/// The dense spectral sampling the colour of every other sampling is measured against: every
/// 10 nm from 360 to 830 nm (48 wavelengths, twelve channel groups).
pub fn dense_wavelengths_nm() -> Vec<f64> {
    (0..48)
        .map(|i| MIN_WAVELENGTH_NM + 10.0 * i as f64)
        .collect()
}

/// The (index, weight) pairs of the hat functions that are non-zero at `lambda`.
fn hat_weights(w: &[f64], lambda: f64) -> Vec<(usize, f64)> {
    let n = w.len();
    if n == 1 || lambda <= w[0] {
        return vec![(0, 1.0)];
    }
    if lambda >= w[n - 1] {
        return vec![(n - 1, 1.0)];
    }
    let i = w.partition_point(|&x| x <= lambda) - 1;
    let t = (lambda - w[i]) / (w[i + 1] - w[i]);
    vec![(i, 1.0 - t), (i + 1, t)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_parse_with_the_values_design_quotes() {
        assert_eq!(cmf_table().wavelengths.len(), 95);
        assert!((solar_irradiance_astm(550.0) - 1.8504).abs() < 1e-4);
        assert!((solar_irradiance_astm(680.0) - 1.474).abs() < 1e-3);
        assert!((solar_irradiance_astm(440.0) - 1.91198).abs() < 1e-4);
        let ozone_550 = OZONE_COLUMN_PER_M2 / 15000.0 * ozone_cross_section(550.0);
        assert!((ozone_550 - 1.881e-6).abs() < 0.01e-6, "{ozone_550}");
        assert!((rayleigh_scattering_earth(550.0) - 13.558e-6).abs() < 0.01e-6);
    }

    #[test]
    fn flat_spectrum_has_the_photopic_luminance() {
        // A flat spectral radiance of 1 W·m⁻²·sr⁻¹·nm⁻¹ has Y = 683 · ∫ȳ dλ ≈ 683 · 106.86.
        let w: Vec<f64> = (0..16).map(|i| 390.0 + 25.0 * i as f64).collect();
        let weights = srgb_luminance_weights(&w);
        let rgb: [f64; 3] = [0, 1, 2].map(|k| weights.iter().map(|x| x[k]).sum());
        let y = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
        assert!((y / (683.0 * 106.86) - 1.0).abs() < 0.01, "Y = {y}");
        // Equal-energy white (illuminant E) in linear sRGB is (1.27, 1, 0.96) relative to G
        // (from ∫x̄ = ∫ȳ = ∫z̄ and the matrix); 16 samples and hat functions land within 3 %.
        assert!((rgb[0] / rgb[1] / 1.2705 - 1.0).abs() < 0.03, "{rgb:?}");
        assert!((rgb[2] / rgb[1] / 0.9586 - 1.0).abs() < 0.03, "{rgb:?}");
    }

    /// `(Δxy, ΔY relative)` of `f` sampled by a rule against its dense integral.
    fn colour_error(f: impl Fn(f64) -> f64, rule: &[f64]) -> (f64, f64) {
        let xyz = |w: &[f64]| {
            let weights = xyz_weights_for(w);
            let mut t = [0.0; 3];
            for (wi, l) in weights.iter().zip(w) {
                for k in 0..3 {
                    t[k] += wi[k] * f(*l);
                }
            }
            t
        };
        let (a, t) = (xyz(rule), xyz(&dense_wavelengths_nm()));
        let (ca, ct) = (chromaticity(&a), chromaticity(&t));
        ((ca[0] - ct[0]).hypot(ca[1] - ct[1]), a[1] / t[1] - 1.0)
    }

    #[test]
    fn the_sky_quadrature_integrates_spectra_it_was_not_fitted_to() {
        // The sun above the air, and its light after a long path through Rayleigh air
        // (τ = 0.5 at 550 nm, the λ⁻⁴ law), are not sky spectra; the rule still gives their
        // colour within the sky targets. A flat spectrum, far from anything the sky sends,
        // keeps its luminance to 3 %.
        let sun = |l: f64| solar_irradiance_astm(l);
        let (dxy, dy) = colour_error(sun, &SKY_SAMPLING_NM);
        assert!(dxy < 0.003 && dy.abs() < 0.01, "sun: {dxy} {dy}");
        let reddened = |l: f64| sun(l) * (-0.5 * (550.0 / l).powi(4)).exp();
        let (dxy, dy) = colour_error(reddened, &SKY_SAMPLING_NM);
        assert!(dxy < 0.003 && dy.abs() < 0.01, "reddened sun: {dxy} {dy}");
        let (_, dy) = colour_error(|_| 1.0, &SKY_SAMPLING_NM);
        assert!(dy.abs() < 0.03, "flat: {dy}");
    }

    #[test]
    fn only_the_sky_sampling_takes_the_fitted_rule() {
        assert_eq!(SpectralRule::of(&SKY_SAMPLING_NM), SpectralRule::SkyFitted);
        assert_eq!(SpectralRule::of(&[680.0, 550.0, 440.0]), SpectralRule::Hat);
        let mut reordered = SKY_SAMPLING_NM;
        reordered.swap(0, 1);
        assert_eq!(SpectralRule::of(&reordered), SpectralRule::Hat);
        assert_eq!(
            xyz_weights_for(&[680.0, 550.0, 440.0]),
            xyz_weights(&[680.0, 550.0, 440.0])
        );
    }
}
