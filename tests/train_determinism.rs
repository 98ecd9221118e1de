//! Retraining is reproducible: the ridge normal equations come out bit for bit the same for any
//! thread count, and a cascade trained with the same seed on 1, 2 or 3 threads writes the same
//! model file, byte for byte (the run's wall times live beside the model, not in it).

mod drawn_faces;

use drawn_faces::draw_random;
use facecap::features::{transform_box, FaceCrop, HogParams};
use facecap::model::cascade::write_model;
use facecap::train::cascade::CascadeParams;
use facecap::train::data::{CropFace, CropImage};
use facecap::train::descent::{ridge_blocks, HeldOut, Regression};
use facecap::train::partition::{PartitionKind, PartitionParams};
use facecap::train::perturb::PerturbParams;
use facecap::train::pipeline::{train_on_faces, PipelineSpec};
use facecap::train::ridge::{Lambda, RidgeParams};
use facecap::LandmarkScheme;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn ridge_blocks_sum_in_an_order_independent_of_the_thread_count() {
    // 5000 rows = 20 blocks of values whose exponents spread, so f64 sums round and any change
    // in the order of the merges shows in the last bits.
    let (rows, m, n) = (5000, 12, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut draw = |k: usize| -> Vec<f32> {
        (0..k)
            .map(|_| rng.gen_range(-1.0f32..1.0) * 10f32.powi(rng.gen_range(-3..4)))
            .collect()
    };
    let (z, y) = (draw(rows * m), draw(rows * n));
    let images: Vec<usize> = (0..rows).map(|r| r / 3).collect();
    let all: Vec<usize> = (0..rows).collect();
    let spec = RidgeParams::default().check().unwrap();
    let held = HeldOut {
        fraction: 0.2,
        seed: 7,
        salt: 1,
    };
    let fit = |threads: usize| {
        in_pool(threads, || {
            let data = Regression {
                z: &z,
                z_dim: m,
                y: &y,
                y_dim: n,
            };
            ridge_blocks(&spec, data, &images, &all, 2, |r| r % 2, held)
                .iter()
                .map(|t| {
                    let f = t.fit().unwrap();
                    (bits(&f.map.w), bits(&f.map.b), f.lambda.to_bits())
                })
                .collect::<Vec<_>>()
        })
    };
    let one = fit(1);
    assert_eq!(one.len(), 2);
    for threads in [2, 3, 4] {
        assert!(one == fit(threads), "{threads} threads change the ridge maps");
    }
}

fn spec() -> PipelineSpec {
    PipelineSpec {
        scheme: LandmarkScheme::generic(9),
        hog: HogParams::new().canonical_face_size(48.0).scales(vec![1.0]),
        crop: FaceCrop {
            margin: 1.8,
            face_size: 48.0,
        },
        cascade: CascadeParams {
            stages: 2,
            partition: PartitionParams {
                kind: PartitionKind::SignCorrelation,
                min_domain_samples: 10,
                ..PartitionParams::default()
            },
            ridge: RidgeParams {
                lambda: Lambda::Auto,
                ..RidgeParams::default()
            },
            feature_components: 30,
            pca_samples: 300,
            ..CascadeParams::default()
        }
        .check()
        .unwrap(),
        perturb: PerturbParams {
            count: 8,
            scale_std: 0.06,
            translation_std: 0.05,
            rotation_std_deg: 5.0,
            truncate: 2.0,
        },
    }
}

#[test]
fn a_retrain_on_any_thread_count_writes_the_same_model_bytes() {
    let s = spec();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    // 160 faces x 8 starts: 1280 samples, 5 ridge blocks per stage.
    let faces: Vec<CropFace> = (0..160)
        .map(|i| {
            let f = draw_random(&mut rng);
            let (data, t) = s.crop.sample(&f.image, &f.bbox);
            CropFace {
                image: CropImage::from_gray(s.crop.side(), s.crop.side(), data).unwrap(),
                truth: f.truth.transformed(&t),
                bbox: transform_box(&f.bbox, &t),
                mirrored: false,
                source: i,
            }
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let train = |threads: usize| -> Vec<u8> {
        let (model, report) = in_pool(threads, || {
            train_on_faces(&faces, &s, serde_json::json!({})).unwrap()
        });
        assert!(report.stages[1].nme.mean < report.initial_nme.mean);
        let path = dir.path().join(format!("m{threads}.bin"));
        write_model(&model, &path, false).unwrap();
        std::fs::read(&path).unwrap()
    };
    let one = train(1);
    assert!(one == train(1), "a retrain on one thread changes the model file");
    for threads in [2, 3] {
        assert!(one == train(threads), "{threads} threads change the model file");
    }
}
