//! One module per subcommand: parse arguments, call the library, print.

pub mod bench;
pub mod eval;
pub mod link;
pub mod plan;
pub mod sim;
pub mod slam;

/// The data directory: `$BOTLAB_DATA`, else `../shared/data`.
pub fn data_dir() -> std::path::PathBuf {
    std::env::var_os("BOTLAB_DATA")
        .map(Into::into)
        .unwrap_or_else(|| "../shared/data".into())
}
