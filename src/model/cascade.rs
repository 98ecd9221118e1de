//! The fitted cascade of a (G)SDM detector and its model-file layout: per stage an optional
//! feature basis, the descent domain rule and one linear descent map per domain (plus the
//! stage's global map).
//!
//! A stage maps the feature residual `dphi = phi_mean* - phi_k` to a shape increment in the
//! mean-shape (canonical) frame, `dx = R_d dphi + b_d` (thesis Eq. 3.3), where `d` is the
//! descent domain chosen from features alone. The increment is mapped back to the image with
//! the inverse of the similarity the feature extractor returned.

use crate::features::{FaceCrop, HogParams};
use crate::model::domain::{DomainRule, PartitionKind};
use crate::model::file::{ModelFile, ModelFileWriter};
use crate::model::linear::{LinearMap, Projection};
use crate::scheme::LandmarkScheme;
use crate::shape::{Shape, Similarity2};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One cascade stage.
#[derive(Clone, Debug, PartialEq)]
pub struct CascadeStage {
    /// Reduces the raw feature residual before the rule and the maps (shared per-stage basis).
    pub projection: Option<Projection>,
    pub rule: DomainRule,
    /// Trained on all samples of the stage; used for empty or tiny domains.
    pub global: LinearMap,
    /// One map per domain; `None` where the domain fell back to `global`.
    pub domains: Vec<Option<LinearMap>>,
}

/// Scratch buffers for applying stages without allocating per face.
#[derive(Clone, Debug, Default)]
pub struct StageScratch {
    dphi: Vec<f32>,
    reduced: Vec<f32>,
    estimate: Vec<f32>,
    pub dx: Vec<f32>,
}

impl CascadeStage {
    /// Dimension of the residual the rule and the maps act on.
    pub fn reduced_dim(&self) -> usize {
        self.global.d_in
    }

    /// The residual the rule and the maps see: the raw one through the stage basis, if any.
    pub fn reduce(&self, dphi: &[f32], out: &mut Vec<f32>) {
        match &self.projection {
            Some(p) => {
                out.resize(p.rows, 0.0);
                p.apply(dphi, out);
            }
            None => {
                out.clear();
                out.extend_from_slice(dphi);
            }
        }
    }

    /// The descent domain of a reduced residual `z`.
    pub fn domain_reduced(&self, z: &[f32], estimate: &mut Vec<f32>) -> usize {
        if self.rule.needs_shape_estimate() {
            estimate.resize(self.global.d_out, 0.0);
            self.global.apply(z, estimate);
        }
        self.rule.domain_of(z, estimate)
    }

    /// The map used for domain `d` (the global one where the domain fell back).
    pub fn map_of(&self, d: usize) -> &LinearMap {
        self.domains
            .get(d)
            .and_then(|m| m.as_ref())
            .unwrap_or(&self.global)
    }

    /// The canonical-frame increment of a reduced residual into `dx`; returns the domain used.
    pub fn increment_reduced(&self, z: &[f32], dx: &mut Vec<f32>, estimate: &mut Vec<f32>) -> usize {
        let d = self.domain_reduced(z, estimate);
        let map = self.map_of(d);
        dx.resize(map.d_out, 0.0);
        map.apply(z, dx);
        d
    }

    /// `shape += T^-1 (R_d (phi_star - phi) + b_d)`, where `to_canonical` maps the image to the
    /// mean-shape frame. Returns the domain used.
    pub fn update(
        &self,
        phi: &[f32],
        phi_star: &[f32],
        to_canonical: &Similarity2,
        shape: &mut Shape,
        scratch: &mut StageScratch,
    ) -> usize {
        scratch.dphi.clear();
        scratch.dphi.extend(phi_star.iter().zip(phi).map(|(a, b)| a - b));
        let mut z = std::mem::take(&mut scratch.reduced);
        self.reduce(&scratch.dphi, &mut z);
        let d = self.increment_reduced(&z, &mut scratch.dx, &mut scratch.estimate);
        scratch.reduced = z;
        apply_canonical_increment(shape, &scratch.dx, to_canonical);
        d
    }
}

/// Adds a canonical-frame increment to an image-frame shape.
pub fn apply_canonical_increment(shape: &mut Shape, dx: &[f32], to_canonical: &Similarity2) {
    let back = to_canonical.inverse();
    for (p, d) in shape.as_flat_mut().chunks_exact_mut(2).zip(dx.chunks_exact(2)) {
        let v = back.apply_linear([d[0], d[1]]);
        p[0] += v[0];
        p[1] += v[1];
    }
}

/// The regression part of a detector: the stages and the mean ground-truth feature.
#[derive(Clone, Debug, PartialEq)]
pub struct Cascade {
    /// `phi_mean*`, the mean feature at the ground-truth shapes (thesis Eq. 3.3): one that every
    /// stage shares, or one per stage where the stages sample at their own scales
    /// (`HogParams::stage_scales`).
    pub phi_star: Vec<Vec<f32>>,
    pub stages: Vec<CascadeStage>,
}

impl Cascade {
    /// The mean feature at the truth that stage `k`'s residual is taken against.
    pub fn phi_star(&self, k: usize) -> &[f32] {
        &self.phi_star[k.min(self.phi_star.len().saturating_sub(1))]
    }
}

/// Per-domain bookkeeping kept with the model, for reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageSummary {
    pub domain_sizes: Vec<usize>,
    pub fallback: Vec<bool>,
    pub canonical_correlations: Vec<f64>,
    pub train_nme_mean: f64,
    pub train_nme_median: f64,
    pub train_nme_std: f64,
    /// A run fact, not stored in the model (so a retrain reproduces its bytes).
    #[serde(skip)]
    pub seconds: f64,
}

/// A fitted (G)SDM landmark detector: everything inference needs.
#[derive(Clone, Debug, PartialEq)]
pub struct CascadeModel {
    /// "sdm", "gsdm-pca" or "gsdm-sc".
    pub kind: String,
    pub scheme: LandmarkScheme,
    /// The mean training shape in the box frame (`train::perturb::box_frame`): the initial shape.
    pub mean_in_box: Shape,
    pub hog: HogParams,
    pub crop: FaceCrop,
    pub cascade: Cascade,
    /// Resolved training config, data summary and per-stage training logs.
    pub info: serde_json::Value,
}

/// One named array of a model file, f16-eligible or kept in f32.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedArray {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
    /// Large weight arrays, stored in f16 unless f32 is asked for.
    pub compressible: bool,
}

/// The layout header of a cascade in the model file's metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CascadeLayout {
    pub scheme: LandmarkScheme,
    pub hog: HogParams,
    pub crop: FaceCrop,
    pub stages: Vec<StageLayout>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageLayout {
    pub rule: PartitionKind,
    pub components: usize,
    pub projected: bool,
    /// Which domains have their own map.
    pub domains: Vec<bool>,
}

impl CascadeModel {
    /// How far right of the pixel centre the training annotations sit (image pixels; the
    /// training config's `dataset.annotation_dx`, 0 where the model does not record one): what
    /// a horizontal flip of the face must keep.
    pub fn annotation_dx(&self) -> f32 {
        self.info
            .pointer("/training/config/dataset/annotation_dx")
            .and_then(|v| v.as_f64())
            .unwrap_or(0.0) as f32
    }

    /// The layout header and the arrays, in a fixed order (see `from_parts`).
    pub fn to_parts(&self) -> (CascadeLayout, Vec<NamedArray>) {
        let mut arrays = vec![];
        let mut push = |name: String, shape: Vec<usize>, data: &[f32], compressible: bool| {
            arrays.push(NamedArray {
                name,
                shape,
                data: data.to_vec(),
                compressible,
            })
        };
        push(
            "mean_in_box".into(),
            vec![self.mean_in_box.len(), 2],
            self.mean_in_box.as_flat(),
            false,
        );
        // One shared feature keeps the layout of files without per-stage scales.
        let phi = &self.cascade.phi_star;
        let d = phi.first().map_or(0, Vec::len);
        let phi_shape = if phi.len() == 1 {
            vec![d]
        } else {
            vec![phi.len(), d]
        };
        push("phi_star".into(), phi_shape, &phi.concat(), false);
        let mut stages = vec![];
        for (k, st) in self.cascade.stages.iter().enumerate() {
            let pre = format!("stage{k}");
            if let Some(p) = &st.projection {
                push(format!("{pre}.basis"), vec![p.rows, p.d_in], &p.basis, true);
            }
            let mut map = |name: String, m: &LinearMap| {
                push(format!("{name}.w"), vec![m.d_out, m.d_in], &m.w, true);
                push(format!("{name}.b"), vec![m.d_out], &m.b, false);
            };
            map(format!("{pre}.global"), &st.global);
            for (d, m) in st.domains.iter().enumerate() {
                if let Some(m) = m {
                    map(format!("{pre}.domain{d}"), m);
                }
            }
            let components = match &st.rule {
                DomainRule::Single => 0,
                DomainRule::SignCorrelation { mean, inv_std, p, r } => {
                    push(format!("{pre}.sc.mean"), vec![mean.len()], mean, false);
                    push(format!("{pre}.sc.inv_std"), vec![inv_std.len()], inv_std, false);
                    push(format!("{pre}.sc.p"), vec![*r, mean.len()], p, false);
                    *r
                }
                DomainRule::Pca {
                    shape_mean,
                    shape_pcs,
                    feature_mean,
                    feature_pc,
                } => {
                    push(
                        format!("{pre}.pca.shape_mean"),
                        vec![shape_mean.len()],
                        shape_mean,
                        false,
                    );
                    push(
                        format!("{pre}.pca.shape_pcs"),
                        vec![2, shape_mean.len()],
                        shape_pcs,
                        false,
                    );
                    push(
                        format!("{pre}.pca.feature_mean"),
                        vec![feature_mean.len()],
                        feature_mean,
                        false,
                    );
                    push(
                        format!("{pre}.pca.feature_pc"),
                        vec![feature_pc.len()],
                        feature_pc,
                        false,
                    );
                    3
                }
            };
            stages.push(StageLayout {
                rule: st.rule.kind(),
                components,
                projected: st.projection.is_some(),
                domains: st.domains.iter().map(|m| m.is_some()).collect(),
            });
        }
        let layout = CascadeLayout {
            scheme: self.scheme.clone(),
            hog: self.hog.clone(),
            crop: self.crop,
            stages,
        };
        (layout, arrays)
    }

    /// Rebuilds a model from its layout and an array lookup (`get(name)` -> shape, values).
    pub fn from_parts(
        kind: &str,
        layout: CascadeLayout,
        info: serde_json::Value,
        mut get: impl FnMut(&str) -> Result<(Vec<usize>, Vec<f32>)>,
    ) -> Result<CascadeModel> {
        layout.scheme.check()?;
        layout.hog.check_stages(layout.stages.len())?;
        let (phi_shape, phi_all) = get("phi_star")?;
        let per_stage = !layout.hog.stage_scales.is_empty();
        let phi_rows = if per_stage { layout.stages.len() } else { 1 };
        let got_rows = if phi_shape.len() == 2 { phi_shape[0] } else { 1 };
        if got_rows != phi_rows || phi_all.len() % phi_rows.max(1) != 0 {
            return Err(Error::Dimension {
                context: "model array `phi_star` (rows: one, or one per stage with stage_scales)".into(),
                expected: phi_rows,
                got: got_rows,
            });
        }
        let d = phi_all.len() / phi_rows.max(1);
        let phi_star: Vec<Vec<f32>> = phi_all.chunks(d.max(1)).map(<[f32]>::to_vec).collect();
        let mut vector = |name: &str, len: Option<usize>| -> Result<Vec<f32>> {
            let (_, v) = get(name)?;
            if let Some(l) = len {
                if v.len() != l {
                    return Err(Error::Dimension {
                        context: format!("model array `{name}`"),
                        expected: l,
                        got: v.len(),
                    });
                }
            }
            Ok(v)
        };
        let coords = 2 * layout.scheme.n_points;
        let mean = vector("mean_in_box", Some(coords))?;
        let mut stages = vec![];
        for (k, sl) in layout.stages.iter().enumerate() {
            let pre = format!("stage{k}");
            let projection = if sl.projected {
                let basis = vector(&format!("{pre}.basis"), None)?;
                let rows = basis.len() / d.max(1);
                if rows * d != basis.len() {
                    return Err(Error::Dimension {
                        context: format!("model array `{pre}.basis`"),
                        expected: d,
                        got: basis.len(),
                    });
                }
                Some(Projection { d_in: d, rows, basis })
            } else {
                None
            };
            // The dimension the rule and the maps act on.
            let reduced = projection.as_ref().map_or(d, |p| p.rows);
            let mut map = |name: String| -> Result<LinearMap> {
                let w = vector(&format!("{name}.w"), Some(coords * reduced))?;
                let b = vector(&format!("{name}.b"), Some(coords))?;
                LinearMap::new(reduced, coords, w, b)
            };
            let global = map(format!("{pre}.global"))?;
            let mut domains = vec![];
            for (dd, &has) in sl.domains.iter().enumerate() {
                domains.push(if has {
                    Some(map(format!("{pre}.domain{dd}"))?)
                } else {
                    None
                });
            }
            let rule = match sl.rule {
                PartitionKind::None => DomainRule::Single,
                PartitionKind::SignCorrelation => {
                    let r = sl.components;
                    DomainRule::SignCorrelation {
                        mean: vector(&format!("{pre}.sc.mean"), Some(reduced))?,
                        inv_std: vector(&format!("{pre}.sc.inv_std"), Some(reduced))?,
                        p: vector(&format!("{pre}.sc.p"), Some(r * reduced))?,
                        r,
                    }
                }
                PartitionKind::Pca => DomainRule::Pca {
                    shape_mean: vector(&format!("{pre}.pca.shape_mean"), Some(coords))?,
                    shape_pcs: vector(&format!("{pre}.pca.shape_pcs"), Some(2 * coords))?,
                    feature_mean: vector(&format!("{pre}.pca.feature_mean"), Some(reduced))?,
                    feature_pc: vector(&format!("{pre}.pca.feature_pc"), Some(reduced))?,
                },
            };
            if domains.len() != rule.domain_count() {
                return Err(Error::Dimension {
                    context: format!("{pre} domains"),
                    expected: rule.domain_count(),
                    got: domains.len(),
                });
            }
            stages.push(CascadeStage {
                projection,
                rule,
                global,
                domains,
            });
        }
        let mean_in_box =
            Shape::from_flat(mean).ok_or_else(|| Error::invalid("mean_in_box", "odd", "coordinates"))?;
        Ok(CascadeModel {
            kind: kind.to_string(),
            scheme: layout.scheme,
            mean_in_box,
            hog: layout.hog,
            crop: layout.crop,
            cascade: Cascade { phi_star, stages },
            info,
        })
    }
}

/// Writes a model through the model-file container: metadata `{"layout": ..., "info": ...}`,
/// weight arrays in f16 unless `full_precision`, small vectors always f32. Returns the bytes.
pub fn write_model(model: &CascadeModel, path: &Path, full_precision: bool) -> Result<u64> {
    let (layout, arrays) = model.to_parts();
    let layout_json = serde_json::to_value(&layout).map_err(|e| Error::ModelFile {
        path: path.to_path_buf(),
        msg: format!("layout: {e}"),
    })?;
    let meta = serde_json::json!({ "layout": layout_json, "info": model.info });
    let mut w = ModelFileWriter::new(&model.kind, meta);
    for a in &arrays {
        if a.compressible && !full_precision {
            w.add_f16(&a.name, &a.shape, &a.data)?;
        } else {
            w.add_f32(&a.name, &a.shape, &a.data)?;
        }
    }
    let bytes = w.to_bytes()?;
    w.write(path)?;
    Ok(bytes.len() as u64)
}

/// The kinds of cascade model files.
pub const CASCADE_KINDS: [&str; 3] = [
    PartitionKind::None.model_kind(),
    PartitionKind::Pca.model_kind(),
    PartitionKind::SignCorrelation.model_kind(),
];

/// Reads a model written by [`write_model`].
pub fn read_model(path: &Path) -> Result<CascadeModel> {
    let file = ModelFile::read(path)?;
    if !CASCADE_KINDS.contains(&file.kind()) {
        return Err(Error::ModelFile {
            path: path.to_path_buf(),
            msg: format!(
                "kind `{}` is not a landmark cascade (expected one of {CASCADE_KINDS:?})",
                file.kind()
            ),
        });
    }
    let meta = file.metadata();
    let layout: CascadeLayout = serde_json::from_value(meta.get("layout").cloned().unwrap_or_default())
        .map_err(|e| Error::ModelFile {
            path: path.to_path_buf(),
            msg: format!("metadata key `layout`: {e}"),
        })?;
    let info = meta.get("info").cloned().unwrap_or_default();
    CascadeModel::from_parts(file.kind(), layout, info, |name| file.array_f32(name))
        .map_err(|e| match e {
            Error::ModelFile { .. } => e,
            other => Error::ModelFile {
                path: path.to_path_buf(),
                msg: other.to_string(),
            },
        })
        .and_then(|model| super::validate::validated(&file, model))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_increment_is_mapped_back_through_the_inverse_similarity() {
        let t = Similarity2::from_parts(0.5, 0.3, 4.0, -2.0);
        let mut s = Shape::from_points(&[[10.0, 20.0]]);
        apply_canonical_increment(&mut s, &[1.0, 0.0], &t);
        let v = t.inverse().apply_linear([1.0, 0.0]);
        assert!((s.point(0)[0] - 10.0 - v[0]).abs() < 1e-5);
        assert!((s.point(0)[1] - 20.0 - v[1]).abs() < 1e-5);
        // A canonical unit step is 1/scale pixels in the image.
        assert!((v[0].hypot(v[1]) - 2.0).abs() < 1e-5);
    }
}
