//! The command-line commands: thin wrappers that read input, call the library, write output.

use clap::Args;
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

#[derive(Args)]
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
    let req: RadianceRequest = serde_json::from_str(&text).map_err(|e| format!("request: {e}"))?;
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

#[derive(Args)]
pub struct RenderArgs {
    /// A preset name (earth, earth-hazy, rayleigh-only, earth-spectral).
    #[arg(long, default_value = "earth", conflicts_with = "atmosphere")]
    pub preset: String,
    /// A JSON file holding a full atmosphere object.
    #[arg(long)]
    pub atmosphere: Option<PathBuf>,
    #[arg(long, default_value_t = 45.0)]
    pub sun_zenith_deg: f64,
    #[arg(long, default_value_t = 90.0)]
    pub sun_azimuth_deg: f64,
    #[arg(long, default_value_t = 0.0)]
    pub altitude_m: f64,
    /// Width in pixels; the height is width / 2.
    #[arg(long, default_value_t = 1024)]
    pub width: u32,
    #[arg(long, default_value = "balanced", value_parser = parse_quality)]
    pub quality: Quality,
    #[arg(long, default_value = "luminance")]
    pub units: String,
    /// Linear exposure applied before tone mapping (PNG only); default depends on the units.
    #[arg(long)]
    pub exposure: Option<f64>,
    /// Draw the sun's disc.
    #[arg(long)]
    pub sun_disc: bool,
    /// Output file: .exr, .hdr or .png.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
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
    let req = EnvmapRequest {
        atmosphere,
        observer: Observer {
            altitude_m: a.altitude_m,
        },
        sun: Angles {
            zenith_deg: a.sun_zenith_deg,
            azimuth_deg: a.sun_azimuth_deg,
        },
        width: a.width as u64,
        format,
        quality: a.quality,
        units,
        exposure: a.exposure,
        sun_disc: a.sun_disc,
        max_orders: None,
        tolerance: None,
    };
    let valid = req.validate(usize::MAX).map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let lut = LutSet::build_domain(
        Arc::clone(&valid.scene.atmosphere),
        valid.scene.options,
        valid.scene.domain(),
    );
    let t1 = Instant::now();
    let map = bake_equirect(&lut, &valid.scene, valid.width);
    let t2 = Instant::now();
    let bytes = encode(&map, valid.format, valid.exposure)?;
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

#[derive(Args)]
pub struct BenchArgs {
    /// A subset (earth; 0 m and 30 km; four suns) that runs in under two minutes.
    #[arg(long)]
    pub quick: bool,
    /// Write the rows as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the error-against-time plot (SVG).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Write the tables as Markdown.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Monte Carlo paths per reference view (default 1024 quick, 4096 full).
    #[arg(long)]
    pub reference_paths: Option<usize>,
    /// Only these quality levels (comma separated).
    #[arg(long, value_delimiter = ',', value_parser = parse_quality)]
    pub quality: Vec<Quality>,
    /// Only the cold-map targets (scene plan + bake + EXR encode against the full set), no
    /// reference: about half a minute.
    #[arg(long)]
    pub cold_maps_only: bool,
}

pub fn bench(a: BenchArgs) -> Result<(), String> {
    use skyserve::bench;
    let mut opts = bench::BenchOptions::new(a.quick);
    if let Some(p) = a.reference_paths {
        opts.reference_paths = p.max(2);
    }
    if !a.quality.is_empty() {
        opts.qualities = a.quality.clone();
    }
    // A progress bar on a terminal; indicatif draws nothing when stderr is not one.
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} {elapsed} {msg}")
            .map_err(|e| e.to_string())?,
    );
    if a.cold_maps_only {
        opts.qualities.clear();
    }
    let rows = bench::run(&opts, |done, total, what| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(what.to_string());
    });
    bar.set_message("cold maps (issue 6 targets)");
    let (runs, full_runs) = if a.quick { (5, 1) } else { (7, 3) };
    let mut cold = bench::targets::cold_maps("earth", &[0.0, 45.0, 80.0, 96.0], runs, full_runs);
    for preset in ["rayleigh-only", "earth-hazy"] {
        cold.extend(bench::targets::cold_maps(preset, &[45.0], runs, full_runs));
    }
    bar.set_message("thick skies: energy balance");
    let energy =
        bench::energy::markdown(&bench::energy::run(&opts.qualities, opts.reference_paths));
    bar.finish_and_clear();
    let summary = bench::summary_table(&rows);
    let table = bench::markdown_table(&rows);
    let targets = format!("{}\n{energy}", bench::targets::markdown(&cold));
    println!("{summary}\n{table}\n{targets}");
    println!(
        "reference: {} Monte Carlo paths per view (orders ≥ 2) + adaptive quadrature (order 1); \
         its noise is the last column",
        opts.reference_paths
    );
    if let Some(p) = &a.json {
        let text = serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?;
        std::fs::write(p, text).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    if let Some(p) = &a.svg {
        std::fs::write(p, bench::plot::error_vs_time_svg(&rows))
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    if let Some(p) = &a.markdown {
        std::fs::write(p, format!("{summary}\n{table}\n{targets}"))
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}
