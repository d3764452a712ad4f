//! Finds the data sets the tests use (`BOTLAB_DATA`, else `../shared/data` beside the
//! project) and, when one is missing, sets `botlab_no_data`, so that the tests that need
//! it show as ignored in cargo's own summary instead of passing without testing anything.

use std::path::PathBuf;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(botlab_no_data)");
    println!("cargo::rerun-if-env-changed=BOTLAB_DATA");
    let dir: PathBuf = std::env::var_os("BOTLAB_DATA")
        .map(Into::into)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default())
                .join("../../shared/data")
        });
    let needs = ["botlab/astar", "botlab/logs", "carmen"];
    for n in needs {
        println!("cargo::rerun-if-changed={}", dir.join(n).display());
    }
    if !needs.iter().all(|n| dir.join(n).is_dir()) {
        println!("cargo::rustc-cfg=botlab_no_data");
    }
}
