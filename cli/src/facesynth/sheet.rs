//! `facesynth sheet`: a contact sheet of a dataset (or video folder) with landmarks drawn.

use anyhow::Context;
use facecap_synth::sheet::{contact_sheet, Tile};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (trainset/ and testset/ are searched) or a video folder.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of images, spread evenly over the dataset.
    #[arg(long, default_value_t = 24)]
    pub n: usize,
    /// Tiles per row.
    #[arg(long, default_value_t = 6)]
    pub cols: usize,
    /// Tile size in pixels.
    #[arg(long, default_value_t = 256)]
    pub cell: u32,
}

/// The image files a 300-W folder may hold (facesynth writes PNG; real sets are mostly JPEG).
const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "bmp"];

/// Images with a same-stem `.pts`, sorted, from `dir` and its `trainset` / `testset`.
fn annotated_images(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for d in [dir.to_path_buf(), dir.join("trainset"), dir.join("testset")] {
        if !d.is_dir() {
            continue;
        }
        let entries = std::fs::read_dir(&d).with_context(|| format!("listing {}", d.display()))?;
        for e in entries {
            let p = e.with_context(|| format!("listing {}", d.display()))?.path();
            let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            let image = p
                .extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| IMAGE_EXTENSIONS.contains(&x.to_ascii_lowercase().as_str()));
            if image && !stem.ends_with("_depth") && p.with_extension("pts").is_file() {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Per-landmark visibility from the JSON sidecar; all visible when there is none.
fn visibility(png: &Path, n: usize) -> anyhow::Result<Vec<bool>> {
    let json = png.with_extension("json");
    if !json.is_file() {
        return Ok(vec![true; n]);
    }
    let text = std::fs::read_to_string(&json).with_context(|| format!("reading {}", json.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", json.display()))?;
    Ok(match v.get("visible").and_then(|x| x.as_array()) {
        Some(a) => a.iter().map(|b| b.as_bool().unwrap_or(true)).collect(),
        None => vec![true; n],
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let all = annotated_images(&args.dataset)?;
    if all.is_empty() {
        anyhow::bail!(
            "{}: no images ({}) with a .pts file found",
            args.dataset.display(),
            IMAGE_EXTENSIONS.join(", ")
        );
    }
    let n = args.n.clamp(1, all.len());
    let mut tiles = Vec::with_capacity(n);
    for k in 0..n {
        let png = &all[k * all.len() / n];
        let image = facecap::io::image::load_dynamic(png)?.to_rgb8();
        let landmarks = facecap::io::pts::read_pts(png.with_extension("pts"))?;
        let visible = visibility(png, landmarks.len())?;
        tiles.push(Tile {
            image,
            landmarks,
            visible,
        });
    }
    let sheet = contact_sheet(&tiles, args.cols, args.cell);
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        facecap::io::atomic::create_dir_all(parent)?;
    }
    let bytes = facecap_synth::dataset::png_bytes(&sheet, &args.out)?;
    facecap::io::atomic::write_atomic_bytes(&args.out, &bytes)?;
    eprintln!("wrote {} ({} images)", args.out.display(), n);
    Ok(())
}
