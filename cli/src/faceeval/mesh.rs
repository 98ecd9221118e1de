//! `faceeval mesh --scdm S.bin --model G.bin --dataset DIR --out DIR`: the thesis Table 3.3
//! analogue on synthetic faces with 3D ground truth (`facecap::eval::mesh`).

use crate::facetrain::scdm::face_model_for;
use crate::selection::DatasetSelection;
use anyhow::{bail, Context, Result};
use facecap::eval::mesh::{default_focal_box, evaluate_meshes, with_3d_truth, MeshMethod};
use facecap::io::DatasetOptions;
use facecap::runtime::detector::LandmarkDetector;
use facecap::runtime::scdm::ScdmDetector;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct MeshArgs {
    /// SCDM model files.
    #[arg(long = "scdm")]
    pub scdm: Vec<PathBuf>,
    /// 2D landmark models (SDM / GSDM) whose landmarks are fitted with the bilinear model.
    #[arg(long = "model")]
    pub models: Vec<PathBuf>,
    #[command(flatten)]
    pub data: DatasetSelection,
    /// Face model file; default: the procedural model named by the dataset's facesynth.toml.
    #[arg(long)]
    pub face_model: Option<PathBuf>,
    /// Nominal focal length of the fits, in face-box sides; default: the first SCDM model's,
    /// else 3.
    #[arg(long, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub focal: Option<f64>,
    /// Leave out the fit to the ground-truth landmarks.
    #[arg(long)]
    pub no_oracle: bool,
    /// Score only the first N selected faces.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Folder for mesh.md, mesh.csv, mesh.json, mesh_ced.png/svg and per_image.csv.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: &MeshArgs) -> Result<()> {
    let (ds, idx) = args.data.open(DatasetOptions::new())?;
    let mut idx = with_3d_truth(&ds, &idx);
    if let Some(n) = args.limit {
        idx.truncate(n);
    }
    if idx.is_empty() {
        bail!(
            "{}: no selected face has synthetic 3D ground truth (`params` in its sidecar)",
            ds.root.display()
        );
    }
    let face = face_model_for(args.face_model.as_deref(), &ds.root)?;
    let mut methods: Vec<(String, MeshMethod)> = vec![];
    for p in &args.scdm {
        let d = ScdmDetector::load(p).with_context(|| format!("loading SCDM model {}", p.display()))?;
        methods.push((format!("SCDM ({})", stem(p)), MeshMethod::Scdm(Box::new(d))));
    }
    for p in &args.models {
        let d = LandmarkDetector::load(p).with_context(|| format!("loading model {}", p.display()))?;
        methods.push((
            format!("{} + fit ({})", d.model().kind.to_uppercase(), stem(p)),
            MeshMethod::Fitted(Box::new(d)),
        ));
    }
    if !args.no_oracle {
        methods.push(("ground truth + fit".into(), MeshMethod::Oracle));
    }
    let focal_box = args.focal.unwrap_or_else(|| default_focal_box(&methods));
    eprintln!(
        "{} faces, {} methods; fits use a focal of {:.2} face-box sides",
        idx.len(),
        methods.len(),
        focal_box
    );
    let eval = evaluate_meshes(&ds, &idx, &methods, &face, focal_box).context("scoring meshes")?;
    let md = eval
        .write(&args.out, &ds)
        .with_context(|| format!("writing {}", args.out.display()))?;
    print!("{md}");
    Ok(())
}

fn stem(p: &std::path::Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default()
}
