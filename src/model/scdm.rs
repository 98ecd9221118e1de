//! SCDM, the supervised coordinate descent method with a 3D bilinear model (thesis Sec. 3.2.1):
//! the fitted model, the parameters it descends over, and its file layout.
//!
//! The parameters `P = {M, D, e, u}` live in the model's face crop seen through a nominal
//! pinhole camera (focal `focal` crop pixels, principal point at the crop centre): the crop is
//! a scale-and-shift of the image, so the same rotation and translation hold in the image with
//! the focal divided by the crop scale. The translation is stored as the projection of the head
//! origin (`centre`, pixels) and `ln t_z`, which the image features predict more linearly than
//! metric `t`.

use super::file::{ModelFile, ModelFileWriter};
use super::linear::{LinearMap, Projection};
use crate::face3d::{
    BilinearCore, Blendshapes, Camera, ContourRows, LandmarkMap, LandmarkModel, Pose, Tensor3,
};
use crate::features::FaceCrop;
use crate::features::HogParams;
use crate::scheme::LandmarkScheme;
use crate::shape::{Shape, Similarity2};
use crate::{Error, Result};
use nalgebra::{DMatrix, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const SCDM_KIND: &str = "scdm";

/// The coordinate blocks of `P`, in the order every stage updates them (Eq. 3.23).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Block {
    /// `M = {R, t}`: rotation vector (3), projected centre (2), log depth (1).
    Pose,
    /// `D`: one 2D displacement per landmark (Eq. 3.17).
    Displacement,
    /// `e`: expression coefficients of the bilinear core.
    Expression,
    /// `u`: identity coefficients of the bilinear core.
    Identity,
}

impl Block {
    pub const ALL: [Block; 4] = [
        Block::Pose,
        Block::Displacement,
        Block::Expression,
        Block::Identity,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Block::Pose => "pose",
            Block::Displacement => "displacement",
            Block::Expression => "expression",
            Block::Identity => "identity",
        }
    }

    /// An increment of this block seen in the mean-shape frame of the features.
    ///
    /// The HOG is extracted after the similarity `t` (image -> mean shape) removes in-plane
    /// rotation and scale, so the maps must predict increments in that frame too: pixel vectors
    /// (centre shift, displacements) go through `t`'s linear part, and the rotation increment,
    /// an axis in camera coordinates, turns with `t`'s angle about the optical axis. Depth ratio,
    /// expression and identity do not depend on the frame.
    pub fn to_canonical(self, delta: &mut [f32], t: &Similarity2) {
        self.turn(delta, t, false);
    }

    /// The inverse of [`to_canonical`](Self::to_canonical).
    pub fn from_canonical(self, delta: &mut [f32], t: &Similarity2) {
        self.turn(delta, t, true);
    }

    fn turn(self, delta: &mut [f32], t: &Similarity2, inverse: bool) {
        let lin = if inverse { t.inverse() } else { *t };
        let rot = Similarity2::from_parts(1.0, lin.angle(), 0.0, 0.0);
        let map = |v: &mut [f32], by: &Similarity2| {
            let w = by.apply_linear([v[0], v[1]]);
            v[0] = w[0];
            v[1] = w[1];
        };
        match self {
            Block::Pose => {
                map(&mut delta[0..2], &rot);
                map(&mut delta[3..5], &lin);
            }
            Block::Displacement => delta.chunks_exact_mut(2).for_each(|v| map(v, &lin)),
            Block::Expression | Block::Identity => {}
        }
    }
}

/// `P = {M, D, e, u}` in the crop frame (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct FaceParams {
    /// Rotation vector (axis times angle, radians) of `R`.
    pub rotation: [f32; 3],
    /// Projection of the model origin, crop pixels.
    pub centre: [f32; 2],
    /// `ln t_z`.
    pub log_depth: f32,
    /// `D`, interleaved x, y per landmark, crop pixels.
    pub displacement: Vec<f32>,
    pub expression: Vec<f32>,
    pub identity: Vec<f32>,
}

impl FaceParams {
    pub fn block_len(&self, b: Block) -> usize {
        match b {
            Block::Pose => 6,
            Block::Displacement => self.displacement.len(),
            Block::Expression => self.expression.len(),
            Block::Identity => self.identity.len(),
        }
    }

    pub fn rotation_matrix(&self) -> Rotation3<f32> {
        let r = self.rotation;
        Rotation3::from_scaled_axis(Vector3::new(r[0], r[1], r[2]))
    }

    /// `target ⊖ self` on block `b`: the regression target `ΔP_b = P*_b - P_b` (Eq. 3.24). The
    /// rotation part is the left increment `log(R* R^T)`, so that `R* = exp(Δ) R`.
    pub fn difference(&self, target: &FaceParams, b: Block) -> Vec<f32> {
        match b {
            Block::Pose => {
                let d = rotation_vector(&(target.rotation_matrix() * self.rotation_matrix().inverse()));
                vec![
                    d.x,
                    d.y,
                    d.z,
                    target.centre[0] - self.centre[0],
                    target.centre[1] - self.centre[1],
                    target.log_depth - self.log_depth,
                ]
            }
            Block::Displacement => sub(&target.displacement, &self.displacement),
            Block::Expression => sub(&target.expression, &self.expression),
            Block::Identity => sub(&target.identity, &self.identity),
        }
    }

    /// `self ⊕ delta` on block `b`, the inverse of [`difference`](Self::difference).
    pub fn apply(&mut self, b: Block, delta: &[f32]) {
        match b {
            Block::Pose => {
                let w = Rotation3::from_scaled_axis(Vector3::new(delta[0], delta[1], delta[2]));
                let r = rotation_vector(&(w * self.rotation_matrix()));
                self.rotation = [r.x, r.y, r.z];
                self.centre[0] += delta[3];
                self.centre[1] += delta[4];
                self.log_depth += delta[5];
            }
            Block::Displacement => add(&mut self.displacement, delta),
            Block::Expression => add(&mut self.expression, delta),
            Block::Identity => add(&mut self.identity, delta),
        }
    }

    /// The flat layout stored in model files: rotation, centre, log depth, D, e, u.
    pub fn to_flat(&self) -> Vec<f32> {
        let mut v = vec![];
        v.extend_from_slice(&self.rotation);
        v.extend_from_slice(&self.centre);
        v.push(self.log_depth);
        v.extend_from_slice(&self.displacement);
        v.extend_from_slice(&self.expression);
        v.extend_from_slice(&self.identity);
        v
    }

    pub fn from_flat(v: &[f32], n_landmarks: usize, n_exp: usize, n_id: usize) -> Result<FaceParams> {
        let n = 6 + 2 * n_landmarks + n_exp + n_id;
        if v.len() != n {
            return Err(Error::Dimension {
                context: "SCDM parameter vector".into(),
                expected: n,
                got: v.len(),
            });
        }
        let (d0, e0) = (6, 6 + 2 * n_landmarks);
        Ok(FaceParams {
            rotation: [v[0], v[1], v[2]],
            centre: [v[3], v[4]],
            log_depth: v[5],
            displacement: v[d0..e0].to_vec(),
            expression: v[e0..e0 + n_exp].to_vec(),
            identity: v[e0 + n_exp..].to_vec(),
        })
    }

    /// The mean of parameter sets: arithmetic on every block, the rotation averaged by its
    /// rotation vectors (adequate for the spread of head poses around frontal).
    pub fn mean(all: &[FaceParams]) -> Result<FaceParams> {
        let first = all
            .first()
            .ok_or_else(|| Error::numerical("SCDM mean parameters", "no training targets"))?;
        let (l, ne, ni) = (
            first.displacement.len() / 2,
            first.expression.len(),
            first.identity.len(),
        );
        let mut acc = vec![0.0f64; 6 + 2 * l + ne + ni];
        for p in all {
            let f = p.to_flat();
            if f.len() != acc.len() {
                return Err(Error::Dimension {
                    context: "SCDM training targets".into(),
                    expected: acc.len(),
                    got: f.len(),
                });
            }
            acc.iter_mut().zip(&f).for_each(|(a, &v)| *a += v as f64);
        }
        let mean: Vec<f32> = acc.iter().map(|a| (a / all.len() as f64) as f32).collect();
        FaceParams::from_flat(&mean, l, ne, ni)
    }
}

/// The rotation vector of `r`, by way of the quaternion: `Rotation3::scaled_axis` takes the
/// `acos` of the trace, which is NaN in f32 when `r` is within rounding of the identity.
pub fn rotation_vector(r: &Rotation3<f32>) -> Vector3<f32> {
    UnitQuaternion::from_rotation_matrix(r).scaled_axis()
}

fn sub(a: &[f32], b: &[f32]) -> Vec<f32> {
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

fn add(a: &mut [f32], d: &[f32]) {
    a.iter_mut().zip(d).for_each(|(x, y)| *x += y);
}

/// The bilinear model restricted to the landmark vertices and the nominal crop camera: what
/// turns parameters into landmarks, `s(P)` (Eq. 3.17).
#[derive(Clone, Debug, PartialEq)]
pub struct ScdmGeometry {
    pub landmarks: LandmarkModel,
    /// Nominal focal length, crop pixels.
    pub focal: f32,
    /// Crop side, pixels (the principal point is its centre).
    pub side: usize,
}

impl ScdmGeometry {
    pub fn camera(&self) -> Camera {
        Camera::pinhole(self.focal, self.side as u32, self.side as u32)
    }

    pub fn n_landmarks(&self) -> usize {
        self.landmarks.map.n_landmarks
    }

    pub fn n_id(&self) -> usize {
        self.landmarks.core.n_id()
    }

    pub fn n_exp(&self) -> usize {
        self.landmarks.core.n_exp()
    }

    /// `{R, t}` with `t` recovered from the projected centre and the log depth.
    pub fn pose(&self, p: &FaceParams) -> Pose {
        let cam = self.camera();
        let z = p.log_depth.exp();
        let t = Vector3::new(
            (p.centre[0] - cam.cx) * z / cam.fx,
            (p.centre[1] - cam.cy) * z / cam.fy,
            z,
        );
        Pose::new(p.rotation_matrix(), t)
    }

    /// The pose block of `P` for a rotation and a camera-space translation (`t_z > 0`).
    pub fn pose_params(&self, rotation: &Rotation3<f32>, t: &Vector3<f32>) -> ([f32; 3], [f32; 2], f32) {
        let cam = self.camera();
        let r = rotation_vector(rotation);
        (
            [r.x, r.y, r.z],
            [cam.fx * t.x / t.z + cam.cx, cam.fy * t.y / t.z + cam.cy],
            t.z.ln(),
        )
    }

    /// `C ×2 u` over the landmark vertices (Eq. 4.1): recomputed only when `u` changes.
    pub fn person(&self, u: &[f32]) -> Blendshapes {
        self.landmarks.core.expression_blendshapes(u)
    }

    /// Model-space landmark-vertex positions of the person wearing expression `e`.
    pub fn positions(&self, person: &Blendshapes, e: &[f32]) -> Vec<[f32; 3]> {
        person.apply(e)
    }

    /// The projected landmark vertices without `D`, contour landmarks re-associated to the
    /// silhouette under the current pose (Fig. 4.1); also returns the subset indices used.
    pub fn projected(&self, p: &FaceParams, positions: &[[f32; 3]]) -> (Shape, Vec<usize>) {
        let pose = self.pose(p);
        let cam = self.camera();
        let idx = self.landmarks.landmark_indices(positions, &pose, &cam);
        let pts: Vec<[f32; 2]> = idx.iter().map(|&k| pose.project(&cam, positions[k])).collect();
        (Shape::from_points(&pts), idx)
    }

    /// `s(P)`, Eq. 3.17: projection of the associated vertices plus the displacements.
    pub fn shape(&self, p: &FaceParams, positions: &[[f32; 3]]) -> Shape {
        let (mut s, _) = self.projected(p, positions);
        add(s.as_flat_mut(), &p.displacement);
        s
    }
}

/// One cascade stage: a PCA basis of the feature residual shared by the four coordinate steps,
/// and one ridge map per block, `ΔP_b = W_b z + b_b` (Eq. 3.23), per descent domain.
#[derive(Clone, Debug, PartialEq)]
pub struct ScdmStage {
    pub projection: Projection,
    /// `domains[d]` holds domain `d`'s maps in [`Block::ALL`] order. One domain, or two split
    /// by the sign of the yaw of the parameters entering the stage (see [`ScdmStage::domain_of`]).
    pub domains: Vec<Vec<LinearMap>>,
}

impl ScdmStage {
    /// The descent domain of parameters `p`: with two domains, whether the head, as SCDM has
    /// estimated it so far, is turned to image-right. GSDM must infer the domain from features;
    /// SCDM carries the pose, so the yaw sign is read off its own estimate.
    pub fn domain_of(&self, p: &FaceParams) -> usize {
        yaw_domain(self.domains.len(), p)
    }
}

/// The domain of `p` among `n_domains` (1, or 2 split by the yaw sign).
pub fn yaw_domain(n_domains: usize, p: &FaceParams) -> usize {
    if n_domains < 2 {
        return 0;
    }
    usize::from(yaw_deg(p) > 0.0)
}

/// The yaw of `p`'s rotation, degrees (`Pose::euler` convention).
pub fn yaw_deg(p: &FaceParams) -> f32 {
    Pose::new(p.rotation_matrix(), Vector3::zeros()).euler().0
}

/// A fitted SCDM: everything its runtime needs.
#[derive(Clone, Debug, PartialEq)]
pub struct ScdmModel {
    pub scheme: LandmarkScheme,
    pub hog: HogParams,
    pub crop: FaceCrop,
    pub geometry: ScdmGeometry,
    /// `P̄*`, the mean training parameters: every detection starts here.
    pub mean: FaceParams,
    /// `Φ̄*`, the mean feature at the true landmarks.
    pub phi_star: Vec<f32>,
    pub stages: Vec<ScdmStage>,
    /// Training log (config, per-stage errors, timings).
    pub info: serde_json::Value,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScdmLayout {
    scheme: LandmarkScheme,
    hog: HogParams,
    crop: FaceCrop,
    focal: f32,
    n_landmarks: usize,
    n_id: usize,
    n_exp: usize,
    /// The landmark-vertex subset: full-mesh vertex of each subset index.
    vertices: Vec<usize>,
    /// (landmark, subset index) of the fixed landmarks.
    inner: Vec<(usize, usize)>,
    contour_landmarks: Vec<usize>,
    /// Subset indices of each contour row, top to bottom.
    contour_rows: Vec<Vec<usize>>,
    /// Descent domains of each stage.
    domains: Vec<usize>,
    feature_components: usize,
}

impl ScdmModel {
    /// The whole-mesh vertex of every landmark for the fitted parameters (for mesh output).
    pub fn full_mesh_vertices(&self, subset: &[usize]) -> Vec<usize> {
        subset
            .iter()
            .map(|&k| self.geometry.landmarks.vertices[k])
            .collect()
    }

    /// Writes the model (temporary file + rename); basis and maps in f16 unless
    /// `full_precision`. Returns the file size.
    pub fn write(&self, path: &Path, full_precision: bool) -> Result<u64> {
        let g = &self.geometry;
        let lm = &g.landmarks;
        let layout = ScdmLayout {
            scheme: self.scheme.clone(),
            hog: self.hog.clone(),
            crop: self.crop,
            focal: g.focal,
            n_landmarks: g.n_landmarks(),
            n_id: g.n_id(),
            n_exp: g.n_exp(),
            vertices: lm.vertices.clone(),
            inner: lm.map.inner.clone(),
            contour_landmarks: lm.map.contour_landmarks.clone(),
            contour_rows: lm.map.contour_rows.rows.clone(),
            domains: self.stages.iter().map(|s| s.domains.len()).collect(),
            feature_components: self.stages.first().map_or(0, |s| s.projection.rows),
        };
        let meta = serde_json::json!({
            "layout": serde_json::to_value(&layout).map_err(|e| Error::ModelFile {
                path: path.to_path_buf(),
                msg: format!("layout: {e}"),
            })?,
            "info": self.info,
        });
        let mut w = ModelFileWriter::new(SCDM_KIND, meta);
        let weights = |w: &mut ModelFileWriter, name: &str, shape: &[usize], data: &[f32]| {
            if full_precision {
                w.add_f32(name, shape, data).map(|_| ())
            } else {
                w.add_f16(name, shape, data).map(|_| ())
            }
        };
        let c = &lm.core;
        let [n0, n1, n2] = c.core().dims();
        // The core in f16 too: its rounding moves a landmark by about 0.02 mm (tests/train_scdm.rs).
        weights(&mut w, "core", &[n0, n1, n2], c.core().data())?;
        // Factor matrices transposed (one row per knob), as in the face-model file.
        w.add_f32("u_id", &[c.u_id().ncols(), c.u_id().nrows()], c.u_id().as_slice())?;
        w.add_f32(
            "u_exp",
            &[c.u_exp().ncols(), c.u_exp().nrows()],
            c.u_exp().as_slice(),
        )?;
        w.add_f32("sigma_id", &[c.sigma_id().len()], c.sigma_id())?;
        w.add_f32("sigma_exp", &[c.sigma_exp().len()], c.sigma_exp())?;
        let mean = self.mean.to_flat();
        w.add_f32("mean", &[mean.len()], &mean)?;
        w.add_f32("phi_star", &[self.phi_star.len()], &self.phi_star)?;
        for (k, st) in self.stages.iter().enumerate() {
            let p = &st.projection;
            weights(&mut w, &format!("stage{k}.basis"), &[p.rows, p.d_in], &p.basis)?;
            for (d, maps) in st.domains.iter().enumerate() {
                for (b, m) in Block::ALL.iter().zip(maps) {
                    let pre = format!("stage{k}.d{d}.{}", b.name());
                    weights(&mut w, &format!("{pre}.w"), &[m.d_out, m.d_in], &m.w)?;
                    w.add_f32(&format!("{pre}.b"), &[m.d_out], &m.b)?;
                }
            }
        }
        let bytes = w.to_bytes()?.len() as u64;
        w.write(path)?;
        Ok(bytes)
    }

    /// Reads a model written by [`write`](Self::write); every inconsistency is an error naming
    /// the file and the array.
    pub fn read(path: &Path) -> Result<ScdmModel> {
        let file = ModelFile::read(path)?;
        file.expect_kind(SCDM_KIND)?;
        let bad = |msg: String| Error::ModelFile {
            path: path.to_path_buf(),
            msg,
        };
        let meta = file.metadata();
        let l: ScdmLayout = serde_json::from_value(meta.get("layout").cloned().unwrap_or_default())
            .map_err(|e| bad(format!("metadata key `layout`: {e}")))?;
        l.scheme.check().map_err(|e| bad(e.to_string()))?;
        if l.scheme.n_points != l.n_landmarks {
            return Err(bad(format!(
                "scheme has {} points, model {}",
                l.scheme.n_points, l.n_landmarks
            )));
        }
        let array = |name: &str, shape: &[usize]| -> Result<Vec<f32>> {
            let (s, v) = file.array_f32(name)?;
            if s != shape {
                return Err(bad(format!("array `{name}` has shape {s:?}, expected {shape:?}")));
            }
            Ok(v)
        };
        let nv = l.vertices.len();
        let (su_id, _) = file.array_f32("u_id")?;
        let (su_exp, _) = file.array_f32("u_exp")?;
        if su_id.len() != 2 || su_exp.len() != 2 || su_id[0] != l.n_id || su_exp[0] != l.n_exp {
            return Err(bad(format!(
                "factor matrices {su_id:?} / {su_exp:?} disagree with n_id {} / n_exp {}",
                l.n_id, l.n_exp
            )));
        }
        let core = Tensor3::from_vec(
            [3 * nv, l.n_id, l.n_exp],
            array("core", &[3 * nv, l.n_id, l.n_exp])?,
        )
        .map_err(|e| bad(e.to_string()))?;
        let u_id = DMatrix::from_column_slice(su_id[1], su_id[0], &array("u_id", &su_id)?);
        let u_exp = DMatrix::from_column_slice(su_exp[1], su_exp[0], &array("u_exp", &su_exp)?);
        let core = BilinearCore::from_parts(
            core,
            u_id,
            u_exp,
            array("sigma_id", &[su_id[1]])?,
            array("sigma_exp", &[su_exp[1]])?,
        )
        .map_err(|e| bad(e.to_string()))?;
        let map = LandmarkMap {
            inner: l.inner.clone(),
            contour_landmarks: l.contour_landmarks.clone(),
            contour_rows: ContourRows {
                rows: l.contour_rows.clone(),
            },
            n_landmarks: l.n_landmarks,
        };
        map.check(nv).map_err(|e| bad(e.to_string()))?;
        let hog = l.hog.check().map_err(|e| bad(e.to_string()))?;
        let crop = l.crop.check().map_err(|e| bad(e.to_string()))?;
        if !(l.focal.is_finite() && l.focal > 0.0) {
            return Err(bad(format!("focal length {} must be positive", l.focal)));
        }
        let n_p = 6 + 2 * l.n_landmarks + l.n_exp + l.n_id;
        let mean = FaceParams::from_flat(&array("mean", &[n_p])?, l.n_landmarks, l.n_exp, l.n_id)
            .map_err(|e| bad(e.to_string()))?;
        let d = hog.dim(l.n_landmarks);
        let phi_star = array("phi_star", &[d])?;
        let m = l.feature_components;
        let mut stages = vec![];
        for (k, &n_dom) in l.domains.iter().enumerate() {
            if !(1..=2).contains(&n_dom) {
                return Err(bad(format!("stage {k} has {n_dom} descent domains (1 or 2)")));
            }
            let projection = Projection {
                d_in: d,
                rows: m,
                basis: array(&format!("stage{k}.basis"), &[m, d])?,
            };
            let mut domains = vec![];
            for d in 0..n_dom {
                let mut maps = vec![];
                for b in Block::ALL {
                    let pre = format!("stage{k}.d{d}.{}", b.name());
                    let out = mean.block_len(b);
                    let map = LinearMap::new(
                        m,
                        out,
                        array(&format!("{pre}.w"), &[out, m])?,
                        array(&format!("{pre}.b"), &[out])?,
                    )
                    .map_err(|e| bad(e.to_string()))?;
                    maps.push(map);
                }
                domains.push(maps);
            }
            stages.push(ScdmStage { projection, domains });
        }
        let model = ScdmModel {
            scheme: l.scheme,
            hog: l.hog,
            crop,
            geometry: ScdmGeometry {
                landmarks: LandmarkModel {
                    core,
                    map,
                    vertices: l.vertices,
                },
                focal: l.focal,
                side: crop.side(),
            },
            mean,
            phi_star,
            stages,
            info: meta.get("info").cloned().unwrap_or_default(),
        };
        super::validate::validated(&file, model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> FaceParams {
        FaceParams {
            rotation: [0.1, -0.4, 0.05],
            centre: [90.0, 100.0],
            log_depth: 6.0,
            displacement: vec![0.5, -1.0, 2.0, 0.0],
            expression: vec![0.2, 0.3, -0.1],
            identity: vec![1.0, 0.0],
        }
    }

    #[test]
    fn difference_and_apply_are_inverse_on_every_block() {
        let a = params();
        let mut b = a.clone();
        b.rotation = [-0.3, 0.6, 0.2];
        b.centre = [70.0, 120.0];
        b.log_depth = 6.3;
        b.displacement = vec![1.0, 1.0, -2.0, 3.0];
        b.expression = vec![0.0, 0.1, 0.4];
        b.identity = vec![0.5, 0.5];
        let mut c = a.clone();
        for blk in Block::ALL {
            let d = a.difference(&b, blk);
            assert_eq!(d.len(), a.block_len(blk));
            c.apply(blk, &d);
        }
        let off = rotation_vector(&(c.rotation_matrix().inverse() * b.rotation_matrix())).norm();
        assert!(off < 1e-5, "rotation off by {off}");
        for (x, y) in c.to_flat()[3..].iter().zip(&b.to_flat()[3..]) {
            assert!((x - y).abs() < 1e-5);
        }
    }

    #[test]
    fn rotation_vector_is_finite_at_the_identity_and_inverts_exp() {
        let r = Rotation3::from_scaled_axis(Vector3::new(0.2f32, -0.5, 0.1));
        assert_eq!(rotation_vector(&(r * r.inverse())).norm(), 0.0);
        assert!((rotation_vector(&r) - Vector3::new(0.2, -0.5, 0.1)).norm() < 1e-6);
    }

    #[test]
    fn yaw_sign_picks_the_domain() {
        let map = LinearMap::new(1, 1, vec![0.0], vec![0.0]).unwrap();
        let stage = |n: usize| ScdmStage {
            projection: Projection {
                d_in: 1,
                rows: 1,
                basis: vec![1.0],
            },
            domains: vec![vec![map.clone(); 4]; n],
        };
        let mut p = params();
        p.rotation = [0.0, 0.4, 0.0];
        let a = stage(2).domain_of(&p);
        p.rotation = [0.0, -0.4, 0.0];
        let b = stage(2).domain_of(&p);
        assert_ne!(a, b);
        assert!((yaw_deg(&p).abs() - 0.4f32.to_degrees()).abs() < 1e-3);
        assert_eq!(stage(1).domain_of(&p), 0);
    }

    #[test]
    fn flat_round_trip_and_mean() {
        let a = params();
        let f = a.to_flat();
        assert_eq!(FaceParams::from_flat(&f, 2, 3, 2).unwrap(), a);
        assert!(FaceParams::from_flat(&f, 3, 3, 2).is_err());
        let mut b = a.clone();
        b.centre = [110.0, 80.0];
        b.identity = vec![0.0, 1.0];
        let m = FaceParams::mean(&[a, b]).unwrap();
        assert_eq!(m.centre, [100.0, 90.0]);
        assert_eq!(m.identity, vec![0.5, 0.5]);
    }
}
