//! Links the system OpenBLAS (BLAS and LAPACK in one library) for the `robust` feature:
//! clarabel's SDP solver calls them through the `blas`/`lapack` FFI crates, which link
//! nothing themselves.
//!
//! The probe: the folder `REHAB_OPENBLAS_LIB_DIR` if set (and only it), else pkg-config
//! (`openblas`), then the usual library folders. It reruns whenever one of its inputs changes: the environment
//! variables it reads and the library file it found. A probe that finds nothing fails the
//! build, and a failed build script is never cached: the next build probes again, so
//! installing the library and building again just works (openblas-src cached its failed
//! probe and needed its build folder deleted by hand).

use std::env;
use std::path::{Path, PathBuf};

/// Folders a Debian, Fedora, Arch or Homebrew install puts OpenBLAS in.
const USUAL_DIRS: &[&str] = &[
    "/usr/lib/x86_64-linux-gnu/openblas-pthread",
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu/openblas-pthread",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/opt/OpenBLAS/lib",
    "/opt/homebrew/opt/openblas/lib",
    "/usr/local/opt/openblas/lib",
];

fn has_openblas(dir: &Path) -> Option<PathBuf> {
    ["libopenblas.so", "libopenblas.dylib", "libopenblas.a"]
        .iter()
        .map(|f| dir.join(f))
        .find(|p| p.exists())
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if env::var_os("CARGO_FEATURE_ROBUST").is_none() {
        return;
    }
    for var in [
        "REHAB_OPENBLAS_LIB_DIR",
        "PKG_CONFIG_PATH",
        "PKG_CONFIG_LIBDIR",
        "PKG_CONFIG_SYSROOT_DIR",
    ] {
        println!("cargo:rerun-if-env-changed={var}");
    }
    // an explicit folder is the only place looked in; otherwise pkg-config, then the usual
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(d) = env::var_os("REHAB_OPENBLAS_LIB_DIR") {
        candidates.push(PathBuf::from(d));
    } else {
        if let Ok(lib) = pkg_config::Config::new()
            .cargo_metadata(false)
            .env_metadata(false)
            .probe("openblas")
        {
            candidates.extend(lib.link_paths);
        }
        candidates.extend(USUAL_DIRS.iter().map(PathBuf::from));
    }
    if let Some((dir, file)) = candidates
        .iter()
        .find_map(|d| has_openblas(d).map(|f| (d.clone(), f)))
    {
        println!("cargo:rerun-if-changed={}", file.display());
        println!("cargo:rustc-link-search=native={}", dir.display());
        println!("cargo:rustc-link-lib=openblas");
        return;
    }
    // not found: a failed build script is not cached, so the next build probes again
    let looked: Vec<String> = candidates.iter().map(|d| d.display().to_string()).collect();
    eprintln!(
        "\nerror: rehab-core's `robust` feature links the system OpenBLAS (with LAPACK), and \
         none was found.\n  Install it: `bash scripts/setup.sh` (Debian/Ubuntu: `sudo apt-get \
         install libopenblas-dev liblapack-dev libgfortran-12-dev pkg-config`), then build \
         again: no cleaning is needed.\n  Or point REHAB_OPENBLAS_LIB_DIR at the folder that \
         holds libopenblas.so, or build without BLAS: `cargo build --no-default-features` \
         (everything but the robust certificate).\n  Looked in: {}\n",
        looked.join(", ")
    );
    std::process::exit(1);
}
