//! `skyserve bench`: error against run time, the cold-map, aerial and colour targets.

use super::quality_parser;
use clap::Args;
use skyserve::lut::Quality;
use std::path::PathBuf;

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
    /// Only sunset and twilight: every stored scene with the sun 80°–102° from the zenith,
    /// full set and scene plan, against the stored reference (no Monte Carlo; a few minutes).
    /// `--svg` and `--markdown` write its plot and tables, `--json` its rows.
    #[arg(long)]
    pub twilight_only: bool,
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
    if a.twilight_only {
        let Some(stored) = &opts.stored else {
            return Err("--twilight-only scores against a stored reference; none was read".into());
        };
        let qualities = if a.quality.is_empty() {
            vec![Quality::Balanced]
        } else {
            a.quality.clone()
        };
        let rows = bench::twilight::run(stored, &qualities, |done, total, what| {
            show(&bar, done, total, what)
        })?;
        bar.finish_and_clear();
        let table = bench::twilight::markdown(&rows);
        println!("{table}");
        if let Some(note) = &stored_note {
            println!("{note}");
        }
        write_outputs(&a, &rows, || bench::twilight::svg(&rows), &table)?;
        return Ok(());
    }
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
    let cold_maps = format!(
        "{}\n{}",
        bench::targets::markdown(&cold),
        bench::targets::against_targets(&cold)
    );
    if a.cold_maps_only {
        // No reference, no error rows and no thick skies: the cold maps and their targets.
        println!("{cold_maps}");
        return write_outputs(
            &a,
            &rows,
            || bench::plot::error_vs_time_svg(&rows),
            &cold_maps,
        );
    }
    let targets = format!("{cold_maps}\n{energy}");
    println!("{summary}\n{table}\n{targets}");
    bar.set_message("the medium for ray tracers");
    let (runs, paths) = if a.quick { (3, 512) } else { (7, 2048) };
    let aerial: Vec<_> = ["earth", "earth-hazy"]
        .into_iter()
        .filter_map(|p| bench::aerial::measure(p, runs, paths))
        .collect();
    println!("{}", bench::aerial::markdown(&aerial));
    match &stored_note {
        Some(note) => println!("{note}; its noise is the last column"),
        None => println!(
            "reference: computed afresh, {} Monte Carlo paths per view (orders ≥ 2) + adaptive \
             quadrature (order 1); its noise is the last column",
            opts.reference_paths
        ),
    }
    write_outputs(
        &a,
        &rows,
        || bench::plot::error_vs_time_svg(&rows),
        &format!("{summary}\n{table}\n{targets}"),
    )
}

/// Writes the files `--json`, `--svg` and `--markdown` name.
fn write_outputs<T: serde::Serialize>(
    a: &BenchArgs,
    rows: &T,
    svg: impl FnOnce() -> String,
    markdown: &str,
) -> Result<(), String> {
    let write = |p: &PathBuf, text: &str| {
        std::fs::write(p, text).map_err(|e| format!("{}: {e}", p.display()))
    };
    if let Some(p) = &a.json {
        write(
            p,
            &serde_json::to_string_pretty(rows).map_err(|e| e.to_string())?,
        )?;
    }
    if let Some(p) = &a.svg {
        write(p, &svg())?;
    }
    if let Some(p) = &a.markdown {
        write(p, markdown)?;
    }
    Ok(())
}

/// A progress bar on a terminal; indicatif draws nothing when stderr is not one.
pub(super) fn progress_bar() -> Result<indicatif::ProgressBar, String> {
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} {elapsed} {msg}")
            .map_err(|e| e.to_string())?,
    );
    Ok(bar)
}

/// Shows `done` of `total` steps, the last one `what`.
pub(super) fn show(bar: &indicatif::ProgressBar, done: usize, total: usize, what: &str) {
    bar.set_length(total as u64);
    bar.set_position(done as u64);
    bar.set_message(what.to_string());
}
