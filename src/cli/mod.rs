//! The command-line commands: thin wrappers that read input, call the library, write output.
//! Every flag is parsed here; the library sees configurations, never flags.

use clap::Args;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use skyserve::atmosphere::{AtmosphereParams, AtmosphereSpec};
use skyserve::bake::bake_equirect;
use skyserve::bake::encode::{Format, encode};
use skyserve::bake::request::EnvmapRequest;
use skyserve::lut::{LutSet, Quality};
use skyserve::render::request::{Angles, Observer};
use skyserve::render::request::{RadianceRequest, answer};
use skyserve::render::units::Units;
use std::io::Read;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// An example body, shown by `skyserve radiance --help`.
const RADIANCE_EXAMPLE: &str = r#"Example (the same body as POST /v1/radiance; see openapi.yaml for every field):

  echo '{"atmosphere": {"preset": "earth"}, "observer": {"altitude_m": 0},
         "sun": {"zenith_deg": 30, "azimuth_deg": 90},
         "views": [{"zenith_deg": 0}, {"zenith_deg": 85, "azimuth_deg": 90}],
         "units": "luminance", "quality": "draft"}' | skyserve radiance

Fields: atmosphere ({"preset": NAME} or a full object), observer.altitude_m, sun, views
(zenith_deg in [0, 180], azimuth_deg clockwise from north), units (radiance | luminance),
quality (draft | balanced | high), max_orders (1..=256), tolerance (0..1),
include_sun_disc. Radiance is W·m⁻²·sr⁻¹·nm⁻¹ per wavelength; luminance is linear sRGB
with Y in cd/m²."#;

#[derive(Args)]
#[command(after_long_help = RADIANCE_EXAMPLE, after_help = RADIANCE_EXAMPLE)]
pub struct RadianceArgs {
    /// Request file (JSON); `-` or absent reads stdin.
    pub request: Option<PathBuf>,
}

pub fn radiance(a: RadianceArgs) -> Result<(), String> {
    let text = match a.request.as_deref() {
        Some(p) if p.as_os_str() != "-" => {
            std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?
        }
        _ => {
            let mut s = String::new();
            std::io::stdin()
                .read_to_string(&mut s)
                .map_err(|e| format!("stdin: {e}"))?;
            s
        }
    };
    // Read as the server reads a body, so the command and `POST /v1/radiance` take the same JSON.
    let req: RadianceRequest = skyserve::server::extract::parse_json(text.as_bytes())
        .map_err(|e| format!("request: {}", e.detail()))?;
    let valid = req.validate().map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let lut = LutSet::build_domain(
        Arc::clone(&valid.scene.atmosphere),
        valid.scene.options,
        valid.domain(),
    );
    let precompute = t0.elapsed().as_secs_f64() * 1e3;
    let ans = answer(&valid, &lut, precompute);
    let out = serde_json::to_string_pretty(&ans).map_err(|e| e.to_string())?;
    println!("{out}");
    Ok(())
}

/// `skyserve render`: the options of `GET /v1/envmap`, with the same defaults.
#[derive(Args)]
pub struct RenderArgs {
    /// A preset name: earth, earth-hazy, rayleigh-only, earth-spectral, earth-rgb.
    #[arg(long, default_value = "earth", conflicts_with = "atmosphere")]
    pub preset: String,
    /// A JSON file holding a full atmosphere object (instead of --preset).
    #[arg(long)]
    pub atmosphere: Option<PathBuf>,
    /// Sun zenith angle, degrees in [0, 180] (0: overhead, 90: on the horizon, > 90: below
    /// it). Required, as in GET /v1/envmap.
    #[arg(long)]
    pub sun_zenith_deg: f64,
    /// Sun azimuth, degrees clockwise from north.
    #[arg(long, default_value_t = 0.0)]
    pub sun_azimuth_deg: f64,
    /// Observer height above the ground, m: 0 up to 100 top-of-atmosphere radii (space).
    #[arg(long, default_value_t = 0.0)]
    pub altitude_m: f64,
    /// Width in pixels: even, at least 8; the height is width / 2.
    #[arg(long, default_value_t = 1024)]
    pub width: u32,
    /// Table sizes and sample counts (docs/accuracy.md gives error and time of each).
    #[arg(long, default_value = "balanced", value_parser = quality_parser())]
    pub quality: Quality,
    /// radiance: W·m⁻²·sr⁻¹·nm⁻¹ at the atmosphere's 3 wavelengths as R, G, B; luminance:
    /// linear sRGB with Y in cd/m².
    #[arg(long, default_value = "luminance", value_parser = PossibleValuesParser::new(["radiance", "luminance"]))]
    pub units: String,
    /// Linear exposure applied before tone mapping (PNG only) [default: 1e-4 for luminance,
    /// 5 for radiance].
    #[arg(long)]
    pub exposure: Option<f64>,
    /// Draw the sun's disc.
    #[arg(long)]
    pub sun_disc: bool,
    /// Cap on scattering orders, 1..=256 (1: single scattering) [default: converge to the
    /// tolerance].
    #[arg(long)]
    pub max_orders: Option<u32>,
    /// Relative tolerance of the order loop, in (0, 1) [default: 1e-3].
    #[arg(long)]
    pub tolerance: Option<f64>,
    /// Output file: .exr, .hdr or .png (the extension picks the format).
    #[arg(short = 'o', long)]
    pub output: PathBuf,
}

/// `--quality`: one of the names, listed in `--help`.
fn quality_parser() -> impl TypedValueParser<Value = Quality> {
    PossibleValuesParser::new(Quality::ALL.map(Quality::name)).try_map(|s| parse_quality(&s))
}

fn parse_quality(s: &str) -> Result<Quality, String> {
    Quality::parse(s).ok_or_else(|| format!("unknown quality \"{s}\" (draft, balanced, high)"))
}

pub fn render(a: RenderArgs) -> Result<(), String> {
    let format = Format::from_path(&a.output).ok_or_else(|| {
        format!(
            "{}: the extension must be .exr, .hdr or .png",
            a.output.display()
        )
    })?;
    let atmosphere = match &a.atmosphere {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
            let params: AtmosphereParams =
                serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
            AtmosphereSpec::Full(Box::new(params))
        }
        None => AtmosphereSpec::Preset {
            preset: a.preset.clone(),
        },
    };
    let units = Units::parse(&a.units)
        .ok_or_else(|| format!("unknown units \"{}\" (radiance, luminance)", a.units))?;
    let sun = Angles {
        zenith_deg: a.sun_zenith_deg,
        azimuth_deg: a.sun_azimuth_deg,
    };
    let mut req = EnvmapRequest::new(atmosphere, sun);
    req.scene.medium.observer = Observer {
        altitude_m: a.altitude_m,
    };
    req.scene.medium.quality = a.quality;
    req.scene.max_orders = a.max_orders;
    req.scene.tolerance = a.tolerance;
    req.width = u64::from(a.width);
    req.format = format;
    req.units = units;
    req.exposure = a.exposure;
    req.sun_disc = a.sun_disc;
    let valid = req.validate().map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let lut = LutSet::build_domain(
        Arc::clone(&valid.scene.atmosphere),
        valid.scene.options,
        valid.scene.domain(),
    );
    let t1 = Instant::now();
    let map = bake_equirect(&lut, &valid.scene, valid.width);
    let t2 = Instant::now();
    let bytes = encode(&map, valid.format, valid.exposure, valid.exr)?;
    std::fs::write(&a.output, &bytes).map_err(|e| format!("{}: {e}", a.output.display()))?;
    eprintln!(
        "{}: {}×{} {}, precompute {:.0} ms ({} orders), bake {:.1} ms, encode {:.1} ms, {} bytes",
        a.output.display(),
        map.width,
        map.height,
        format.name(),
        (t1 - t0).as_secs_f64() * 1e3,
        lut.orders.orders_computed,
        (t2 - t1).as_secs_f64() * 1e3,
        t2.elapsed().as_secs_f64() * 1e3,
        bytes.len()
    );
    Ok(())
}

mod bench;
mod serve;

pub use bench::{BenchArgs, bench};
use bench::{progress_bar, show};
pub use serve::{ServeArgs, serve};

/// Command-line options of `skyserve reference`.
#[derive(Args)]
pub struct ReferenceArgs {
    /// Folder to write `bench.json` into (the repository keeps it in `benches/reference`).
    #[arg(long)]
    pub out: PathBuf,
    /// Only the bench's quick scenes.
    #[arg(long)]
    pub quick: bool,
    /// Monte Carlo paths per view by day (twilight scenes take four times as many).
    #[arg(long, default_value_t = 2048)]
    pub paths: usize,
    /// Keep the scenes already stored in DIR and compute only the bench's others (at the
    /// same `--paths` as the stored ones).
    #[arg(long)]
    pub add: bool,
}

/// `skyserve reference`: the bench's reference for every scene, computed once and written
/// with its options and the code's version, for `skyserve bench` to score against.
pub fn reference(a: ReferenceArgs, made_by: &str) -> Result<(), String> {
    use skyserve::bench::stored;
    let command = format!(
        "skyserve reference --out {}{} --paths {}{}",
        a.out.display(),
        if a.quick { " --quick" } else { "" },
        a.paths,
        if a.add { " --add" } else { "" }
    );
    let path = a.out.join(stored::FILE_NAME);
    let keep = if a.add {
        Some(stored::StoredReference::read(&path)?)
    } else {
        None
    };
    let bar = progress_bar()?;
    let s = stored::compute(
        a.quick,
        a.paths.max(2),
        keep,
        command,
        made_by.to_string(),
        |done, total, what| show(&bar, done, total, what),
    )?;
    bar.finish_and_clear();
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let text = serde_json::to_string_pretty(&s).map_err(|e| e.to_string())?;
    std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "{}: {} scenes, {} views each, in {:.0} s",
        path.display(),
        s.scenes.len(),
        s.views.len(),
        s.seconds
    );
    Ok(())
}
