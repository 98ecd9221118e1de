//! `faceeval mesh --scdm S.bin --model G.bin --dataset DIR --out DIR`: the thesis Table 3.3
//! analogue on synthetic faces with 3D ground truth. For each method: the landmark NME
//! (inter-pupil) and the mesh error (centred mean vertex distance over the 3D inter-pupil
//! distance, `eval::metrics::centred_mesh_error`), plus the head rotation error.
//!
//! SCDM's mesh comes from its own parameters. A 2D detector's landmarks are turned into a mesh
//! as the thesis does: the bilinear model is fitted to them (pose and expression, then the
//! identity on that face, then both again; `fit::fit_single_image`) under the same
//! nominal camera SCDM assumes (focal in face-box sides, principal point at the box centre).
//! `ground truth + fit` fits the true landmarks the same way: the floor of that 2D -> 3D path.

use crate::facetrain::scdm::face_model_for;
use crate::selection::DatasetSelection;
use anyhow::{bail, Context, Result};
use facecap::eval::metrics::{centred_mesh_error, LandmarkNme, Normalisation};
use facecap::eval::plot::{CedCurve, CedPlot};
use facecap::eval::table::{Cell, Table};
use facecap::eval::Ced;
use facecap::face3d::FaceModel;
use facecap::fit::{fit_single_image, FitParams, LandmarkFitter, PinholeCamera};
use facecap::io::{write_atomic_bytes, DatasetOptions, Sample};
use facecap::runtime::detector::LandmarkDetector;
use facecap::runtime::scdm::ScdmDetector;
use facecap::train::scdm::SyntheticTruth;
use facecap::Shape;
use nalgebra::Rotation3;
use rayon::prelude::*;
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

enum Method {
    Scdm(Box<ScdmDetector>),
    Fitted(Box<LandmarkDetector>),
    Oracle,
}

struct Truth {
    mesh: Vec<[f32; 3]>,
    rotation: Rotation3<f32>,
}

/// One method on one face.
#[derive(Clone, Copy)]
struct Scores {
    nme: f64,
    mesh: f64,
    rotation_deg: f64,
}

/// `R (C ×2 u ×3 e)`: a mesh in camera orientation, without translation.
fn rotated_mesh(face: &FaceModel, u: &[f32], e: &[f32], r: &Rotation3<f32>) -> Vec<[f32; 3]> {
    face.core
        .mesh(u, e)
        .into_iter()
        .map(|v| {
            let q = r * nalgebra::Vector3::new(v[0], v[1], v[2]);
            [q.x, q.y, q.z]
        })
        .collect()
}

fn truth_of(sample: &Sample, face: &FaceModel) -> Result<Truth> {
    let meta = sample
        .meta
        .as_ref()
        .with_context(|| format!("{}: no sidecar", sample.key))?;
    let t = SyntheticTruth::from_meta(meta).with_context(|| format!("{}: 3D ground truth", sample.key))?;
    if t.identity.len() != face.core.n_id() || t.expression.len() != face.core.n_exp() {
        bail!(
            "{}: the sidecar's identity / expression do not fit the face model",
            sample.key
        );
    }
    Ok(Truth {
        mesh: rotated_mesh(face, &t.identity, &t.expression, &t.rotation),
        rotation: t.rotation,
    })
}

pub fn run(args: &MeshArgs) -> Result<()> {
    let (ds, mut idx) = args.data.open(DatasetOptions::new())?;
    idx.retain(|&i| {
        ds.samples[i]
            .meta
            .as_ref()
            .is_some_and(|m| m.get("params").is_some())
    });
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
    let fitter =
        LandmarkFitter::new(face.clone(), &FitParams::new()).context("setting up the landmark fitter")?;
    let mut methods: Vec<(String, Method)> = vec![];
    for p in &args.scdm {
        let d = ScdmDetector::load(p).with_context(|| format!("loading SCDM model {}", p.display()))?;
        methods.push((format!("SCDM ({})", stem(p)), Method::Scdm(Box::new(d))));
    }
    for p in &args.models {
        let d = LandmarkDetector::load(p).with_context(|| format!("loading model {}", p.display()))?;
        methods.push((
            format!("{} + fit ({})", d.model().kind.to_uppercase(), stem(p)),
            Method::Fitted(Box::new(d)),
        ));
    }
    if !args.no_oracle {
        methods.push(("ground truth + fit".into(), Method::Oracle));
    }
    let focal_box = args.focal.unwrap_or_else(|| {
        methods
            .iter()
            .find_map(|(_, m)| match m {
                Method::Scdm(d) => Some((d.model().geometry.focal / d.model().crop.face_size) as f64),
                _ => None,
            })
            .unwrap_or(3.0)
    });
    let nme = LandmarkNme::new(ds.scheme.clone(), Normalisation::InterPupil)?;
    let eye_vertex = |idx: &[usize]| -> Vec<usize> {
        idx.iter()
            .filter_map(|&l| {
                face.landmarks
                    .inner
                    .iter()
                    .find(|(m, _)| *m == l)
                    .map(|&(_, v)| v)
            })
            .collect()
    };
    let (left_eye, right_eye) = (eye_vertex(&ds.scheme.left_eye), eye_vertex(&ds.scheme.right_eye));
    eprintln!(
        "{} faces, {} methods; fits use a focal of {:.2} face-box sides",
        idx.len(),
        methods.len(),
        focal_box
    );
    let bar = facecap::progress::bar(idx.len() as u64, "mesh errors");
    let scores: Vec<Vec<Scores>> = idx
        .par_iter()
        .map(|&i| -> Result<Vec<Scores>> {
            let s = &ds.samples[i];
            let truth = truth_of(s, &face)?;
            let img = facecap::io::load_gray(&s.image_path)?;
            let c = s.bbox.centre();
            let f = focal_box * (s.bbox.width * s.bbox.height).sqrt() as f64;
            let cam = PinholeCamera {
                fx: f,
                fy: f,
                cx: c[0] as f64,
                cy: c[1] as f64,
                k1: 0.0,
                k2: 0.0,
            };
            let out = methods
                .iter()
                .map(|(name, m)| -> Result<Scores> {
                    let (shape, rotation, mesh): (Shape, Rotation3<f32>, Vec<[f32; 3]>) = match m {
                        Method::Scdm(d) => {
                            let fit = d.detect(&img, &s.bbox)?;
                            // Camera space; the metric centres both meshes, so `t` drops out.
                            let mesh = d.mesh(&face, &fit)?;
                            (fit.shape, fit.pose.rotation, mesh)
                        }
                        Method::Fitted(_) | Method::Oracle => {
                            let shape = match m {
                                Method::Fitted(d) => d.detect(&img, &s.bbox)?,
                                _ => s.shape.clone(),
                            };
                            let fit = fit_single_image(&fitter, &shape, &cam)
                                .with_context(|| format!("{name}: fitting {}", s.key))?;
                            let pose = fit.face3d_pose();
                            let u: Vec<f32> = fit.identity.iter().map(|&v| v as f32).collect();
                            let e: Vec<f32> = fit.expression.iter().map(|&v| v as f32).collect();
                            (shape, pose.rotation, rotated_mesh(&face, &u, &e, &pose.rotation))
                        }
                    };
                    Ok(Scores {
                        nme: nme.landmark_error(&s.shape, &shape)?.nme,
                        mesh: centred_mesh_error(&truth.mesh, &mesh, &left_eye, &right_eye)?,
                        rotation_deg: facecap::model::scdm::rotation_vector(
                            &(truth.rotation.inverse() * rotation),
                        )
                        .norm()
                        .to_degrees() as f64,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            bar.inc(1);
            Ok(out)
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    write_outputs(args, &ds, &idx, &methods, &scores, focal_box)
}

fn stem(p: &std::path::Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default()
}

fn write_outputs(
    args: &MeshArgs,
    ds: &facecap::io::Dataset,
    idx: &[usize],
    methods: &[(String, Method)],
    scores: &[Vec<Scores>],
    focal_box: f64,
) -> Result<()> {
    let mut table = Table::new(
        "Landmark and mesh error (thesis Table 3.3 analogue)",
        [
            "method",
            "subset",
            "faces",
            "landmark NME (%)",
            "mesh error (%)",
            "mesh error median (%)",
            "rotation error (deg)",
        ]
        .map(String::from)
        .to_vec(),
    );
    let in_subset = |name: &str, k: usize| ds.samples[idx[k]].subsets.iter().any(|s| s == name);
    let mut curves = vec![];
    for (mi, (name, _)) in methods.iter().enumerate() {
        for subset in ["common", "challenging", "full"] {
            let rows: Vec<Scores> = (0..idx.len())
                .filter(|&k| in_subset(subset, k))
                .map(|k| scores[k][mi])
                .collect();
            if rows.is_empty() {
                continue;
            }
            let mean = |f: fn(&Scores) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
            let mut mesh: Vec<f64> = rows.iter().map(|r| r.mesh).collect();
            mesh.sort_by(f64::total_cmp);
            let num = |v: f64, d: usize| Cell::Number {
                value: v,
                decimals: d,
            };
            table.push(vec![
                Cell::Text(name.clone()),
                Cell::Text(subset.into()),
                Cell::Count(rows.len()),
                num(100.0 * mean(|r| r.nme), 2),
                num(100.0 * mean(|r| r.mesh), 2),
                num(100.0 * mesh[mesh.len() / 2], 2),
                num(mean(|r| r.rotation_deg), 2),
            ]);
            if subset == "full" {
                curves.push(CedCurve {
                    label: format!("{name} (mean {:.2}%)", 100.0 * mean(|r| r.mesh)),
                    steps: Ced::new(&mesh).steps(),
                });
            }
        }
    }
    facecap::io::create_dir_all(&args.out)?;
    let md = format!(
        "# {}\n\nDataset `{}`, {} faces with 3D ground truth. Mesh error: mean distance between \
         corresponding vertices of the centred meshes (camera orientation), divided by the true 3D \
         inter-pupil distance. 2D methods are fitted under a nominal camera of focal {:.2} face-box \
         sides, the one SCDM assumes.\n\n{}\n",
        table.title,
        ds.root.display(),
        idx.len(),
        focal_box,
        table.to_markdown()
    );
    write_atomic_bytes(args.out.join("mesh.md"), md.as_bytes())?;
    write_atomic_bytes(args.out.join("mesh.csv"), table.to_csv().as_bytes())?;
    write_atomic_bytes(
        args.out.join("mesh.json"),
        serde_json::to_string_pretty(&table.to_json())?.as_bytes(),
    )?;
    let mut csv = String::from("key,method,landmark_nme,mesh_error,rotation_error_deg\n");
    for (k, &i) in idx.iter().enumerate() {
        for (mi, (name, _)) in methods.iter().enumerate() {
            let s = scores[k][mi];
            csv.push_str(&format!(
                "{},{},{},{},{}\n",
                ds.samples[i].key,
                name.replace(',', ";"),
                s.nme,
                s.mesh,
                s.rotation_deg
            ));
        }
    }
    write_atomic_bytes(args.out.join("per_image.csv"), csv.as_bytes())?;
    // Errors are fractions (the plot shows percent); the axis ends where 95 % of every
    // method's faces are, in 5 % steps, so one wild face does not squash the curves.
    let p95 = (0..methods.len())
        .map(|mi| {
            let mut e: Vec<f64> = scores.iter().map(|s| s[mi].mesh).collect();
            e.sort_by(f64::total_cmp);
            e[(e.len() * 95 / 100).min(e.len() - 1)]
        })
        .fold(0.0f64, f64::max);
    CedPlot {
        title: "Mesh error CED (full set)".into(),
        x_label: "mesh error (% of 3D inter-pupil distance)".into(),
        x_max: ((p95 / 0.05).ceil() * 0.05).clamp(0.05, 2.0),
        threshold: None,
        curves,
    }
    .write(&args.out, "mesh_ced")?;
    print!("{md}");
    Ok(())
}
