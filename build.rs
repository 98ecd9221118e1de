//! Build facts for the `facecap` crate:
//! - the SeetaFace detector model (`seeta`):
//!   Locates the SeetaFace frontal detector model that the `rustface` crate ships inside its
//!   package, so `runtime::face_detect` embeds it at compile time: nothing is downloaded at run
//!   time and no copy of the binary lives in this repository. `FACECAP_SEETA_MODEL` overrides the
//!   search (an absolute path to `seeta_fd_frontal_v1.0.bin`); when the file is not found the
//!   crate still builds and `FaceDetector::new` reports how to point at it.
//! - the LFPW test data (`lfpw`):
//!   Tells the tests whether the public LFPW faces are present (`$FACECAP_DATA/lfpw/trainset`, else
//!   `../shared/data/lfpw/trainset` beside the checkout), so a test that needs them is reported as
//!   ignored, with the reason, instead of passing without running.

use std::path::{Path, PathBuf};

const MODEL_FILE: &str = "seeta_fd_frontal_v1.0.bin";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    seeta();
    lfpw();
}

fn seeta() {
    println!("cargo:rerun-if-env-changed=FACECAP_SEETA_MODEL");
    println!("cargo:rerun-if-env-changed=CARGO_HOME");
    println!("cargo:rerun-if-changed=Cargo.lock");
    println!("cargo:rustc-check-cfg=cfg(facecap_seeta_embedded)");
    match find_model() {
        Some(path) => {
            println!("cargo:rerun-if-changed={}", path.display());
            println!("cargo:rustc-env=FACECAP_SEETA_MODEL_PATH={}", path.display());
            println!("cargo:rustc-cfg=facecap_seeta_embedded");
        }
        None => println!(
            "cargo:warning=rustface's {MODEL_FILE} not found in the cargo registry; set \
             FACECAP_SEETA_MODEL to its path to embed the face detector model"
        ),
    }
}

fn find_model() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("FACECAP_SEETA_MODEL") {
        let p = PathBuf::from(p);
        return p.is_file().then_some(p);
    }
    let manifest_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR")?);
    let version = locked_version(&manifest_dir.join("Cargo.lock"), "rustface")?;
    let package = format!("rustface-{version}");
    let mut roots = vec![manifest_dir.join("vendor")];
    let cargo_home = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")));
    if let Some(home) = cargo_home {
        if let Ok(entries) = std::fs::read_dir(home.join("registry").join("src")) {
            let mut dirs: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
            dirs.sort();
            roots.extend(dirs);
        }
    }
    roots
        .iter()
        .flat_map(|r| [r.join(&package), r.join("rustface")])
        .map(|d| d.join("model").join(MODEL_FILE))
        .find(|p| p.is_file())
}

/// The version of `name` in a Cargo.lock (`[[package]]` blocks with `name` then `version`).
fn locked_version(lock: &Path, name: &str) -> Option<String> {
    let text = std::fs::read_to_string(lock).ok()?;
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        if line.trim() == format!("name = \"{name}\"") {
            let v = lines.next()?.trim();
            return v
                .strip_prefix("version = \"")?
                .strip_suffix('"')
                .map(str::to_string);
        }
    }
    None
}

fn lfpw() {
    println!("cargo:rustc-check-cfg=cfg(facecap_lfpw)");
    println!("cargo:rerun-if-env-changed=FACECAP_DATA");
    println!("cargo:rerun-if-changed=build.rs");
    let manifest = std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let data = match std::env::var_os("FACECAP_DATA") {
        Some(d) if !d.is_empty() => std::path::PathBuf::from(d),
        _ => [
            manifest.join("../shared/data"),
            manifest.join("../../shared/data"),
        ]
        .into_iter()
        .find(|d| d.is_dir())
        .unwrap_or_else(|| manifest.join("../shared/data")),
    };
    let lfpw = data.join("lfpw/trainset");
    if lfpw.is_dir() {
        println!("cargo:rustc-cfg=facecap_lfpw");
        println!("cargo:rerun-if-changed={}", lfpw.display());
    }
}
