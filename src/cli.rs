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
use skyserve::server::{self, Config};
use std::io::Read;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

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
    /// Monte Carlo paths per reference view of a fresh reference (default 1024 quick, 2048
    /// full; twilight scenes four times as many).
    #[arg(long)]
    pub reference_paths: Option<usize>,
    /// Score against this stored reference where it holds the scene (default: the
    /// repository's `benches/reference/bench.json`, made by `skyserve reference`).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Compute every scene's reference afresh instead of reading the stored one.
    #[arg(long)]
    pub fresh_reference: bool,
    /// Only these quality levels (comma separated).
    #[arg(long, value_delimiter = ',', value_parser = quality_parser())]
    pub quality: Vec<Quality>,
    /// Only the cold-map targets (scene plan + bake + EXR encode against the full set), no
    /// reference: about a minute (earth at four suns; earth-rgb, rayleigh-only and earth-hazy
    /// at 45°).
    #[arg(long)]
    pub cold_maps_only: bool,
    /// Only the medium for ray tracers: segments per second, the froxel volume's time, and
    /// the segments' in-scatter against the reference (a few minutes).
    #[arg(long)]
    pub aerial_only: bool,
    /// Only colour: every preset's chromaticity and luminance against the dense spectral
    /// truth (48 wavelengths), sun 0°–102°, from the ground and from 30 km.
    #[arg(long)]
    pub colour_only: bool,
    /// Choose a spectral sampling of this many wavelengths for the Earth presets: fit the
    /// wavelengths and their XYZ weights to the dense spectra and print them.
    #[arg(long)]
    pub colour_fit: Option<usize>,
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
    let stored_note = if a.fresh_reference || a.cold_maps_only {
        None
    } else {
        let path = a
            .reference
            .clone()
            .unwrap_or_else(|| PathBuf::from(bench::stored::default_path()));
        match bench::stored::StoredReference::read(&path) {
            Ok(s) => {
                let note = format!(
                    "reference: stored in {} ({} paths per view by day, {}× in twilight; made \
                     by {} with `{}`, {:.0} s); scenes it does not hold are computed afresh",
                    path.display(),
                    s.paths,
                    s.twilight_factor,
                    s.made_by,
                    s.command,
                    s.seconds
                );
                opts.stored = Some(s);
                Some(note)
            }
            // An explicitly named file must be there; the default one may be missing.
            Err(e) if a.reference.is_some() => return Err(e),
            Err(e) => {
                eprintln!("skyserve: no stored reference ({e}); computing it afresh");
                None
            }
        }
    };
    let bar = progress_bar()?;
    if a.aerial_only {
        let (runs, paths) = if a.quick { (3, 512) } else { (7, 2048) };
        let paths = a.reference_paths.unwrap_or(paths);
        let rows: Vec<_> = ["earth", "earth-hazy"]
            .into_iter()
            .filter_map(|p| bench::aerial::measure(p, runs, paths))
            .collect();
        println!("{}", bench::aerial::markdown(&rows));
        println!(
            "reference: {paths} Monte Carlo paths per segment (orders ≥ 2) + quadrature (order 1)"
        );
        return Ok(());
    }
    if let Some(count) = a.colour_fit {
        // The rule must hold for every quality's spectra, not only the one it was fitted on:
        // `draft`'s coarser sun axis shapes the twilight spectrum differently.
        let qualities = if a.quality.is_empty() {
            vec![Quality::Draft, Quality::Balanced]
        } else {
            a.quality.clone()
        };
        let report = bench::colour_fit::report(count.clamp(3, 16), a.quick, &qualities)?;
        println!("{report}");
        return Ok(());
    }
    if a.colour_only {
        println!("{}", bench::colour::report(a.quick));
        return Ok(());
    }
    if a.cold_maps_only {
        opts.qualities.clear();
    }
    let rows = bench::run(&opts, |done, total, what| show(&bar, done, total, what));
    bar.set_message("cold maps (the cold-map targets)");
    let (runs, full_runs) = if a.quick { (5, 1) } else { (7, 3) };
    let mut cold = bench::targets::cold_maps("earth", &[0.0, 45.0, 80.0, 96.0], runs, full_runs);
    // `earth-rgb` is `earth` at three wavelengths: the cost of the eight-wavelength default.
    for preset in ["earth-rgb", "rayleigh-only", "earth-hazy"] {
        cold.extend(bench::targets::cold_maps(preset, &[45.0], runs, full_runs));
    }
    bar.set_message("thick skies: energy balance");
    // `--quick` keeps its few minutes: the thick skies' `balanced` and `high` sets take
    // seconds to minutes each, so a quick run measures them at `draft` only.
    let energy_qualities: Vec<Quality> = if a.quick {
        opts.qualities
            .iter()
            .copied()
            .filter(|q| *q == Quality::Draft)
            .collect()
    } else {
        opts.qualities.clone()
    };
    let energy =
        bench::energy::markdown(&bench::energy::run(&energy_qualities, opts.reference_paths));
    bar.finish_and_clear();
    let summary = bench::summary_table(&rows);
    let table = bench::markdown_table(&rows);
    let targets = format!("{}\n{energy}", bench::targets::markdown(&cold));
    println!("{summary}\n{table}\n{targets}");
    if !a.cold_maps_only {
        bar.set_message("the medium for ray tracers");
        let (runs, paths) = if a.quick { (3, 512) } else { (7, 2048) };
        let aerial: Vec<_> = ["earth", "earth-hazy"]
            .into_iter()
            .filter_map(|p| bench::aerial::measure(p, runs, paths))
            .collect();
        println!("{}", bench::aerial::markdown(&aerial));
    }
    match &stored_note {
        Some(note) => println!("{note}; its noise is the last column"),
        None => println!(
            "reference: computed afresh, {} Monte Carlo paths per view (orders ≥ 2) + adaptive \
             quadrature (order 1); its noise is the last column",
            opts.reference_paths
        ),
    }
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

/// A progress bar on a terminal; indicatif draws nothing when stderr is not one.
fn progress_bar() -> Result<indicatif::ProgressBar, String> {
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} {elapsed} {msg}")
            .map_err(|e| e.to_string())?,
    );
    Ok(bar)
}

/// Shows `done` of `total` steps, the last one `what`.
fn show(bar: &indicatif::ProgressBar, done: usize, total: usize, what: &str) {
    bar.set_length(total as u64);
    bar.set_position(done as u64);
    bar.set_message(what.to_string());
}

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
}

/// `skyserve reference`: the bench's reference for every scene, computed once and written
/// with its options and the code's version, for `skyserve bench` to score against.
pub fn reference(a: ReferenceArgs, made_by: &str) -> Result<(), String> {
    use skyserve::bench::stored;
    let command = format!(
        "skyserve reference --out {}{} --paths {}",
        a.out.display(),
        if a.quick { " --quick" } else { "" },
        a.paths
    );
    let bar = progress_bar()?;
    let s = stored::compute(
        a.quick,
        a.paths.max(2),
        command,
        made_by.to_string(),
        |done, total, what| show(&bar, done, total, what),
    )?;
    bar.finish_and_clear();
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let path = a.out.join(stored::FILE_NAME);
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

/// Command-line options of `skyserve serve`.
#[derive(Args, Debug, Clone)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free port; the address is printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Byte bound of the LUT cache (a number, or with a KiB/MiB/GiB suffix).
    #[arg(long, default_value = "512MiB", value_parser = parse_bytes)]
    pub cache_bytes: u64,
    /// Heavy jobs (LUT builds, bakes, encodes) that may run at once [default: CPU count].
    #[arg(long)]
    pub workers: Option<usize>,
    /// Heavy jobs that may wait for a worker; beyond that requests get 503 with Retry-After.
    #[arg(long, default_value_t = server::DEFAULT_QUEUE)]
    pub queue: usize,
    /// Widest environment map served (height is width / 2); wider gets 413.
    #[arg(long, default_value_t = server::DEFAULT_MAX_WIDTH)]
    pub max_width: usize,
    /// Largest request body (a number of bytes, or with a KiB/MiB/GiB suffix); larger gets 413.
    #[arg(long, default_value = "8MiB", value_parser = parse_bytes)]
    pub max_body_bytes: u64,
    /// Longest a request may take before it is answered 503: a number of seconds (`30`,
    /// `0.5`) or with a unit (`50ms`, `30s`, `2m`).
    #[arg(long, default_value = "30s", value_parser = parse_duration)]
    pub request_timeout: Duration,
    /// The one origin browsers may call the service from (`https://example.org`)
    /// [default: any origin may GET and POST].
    #[arg(long)]
    pub cors_origin: Option<String>,
    /// Do not build the `earth` preset (balanced quality) in the background at start.
    #[arg(long)]
    pub no_prewarm: bool,
    /// Longest time to receive a request's head (line and headers); then the connection is
    /// closed (slow clients, slowloris).
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    pub header_read_timeout: Duration,
    /// Longest a connection may move no byte (idle keep-alive); then it is closed. While the
    /// connections near the cap, idle ones get the header-read timeout instead.
    #[arg(long, default_value = "60s", value_parser = parse_duration)]
    pub idle_timeout: Duration,
    /// Most connections open at once (never more than the open-file limit allows, less 64);
    /// one more is answered 503 and closed.
    #[arg(long, default_value_t = server::DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// After SIGTERM, how long in-flight requests get to finish; then what is left is dropped
    /// (logged) and the process exits 0.
    #[arg(long, default_value = "25s", value_parser = parse_duration)]
    pub shutdown_grace: Duration,
    /// Byte budget of the encoded maps kept for repeated requests (a number, or with a
    /// KiB/MiB/GiB suffix; 0 keeps none).
    #[arg(long, default_value = "256MiB", value_parser = parse_bytes)]
    pub image_cache_bytes: u64,
    /// Byte budget of the distinct maps held by answers not yet read by their clients (slow
    /// readers); a new map over it is answered 503 with Retry-After.
    #[arg(long, default_value = "256MiB", value_parser = parse_bytes)]
    pub flight_bytes: u64,
    /// A Redis server shared by the replicas behind one load balancer
    /// (`redis://HOST:PORT`): a second cache level for LUT sets and maps, and the build lease
    /// that makes a cold herd build once across them [default: none, everything in this
    /// process]. If it is down, slow or full, the replica builds itself.
    #[arg(long, value_parser = parse_store_url)]
    pub store: Option<String>,
    /// How long a set or map written to the store lives there (`7d`, `12h`, `30m`).
    #[arg(long, default_value = "7d", value_parser = parse_duration)]
    pub store_ttl: Duration,
    /// How long a build lease lives unless its holder renews it (every third of it while it
    /// builds): the longest the others wait for a replica that died while building.
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    pub store_lease: Duration,
}

/// `redis://HOST:PORT` (or `redis://HOST:PORT/DB`), checked without connecting.
fn parse_store_url(s: &str) -> Result<String, String> {
    let t = s.trim();
    if !t.starts_with("redis://") {
        return Err(format!("\"{s}\": expected redis://HOST:PORT"));
    }
    redis::Client::open(t).map_err(|e| format!("\"{s}\": {e}"))?;
    Ok(t.to_string())
}

/// `512`, `64KiB`, `512MiB`, `2GiB` (also K/M/G, KB/MB/GB as binary multiples).
fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (digits, unit) = t.split_at(split);
    let n: u64 = digits
        .parse()
        .map_err(|_| format!("\"{s}\": expected a number of bytes such as 536870912 or 512MiB"))?;
    let shift = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" => 10,
        "m" | "mb" | "mib" => 20,
        "g" | "gb" | "gib" => 30,
        other => {
            return Err(format!(
                "\"{s}\": unknown unit \"{other}\" (use KiB, MiB or GiB)"
            ));
        }
    };
    n.checked_mul(1u64 << shift)
        .ok_or_else(|| format!("\"{s}\": too large"))
}

/// `30` or `0.5` (seconds), `50ms`, `30s`, `2m`; more than zero.
fn parse_duration(s: &str) -> Result<Duration, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let n: f64 = number
        .parse()
        .map_err(|_| format!("\"{s}\": expected a duration such as 30s, 0.5 or 50ms"))?;
    let seconds = match unit.trim() {
        "" | "s" => n,
        "ms" => n / 1e3,
        "m" | "min" => n * 60.0,
        "h" => n * 3600.0,
        "d" => n * 86400.0,
        other => {
            return Err(format!(
                "\"{s}\": unknown unit \"{other}\" (use ms, s, m, h or d)"
            ));
        }
    };
    Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| format!("\"{s}\": must be more than zero"))
}

impl ServeArgs {
    fn config(&self) -> Result<Config, String> {
        let cors_origin = self
            .cors_origin
            .as_deref()
            .map(|o| {
                axum::http::HeaderValue::from_str(o.trim())
                    .map_err(|_| format!("--cors-origin \"{o}\": not a valid origin"))
            })
            .transpose()?;
        Ok(Config {
            addr: self.addr.clone(),
            cache_bytes: usize::try_from(self.cache_bytes).unwrap_or(usize::MAX),
            workers: self.workers.unwrap_or_else(server::default_workers).max(1),
            queue: self.queue,
            max_width: self.max_width,
            max_body_bytes: usize::try_from(self.max_body_bytes).unwrap_or(usize::MAX),
            prewarm: !self.no_prewarm,
            request_timeout: self.request_timeout,
            cors_origin,
            header_read_timeout: self.header_read_timeout,
            idle_timeout: self.idle_timeout,
            max_connections: self.max_connections.max(1),
            shutdown_grace: self.shutdown_grace,
            image_cache_bytes: usize::try_from(self.image_cache_bytes).unwrap_or(usize::MAX),
            flight_bytes: usize::try_from(self.flight_bytes).unwrap_or(usize::MAX),
            store: self.store.clone().map(|url| server::StoreConfig {
                url,
                ttl: self.store_ttl,
                lease: self.store_lease,
            }),
        })
    }
}

/// `skyserve serve`: its own runtime, logs to stderr (`RUST_LOG` filters them, `info` by
/// default), and a clean exit after SIGTERM or Ctrl-C.
pub fn serve(a: ServeArgs) -> Result<(), String> {
    let config = a.config()?;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("tokio runtime: {e}"))?;
    let result = runtime.block_on(server::serve(config));
    // A background build still running (the prewarm, say) is abandoned, not waited for.
    runtime.shutdown_timeout(Duration::from_millis(100));
    result
}
