//! `skyserve`: parse the command line and dispatch; every command is a call into the library.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cli;

#[derive(Parser)]
#[command(
    name = "skyserve",
    version = skyserve_version(),
    about = "Physically based sky rendering: LUTs, radiance, HDR environment maps"
)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Answer a radiance request (JSON from a file or stdin) with JSON on stdout.
    Radiance(cli::RadianceArgs),
    /// Bake an equirectangular environment map to .exr, .hdr or .png.
    Render(cli::RenderArgs),
    /// Error against run time for every quality level (see docs/accuracy.md).
    Bench(cli::BenchArgs),
    /// Compute the bench's reference once and store it (benches/reference/bench.json).
    Reference(cli::ReferenceArgs),
    /// Serve sky radiance and environment maps over HTTP.
    Serve(cli::ServeArgs),
}

/// `skyserve --version`: the crate version, the commit and the table format, as
/// `GET /v1/version` answers them.
fn skyserve_version() -> &'static str {
    Box::leak(skyserve::server::version::Version::line().into_boxed_str())
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = match args.command {
        Command::Radiance(a) => cli::radiance(a),
        Command::Render(a) => cli::render(a),
        Command::Serve(a) => cli::serve(a),
        Command::Bench(a) => cli::bench(a),
        Command::Reference(a) => cli::reference(a, skyserve_version()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("skyserve: {e}");
            ExitCode::from(2)
        }
    }
}
