//! The thesis Table 3.3 analogue on synthetic faces with 3D ground truth: for each method the
//! landmark NME (inter-pupil), the mesh error (centred mean vertex distance over the 3D
//! inter-pupil distance, [`centred_mesh_error`]) and the head rotation error.
//!
//! SCDM's mesh comes from its own parameters. A 2D detector's landmarks are turned into a mesh
//! as the thesis does: the bilinear model is fitted to them (pose and expression, then the
//! identity on that face, then both again; `fit::fit_single_image`) under the same nominal
//! camera SCDM assumes (focal in face-box sides, principal point at the box centre).
//! `ground truth + fit` fits the true landmarks the same way: the floor of that 2D -> 3D path.

use super::metrics::centred_mesh_error;
use super::plot::{CedCurve, CedPlot};
use super::table::{Cell, Table};
use super::Ced;
use crate::face3d::FaceModel;
use crate::fit::{fit_single_image, FitParams, LandmarkFitter, PinholeCamera};
use crate::io::{write_atomic, write_atomic_bytes, Dataset, Sample};
use crate::metrics::{LandmarkNme, Normalisation};
use crate::runtime::detector::LandmarkDetector;
use crate::runtime::scdm::ScdmDetector;
use crate::train::scdm::SyntheticTruth;
use crate::{Error, Result, Shape};
use nalgebra::Rotation3;
use rayon::prelude::*;
use std::path::Path;

/// How a method produces a mesh.
pub enum MeshMethod {
    /// SCDM's own parameters.
    Scdm(Box<ScdmDetector>),
    /// A 2D detector's landmarks, fitted with the bilinear model.
    Fitted(Box<LandmarkDetector>),
    /// The ground-truth landmarks, fitted with the bilinear model.
    Oracle,
}

/// One method on one face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshScores {
    pub nme: f64,
    pub mesh: f64,
    pub rotation_deg: f64,
}

/// Every method's scores on every selected face.
pub struct MeshEvaluation {
    /// Dataset sample indices of the scored faces.
    pub faces: Vec<usize>,
    pub methods: Vec<String>,
    /// `scores[face][method]`.
    pub scores: Vec<Vec<MeshScores>>,
    /// Nominal focal length of the fits, in face-box sides.
    pub focal_box: f64,
}

/// The samples of `idx` with synthetic 3D ground truth (`params` in the sidecar).
pub fn with_3d_truth(ds: &Dataset, idx: &[usize]) -> Vec<usize> {
    idx.iter()
        .copied()
        .filter(|&i| {
            ds.samples[i]
                .meta
                .as_ref()
                .is_some_and(|m| m.get("params").is_some())
        })
        .collect()
}

/// The nominal focal of the first SCDM method (in face-box sides), else 3.
pub fn default_focal_box(methods: &[(String, MeshMethod)]) -> f64 {
    methods
        .iter()
        .find_map(|(_, m)| match m {
            MeshMethod::Scdm(d) => Some((d.model().geometry.focal / d.model().crop.face_size) as f64),
            _ => None,
        })
        .unwrap_or(3.0)
}

struct Truth {
    mesh: Vec<[f32; 3]>,
    rotation: Rotation3<f32>,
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

fn sample_error(sample: &Sample, msg: impl std::fmt::Display) -> Error {
    Error::Dataset {
        path: sample.pts_path.clone(),
        msg: msg.to_string(),
    }
}

fn truth_of(sample: &Sample, face: &FaceModel) -> Result<Truth> {
    let meta = sample
        .meta
        .as_ref()
        .ok_or_else(|| sample_error(sample, "no sidecar"))?;
    let t =
        SyntheticTruth::from_meta(meta).map_err(|e| sample_error(sample, format!("3D ground truth: {e}")))?;
    if t.identity.len() != face.core.n_id() || t.expression.len() != face.core.n_exp() {
        return Err(sample_error(
            sample,
            "the sidecar's identity / expression do not fit the face model",
        ));
    }
    Ok(Truth {
        mesh: rotated_mesh(face, &t.identity, &t.expression, &t.rotation),
        rotation: t.rotation,
    })
}

/// Scores every method on the faces `idx` (which must have 3D ground truth) against the mesh
/// of `face`, the model the data was rendered with; 2D methods are fitted under a camera of
/// focal `focal_box` face-box sides.
pub fn evaluate_meshes(
    ds: &Dataset,
    idx: &[usize],
    methods: &[(String, MeshMethod)],
    face: &FaceModel,
    focal_box: f64,
) -> Result<MeshEvaluation> {
    let fitter = LandmarkFitter::new(face.clone(), &FitParams::new())?;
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
    let bar = crate::progress::bar(idx.len() as u64, "mesh errors");
    let scores: Vec<Vec<MeshScores>> = idx
        .par_iter()
        .map(|&i| -> Result<Vec<MeshScores>> {
            let s = &ds.samples[i];
            let truth = truth_of(s, face)?;
            let img = crate::io::load_gray(&s.image_path)?;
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
                .map(|(name, m)| -> Result<MeshScores> {
                    let (shape, rotation, mesh): (Shape, Rotation3<f32>, Vec<[f32; 3]>) = match m {
                        MeshMethod::Scdm(d) => {
                            let fit = d.detect(&img, &s.bbox)?;
                            // Camera space; the metric centres both meshes, so `t` drops out.
                            let mesh = d.mesh(face, &fit)?;
                            (fit.shape, fit.pose.rotation, mesh)
                        }
                        MeshMethod::Fitted(_) | MeshMethod::Oracle => {
                            let shape = match m {
                                MeshMethod::Fitted(d) => d.detect(&img, &s.bbox)?,
                                _ => s.shape.clone(),
                            };
                            let fit = fit_single_image(&fitter, &shape, &cam)
                                .map_err(|e| sample_error(s, format!("{name}: fitting: {e}")))?;
                            let pose = fit.face3d_pose();
                            let u: Vec<f32> = fit.identity.iter().map(|&v| v as f32).collect();
                            let e: Vec<f32> = fit.expression.iter().map(|&v| v as f32).collect();
                            (shape, pose.rotation, rotated_mesh(face, &u, &e, &pose.rotation))
                        }
                    };
                    Ok(MeshScores {
                        nme: nme.landmark_error(&s.shape, &shape)?.nme,
                        mesh: centred_mesh_error(&truth.mesh, &mesh, &left_eye, &right_eye)?,
                        rotation_deg: crate::model::scdm::rotation_vector(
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
    Ok(MeshEvaluation {
        faces: idx.to_vec(),
        methods: methods.iter().map(|(n, _)| n.clone()).collect(),
        scores,
        focal_box,
    })
}

impl MeshEvaluation {
    /// Per method and subset (common, challenging, full): faces, mean landmark NME, mean and
    /// median mesh error, mean rotation error.
    pub fn table(&self, ds: &Dataset) -> Table {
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
        let in_subset = |name: &str, k: usize| ds.samples[self.faces[k]].subsets.iter().any(|s| s == name);
        for (mi, name) in self.methods.iter().enumerate() {
            for subset in ["common", "challenging", "full"] {
                let rows: Vec<MeshScores> = (0..self.faces.len())
                    .filter(|&k| in_subset(subset, k))
                    .map(|k| self.scores[k][mi])
                    .collect();
                if rows.is_empty() {
                    continue;
                }
                let mean = |f: fn(&MeshScores) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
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
            }
        }
        table
    }

    /// Writes `mesh.md`, `mesh.csv`, `mesh.json`, `per_image.csv` and `mesh_ced.{png,svg}` to
    /// `out`; returns the Markdown.
    pub fn write(&self, out: &Path, ds: &Dataset) -> Result<String> {
        let table = self.table(ds);
        crate::io::create_dir_all(out)?;
        let md = format!(
            "# {}\n\nDataset `{}`, {} faces with 3D ground truth. Mesh error: mean distance between \
             corresponding vertices of the centred meshes (camera orientation), divided by the true 3D \
             inter-pupil distance. 2D methods are fitted under a nominal camera of focal {:.2} face-box \
             sides, the one SCDM assumes.\n\n{}\n",
            table.title,
            ds.root.display(),
            self.faces.len(),
            self.focal_box,
            table.to_markdown()
        );
        write_atomic_bytes(out.join("mesh.md"), md.as_bytes())?;
        write_atomic_bytes(out.join("mesh.csv"), table.to_csv().as_bytes())?;
        let json = serde_json::to_string_pretty(&table.to_json()).map_err(|e| Error::ModelFile {
            path: out.join("mesh.json"),
            msg: e.to_string(),
        })?;
        write_atomic_bytes(out.join("mesh.json"), json.as_bytes())?;
        write_atomic(out.join("per_image.csv"), |w| {
            let mut csv = csv::Writer::from_writer(w);
            csv.write_record([
                "key",
                "method",
                "landmark_nme",
                "mesh_error",
                "rotation_error_deg",
            ])?;
            for (k, &i) in self.faces.iter().enumerate() {
                for (mi, name) in self.methods.iter().enumerate() {
                    let s = self.scores[k][mi];
                    csv.write_record([
                        ds.samples[i].key.clone(),
                        name.clone(),
                        s.nme.to_string(),
                        s.mesh.to_string(),
                        s.rotation_deg.to_string(),
                    ])?;
                }
            }
            csv.flush()
        })?;
        self.plot(out, ds)?;
        Ok(md)
    }

    /// The mesh-error CED of the full set. Errors are fractions (the plot shows percent); the
    /// axis ends where 95 % of every method's faces are, in 5 % steps, so one wild face does
    /// not squash the curves.
    fn plot(&self, out: &Path, ds: &Dataset) -> Result<()> {
        let n = self.methods.len();
        let p95 = (0..n)
            .map(|mi| {
                let mut e: Vec<f64> = self.scores.iter().map(|s| s[mi].mesh).collect();
                e.sort_by(f64::total_cmp);
                e[(e.len() * 95 / 100).min(e.len() - 1)]
            })
            .fold(0.0f64, f64::max);
        let full: Vec<usize> = (0..self.faces.len())
            .filter(|&k| ds.samples[self.faces[k]].subsets.iter().any(|s| s == "full"))
            .collect();
        let curves = (0..n)
            .filter(|_| !full.is_empty())
            .map(|mi| {
                let mut mesh: Vec<f64> = full.iter().map(|&k| self.scores[k][mi].mesh).collect();
                let mean = mesh.iter().sum::<f64>() / mesh.len() as f64;
                mesh.sort_by(f64::total_cmp);
                CedCurve {
                    label: format!("{} (mean {:.2}%)", self.methods[mi], 100.0 * mean),
                    steps: Ced::new(&mesh).steps(),
                }
            })
            .collect();
        CedPlot {
            title: "Mesh error CED (full set)".into(),
            x_label: "mesh error (% of 3D inter-pupil distance)".into(),
            x_max: ((p95 / 0.05).ceil() * 0.05).clamp(0.05, 2.0),
            threshold: None,
            curves,
        }
        .write(out, "mesh_ced")
    }
}
