//! `faceeval partition --model M.bin [--model ...] --dataset DIR`: how the descent domains of
//! GSDM models split left- from right-facing faces, per stage (thesis Table 3.1).
//!
//! The yaw sign comes from the sample's sidecar JSON (`yaw`, or `pose.yaw`, degrees or radians:
//! only the sign is used) when present; otherwise it is estimated from the ground-truth landmarks:
//! for iBUG 68 points, the nose tip (30) against the midpoint of the outer jaw points (0, 16),
//! for 5 points the nose (2) against the midpoint of the eyes. A face whose nose lies to the
//! image-right of the midline is labelled "right". The two-way accuracy uses the bit a
//! features-only split gives: the first sign-correlation component for GSDM-SC, the feature
//! principal component's bit for GSDM-PCA; it is the better of the two label assignments.

use anyhow::{Context, Result};
use facecap::eval::table::{Cell, Table};
use facecap::eval::yaw::yaw_sign;
use facecap::io::DatasetOptions;
use facecap::model::domain::DomainRule;
use facecap::runtime::detector::LandmarkDetector;
use rayon::prelude::*;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct PartitionArgs {
    /// GSDM model files (repeat to compare PCA and sign-correlation side by side).
    #[arg(long = "model", required = true)]
    pub models: Vec<PathBuf>,
    #[command(flatten)]
    pub data: crate::selection::DatasetSelection,
    /// Also add the mirror image of every face (balanced left / right, as in the thesis).
    #[arg(long)]
    pub mirror: bool,
    /// Folder for partition.md and partition.csv (printed to stdout when absent).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The bit of a domain index that a features-only two-way split uses.
fn split_bit(rule: &DomainRule) -> Option<usize> {
    match rule {
        DomainRule::Single => None,
        DomainRule::SignCorrelation { .. } => Some(0),
        DomainRule::Pca { .. } => Some(2),
    }
}

pub fn run(args: &PartitionArgs) -> Result<()> {
    let (ds, idx) = args.data.open(DatasetOptions::new())?;
    let mut domains_table = Table::new(
        "Descent domains by yaw sign",
        [
            "model",
            "kind",
            "stage",
            "domain",
            "faces",
            "left",
            "right",
            "left share",
        ]
        .map(String::from)
        .to_vec(),
    );
    let mut acc_table = Table::new(
        "Pose classification accuracy of the two-way split (thesis Table 3.1)",
        ["model", "kind", "stage", "faces", "accuracy"]
            .map(String::from)
            .to_vec(),
    );
    for path in &args.models {
        let det =
            LandmarkDetector::load(path).with_context(|| format!("loading model {}", path.display()))?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let model = det.model();
        // (per-stage domains, yaw-right label) per face, mirrors included.
        let rows: Vec<(Vec<usize>, bool)> = idx
            .par_iter()
            .map(|&i| -> Result<Vec<(Vec<usize>, bool)>> {
                let s = &ds.samples[i];
                let Some(right) = yaw_sign(s, &ds.scheme) else {
                    return Ok(vec![]);
                };
                let img = facecap::io::load_gray(&s.image_path)?;
                let mut out = vec![(det.domain_of(&img, &s.bbox)?, right)];
                if args.mirror {
                    let flipped = image::imageops::flip_horizontal(&img);
                    let w = img.width() as f32 - 1.0;
                    let b = facecap::BBox::new(
                        w - s.bbox.x - s.bbox.width,
                        s.bbox.y,
                        s.bbox.width,
                        s.bbox.height,
                    );
                    out.push((det.domain_of(&flipped, &b)?, !right));
                }
                Ok(out)
            })
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .flatten()
            .collect();
        for (k, stage) in model.cascade.stages.iter().enumerate() {
            let n_dom = stage.rule.domain_count();
            for d in 0..n_dom {
                let (mut left, mut right) = (0usize, 0usize);
                for (doms, r) in &rows {
                    if doms[k] == d {
                        if *r {
                            right += 1;
                        } else {
                            left += 1;
                        }
                    }
                }
                let total = left + right;
                domains_table.push(vec![
                    Cell::Text(name.clone()),
                    Cell::Text(model.kind.clone()),
                    Cell::Count(k + 1),
                    Cell::Count(d),
                    Cell::Count(total),
                    Cell::Count(left),
                    Cell::Count(right),
                    Cell::Number {
                        value: if total > 0 {
                            left as f64 / total as f64
                        } else {
                            f64::NAN
                        },
                        decimals: 3,
                    },
                ]);
            }
            if let Some(bit) = split_bit(&stage.rule) {
                let same = rows
                    .iter()
                    .filter(|(doms, r)| ((doms[k] >> bit) & 1 == 1) == *r)
                    .count() as f64;
                let n = rows.len().max(1) as f64;
                acc_table.push(vec![
                    Cell::Text(name.clone()),
                    Cell::Text(model.kind.clone()),
                    Cell::Count(k + 1),
                    Cell::Count(rows.len()),
                    Cell::Number {
                        value: (same / n).max(1.0 - same / n),
                        decimals: 4,
                    },
                ]);
            }
        }
    }
    let md = format!(
        "## {}\n\n{}\n## {}\n\n{}",
        acc_table.title,
        acc_table.to_markdown(),
        domains_table.title,
        domains_table.to_markdown()
    );
    match &args.out {
        Some(dir) => {
            facecap::io::create_dir_all(dir)?;
            facecap::io::write_atomic_bytes(dir.join("partition.md"), md.as_bytes())?;
            facecap::io::write_atomic_bytes(dir.join("partition.csv"), acc_table.to_csv().as_bytes())?;
            facecap::io::write_atomic_bytes(
                dir.join("partition_domains.csv"),
                domains_table.to_csv().as_bytes(),
            )?;
            println!("{md}");
            println!("wrote {}", dir.join("partition.md").display());
        }
        None => println!("{md}"),
    }
    Ok(())
}
