//! Why SCDM's expression step needs the landmark metric (docs/scdm.md): on common synthetic
//! training faces, (1) the landmark error each parameter block leaves when it alone sits at its
//! mean, and (2) how well HOG at otherwise-true parameters predicts the expression residual,
//! measured in coefficient units and in landmark units (held-out ridge error per penalty).
//!
//! `cargo run --release --example scdm_probe [DATASET]` (default `data/synth-300w`, rendered with
//! `configs/synth-300w.toml`).

use facecap::face3d::LandmarkModel;
use facecap::features::FaceCrop;
use facecap::features::{HogParams, ShapeIndexedHog};
use facecap::io::{Dataset, DatasetOptions, SplitFilter};
use facecap::model::scdm::{Block, FaceParams, ScdmGeometry};
use facecap::train::data::crop_faces;
use facecap::train::pipeline::normalising_distance;
use facecap::train::ridge::{RidgeParams, RidgeTrainer};
use facecap::train::scdm::targets_from_truth;
use nalgebra::{DMatrix, DVector, SymmetricEigen};

fn main() -> anyhow::Result<()> {
    let root = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "data/synth-300w".into());
    let ds = Dataset::open(&root, &DatasetOptions::new().split(SplitFilter::Train))?;
    let samples: Vec<_> = ds
        .samples
        .iter()
        .filter(|s| s.subsets.iter().any(|t| t == "common"))
        .take(800)
        .collect();
    let face = facecap_synth::morphable::face_model(50, 25, 7)?;
    let crop = FaceCrop::default();
    let faces = crop_faces(&samples, &crop, None)?;
    let g = ScdmGeometry {
        landmarks: LandmarkModel::with_row_stride(&face, 2),
        focal: 2.95 * crop.face_size,
        side: crop.side(),
    };
    let targets = faces
        .iter()
        .map(|f| {
            let s = samples[f.source];
            let meta = s
                .meta
                .as_ref()
                .ok_or_else(|| anyhow::anyhow!("{}: no sidecar", s.key))?;
            Ok(targets_from_truth(
                &g,
                meta,
                &crop.image_to_crop(&s.bbox),
                &f.truth,
            )?)
        })
        .collect::<anyhow::Result<Vec<FaceParams>>>()?;
    let mean = FaceParams::mean(&targets)?;
    let shape_at = |q: &FaceParams| g.shape(q, &g.positions(&g.person(&q.identity), &q.expression));
    for b in Block::ALL {
        let total: f64 = targets
            .iter()
            .zip(&faces)
            .map(|(t, f)| {
                let mut q = t.clone();
                q.apply(b, &q.difference(&mean, b));
                let s = shape_at(&q);
                let e: f64 = s
                    .points()
                    .zip(f.truth.points())
                    .map(|(a, c)| ((a[0] - c[0]) as f64).hypot((a[1] - c[1]) as f64))
                    .sum();
                e / 68.0 / normalising_distance(&ds.scheme, &f.truth) as f64
            })
            .sum();
        println!(
            "{:>12} at its mean, the rest true: NME {:.4}",
            b.name(),
            total / targets.len() as f64
        );
    }
    // The landmark metric of e at the mean parameters (central differences).
    let n = mean.expression.len();
    let mut jac = DMatrix::<f64>::zeros(136, n);
    for k in 0..n {
        let (mut a, mut c) = (mean.clone(), mean.clone());
        a.expression[k] += 0.01;
        c.expression[k] -= 0.01;
        let (sa, sc) = (shape_at(&a), shape_at(&c));
        for r in 0..136 {
            jac[(r, k)] = (sa.as_flat()[r] - sc.as_flat()[r]) as f64 / 0.02;
        }
    }
    let eig = SymmetricEigen::new(jac.transpose() * &jac / 68.0);
    let root = &eig.eigenvectors
        * DMatrix::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()))
        * eig.eigenvectors.transpose();
    let mut spectrum: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    spectrum.sort_by(|a, b| b.total_cmp(a));
    println!("expression landmark metric eigenvalues (px^2 per unit^2): {spectrum:.2?}");
    let hog = ShapeIndexedHog::new(HogParams::default().check()?, &shape_at(&mean))?;
    let d = hog.dim();
    let spec = RidgeParams::default().check()?;
    let (mut plain, mut weighted) = (RidgeTrainer::new(&spec, d, n), RidgeTrainer::new(&spec, d, n));
    let (mut var, mut var_w) = (0.0, 0.0);
    let mut buf = vec![0.0f32; d];
    for (i, (t, f)) in targets.iter().zip(&faces).enumerate() {
        let mut q = t.clone();
        q.expression = mean.expression.clone();
        hog.extract(&f.image.prepared()?, &shape_at(&q), &mut buf)?;
        let y = q.difference(t, Block::Expression);
        let yw: Vec<f32> = (&root * DVector::from_iterator(n, y.iter().map(|&v| v as f64)))
            .iter()
            .map(|&v| v as f32)
            .collect();
        var += y.iter().map(|v| (*v as f64).powi(2)).sum::<f64>();
        var_w += yw.iter().map(|v| (*v as f64).powi(2)).sum::<f64>();
        plain.add_rows(&buf, &y, 1, i % 5 == 0);
        weighted.add_rows(&buf, &yw, 1, i % 5 == 0);
    }
    let m = targets.len() as f64;
    for (name, trainer, total) in [
        ("coefficient units", plain, var),
        ("landmark units", weighted, var_w),
    ] {
        let fit = trainer.fit()?;
        let best = fit.validation.iter().map(|v| v.1).fold(f64::INFINITY, f64::min);
        println!(
            "expression residual in {name}: mean square {:.4}, best held-out {:.4} (lambda {}), R^2 about {:.2}",
            total / m,
            best,
            fit.lambda,
            1.0 - best / (total / m)
        );
    }
    Ok(())
}
