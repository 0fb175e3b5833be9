//! HTTP service (being written).

/// Command-line options of `skyserve serve`.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: String,
}

pub fn serve(_a: ServeArgs) -> Result<(), String> {
    Err("serve: not yet".into())
}
