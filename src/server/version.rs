//! What build is serving: `GET /v1/version`, `skyserve --version` and the `Server` header.

use serde::Serialize;

/// The crate's version (`Cargo.toml`).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The short hash of the commit built, or `unknown` where git or `.git` was absent at build
/// time (a source archive, say); set by `build.rs`. `unknown` too where `build.rs` itself is
/// not there (the Dockerfile copies only `Cargo.toml` and `src/`).
pub const GIT_COMMIT: &str = match option_env!("SKYSERVE_GIT_COMMIT") {
    Some(commit) => commit,
    None => "unknown",
};

/// The version of the LUT tables' layout and of the answers computed from them: raised when
/// a change moves answers on purpose (and the golden answers of `tests/golden` are
/// regenerated), so a client caching maps or sets by version knows to drop them.
pub const TABLE_FORMAT_VERSION: u32 = 7;

/// The `Server` header of every answer: `skyserve/0.1.0`.
pub const SERVER_HEADER: &str = concat!("skyserve/", env!("CARGO_PKG_VERSION"));

/// The answer of `GET /v1/version`.
#[derive(Clone, Debug, Serialize)]
pub struct Version {
    pub name: &'static str,
    pub version: &'static str,
    pub git_commit: &'static str,
    pub table_format_version: u32,
}

impl Version {
    pub fn current() -> Version {
        Version {
            name: "skyserve",
            version: VERSION,
            git_commit: GIT_COMMIT,
            table_format_version: TABLE_FORMAT_VERSION,
        }
    }

    /// One line, as `skyserve --version` prints it after the name.
    pub fn line() -> String {
        format!("{VERSION} (commit {GIT_COMMIT}, table format {TABLE_FORMAT_VERSION})")
    }
}
