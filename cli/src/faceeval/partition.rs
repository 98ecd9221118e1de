//! `faceeval partition --model M.bin [--model ...] --dataset DIR`: how the descent domains of
//! GSDM models split left- from right-facing faces, per stage (thesis Table 3.1).
//!
//! The yaw comes from the sample's sidecar JSON when present, otherwise from the ground-truth
//! landmarks (`facecap::eval::yaw`: the nose against the midline of the jaw or eyes). A face
//! whose nose lies to the image-right of the midline is labelled "right". The two-way accuracy
//! uses the bit a features-only split gives: the first kept sign-correlation component for
//! GSDM-SC, the feature principal component's bit for GSDM-PCA; it is the better of the two
//! label assignments, chosen on all faces and kept for the rows of turned faces (`--min-yaw`:
//! the sidecar's or the landmark estimate of |yaw|, so near-frontal faces, whose side the
//! annotation hardly tells, can be left out). `partition_faces.csv` has every face's domains.

use anyhow::{Context, Result};
use facecap::eval::table::{Cell, Table};
use facecap::eval::yaw::{yaw_label, YawLabel};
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
    /// Accuracy rows for the faces turned at least this much (degrees of |yaw|; repeat or
    /// comma-separate).
    #[arg(long = "min-yaw", value_delimiter = ',', default_values_t = [0.0, 10.0, 20.0])]
    pub min_yaw: Vec<f64>,
    /// Folder for partition.md and partition.csv (printed to stdout when absent).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One face (or its mirror image) and the domain each stage gives it.
struct FaceDomains {
    key: String,
    mirrored: bool,
    domains: Vec<usize>,
    yaw: YawLabel,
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
        ["model", "kind", "stage", "min yaw (deg)", "faces", "accuracy"]
            .map(String::from)
            .to_vec(),
    );
    let mut faces_rows: Vec<Vec<String>> = vec![];
    let mut max_stages = 0;
    for path in &args.models {
        let det =
            LandmarkDetector::load(path).with_context(|| format!("loading model {}", path.display()))?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let model = det.model();
        // Every face, mirrors included.
        let faces: Vec<FaceDomains> = idx
            .par_iter()
            .map(|&i| -> Result<Vec<FaceDomains>> {
                let s = &ds.samples[i];
                let Some(yaw) = yaw_label(s, &ds.scheme) else {
                    return Ok(vec![]);
                };
                let img = facecap::io::load_gray(&s.image_path)?;
                let mut out = vec![FaceDomains {
                    key: s.key.clone(),
                    mirrored: false,
                    domains: det.domain_of(&img, &s.bbox)?,
                    yaw,
                }];
                if args.mirror {
                    let flipped = image::imageops::flip_horizontal(&img);
                    let b = s.bbox.mirrored(img.width() as f32 - 1.0);
                    let turned = YawLabel {
                        right: !yaw.right,
                        ..yaw
                    };
                    out.push(FaceDomains {
                        key: s.key.clone(),
                        mirrored: true,
                        domains: det.domain_of(&flipped, &b)?,
                        yaw: turned,
                    });
                }
                Ok(out)
            })
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .flatten()
            .collect();
        max_stages = max_stages.max(model.cascade.stages.len());
        for f in &faces {
            faces_rows.push(
                [
                    name.clone(),
                    f.key.clone(),
                    f.mirrored.to_string(),
                    if f.yaw.right { "right" } else { "left" }.to_string(),
                    format!("{:.2}", f.yaw.degrees),
                ]
                .into_iter()
                .chain(f.domains.iter().map(|d| d.to_string()))
                .collect::<Vec<_>>(),
            );
        }
        let rows: Vec<(&[usize], bool, f64)> = faces
            .iter()
            .map(|f| (f.domains.as_slice(), f.yaw.right, f.yaw.degrees))
            .collect();
        for (k, stage) in model.cascade.stages.iter().enumerate() {
            let n_dom = stage.rule.domain_count();
            for d in 0..n_dom {
                let (mut left, mut right) = (0usize, 0usize);
                for (doms, r, _) in &rows {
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
                let agrees = |r: &(&[usize], bool, f64)| ((r.0[k] >> bit) & 1 == 1) == r.1;
                // The naming of the two domains is chosen on all faces and kept for the subsets.
                let all = rows.iter().filter(|r| agrees(r)).count() as f64 / rows.len().max(1) as f64;
                let flip = all < 0.5;
                for &min in &args.min_yaw {
                    let sub: Vec<_> = rows.iter().filter(|r| r.2 >= min).collect();
                    let same = sub.iter().filter(|r| agrees(r)).count() as f64;
                    let share = same / sub.len().max(1) as f64;
                    acc_table.push(vec![
                        Cell::Text(name.clone()),
                        Cell::Text(model.kind.clone()),
                        Cell::Count(k + 1),
                        Cell::Number {
                            value: min,
                            decimals: 0,
                        },
                        Cell::Count(sub.len()),
                        // No face turned this much: no accuracy, rather than a 0.
                        if sub.is_empty() {
                            Cell::Text(String::new())
                        } else {
                            Cell::Number {
                                value: if flip { 1.0 - share } else { share },
                                decimals: 4,
                            }
                        },
                    ]);
                }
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
            let header = ["model", "face", "mirrored", "side", "yaw_deg"]
                .map(String::from)
                .into_iter()
                .chain((1..=max_stages).map(|k| format!("stage{k}_domain")))
                .collect::<Vec<_>>();
            facecap::io::write_csv(
                dir.join("partition_faces.csv"),
                std::iter::once(header).chain(faces_rows),
            )?;
            println!("{md}");
            println!("wrote {}", dir.join("partition.md").display());
        }
        None => println!("{md}"),
    }
    Ok(())
}
