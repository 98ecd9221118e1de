//! The portable kernels (used on CPUs without AVX2) give the same descriptors as the AVX2 ones.
//! Alone in its test binary because it flips the process-wide SIMD switch.

use facecap::features::{
    avx512_active, set_avx512, set_simd, simd_active, HogParams, PreparedImage, ShapeIndexedHog,
};
use facecap::{Shape, Similarity2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn portable_and_simd_paths_agree() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (w, h) = (300usize, 260usize);
    let data: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..1.0)).collect();
    let img = PreparedImage::from_gray(w, h, data).unwrap();
    let mean = Shape::from_points(&[[-1.0, 0.0], [1.0, 0.0], [0.0, 1.2], [0.0, -0.4], [0.5, 0.6]]);
    for params in [
        HogParams::new(),
        HogParams::new()
            .patch_size(12)
            .cell_size(3)
            .n_bins(9)
            .scales(vec![0.8, 2.5]),
    ] {
        let hog = ShapeIndexedHog::new(params.check().unwrap(), &mean).unwrap();
        let (mut a, mut b) = (vec![0.0; hog.dim()], vec![0.0; hog.dim()]);
        for case in 0..20 {
            let size = rng.gen_range(20.0..200.0);
            let centre = if case % 5 == 0 { 10.0 } else { 150.0 };
            let t = Similarity2::from_parts(size, rng.gen_range(-3.0..3.0), centre, 130.0);
            let shape = mean.transformed(&t);
            set_simd(false);
            assert!(!simd_active() && !avx512_active());
            hog.extract(&img, &shape, &mut b).unwrap();
            set_simd(true);
            // The AVX-512 kernels where the CPU has them, then the AVX2 ones.
            for wide in [true, false] {
                set_avx512(wide);
                let (simd, avx512) = (simd_active(), avx512_active());
                hog.extract(&img, &shape, &mut a).unwrap();
                let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
                // Identical arithmetic except the summation order of the gathered bilinear terms.
                assert!(
                    worst < 1e-5,
                    "case {case} (simd: {simd}, avx512: {avx512}): {worst}"
                );
            }
            set_avx512(true);
        }
    }
    set_simd(true);
}
