//! The AVX2 histograms of the default 2x2-cell layout are bit-identical to the portable dense
//! ones, so training (which shares the kernel) keeps producing the same models. Alone in its
//! test binary because it flips the process-wide SIMD switch.

use facecap::features::{avx512_active, set_avx512, set_simd, simd_active, HogParams, PatchHog};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn simd_histograms_equal_the_portable_ones_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(71);
    let cases = [
        HogParams::new(),
        HogParams::new().spatial_interpolation(false),
        HogParams::new().n_bins(9).clip(0.3),
        HogParams::new().patch_size(24).cell_size(12),
    ];
    for params in cases {
        let spec = params.check().unwrap();
        let kernel = PatchHog::new(&spec);
        let mut work = vec![0.0; kernel.work_len()];
        for case in 0..50 {
            // Noise, smooth ramps and flat patches (zero gradients).
            let patch: Vec<f32> = (0..kernel.sampled_len())
                .map(|i| match case % 3 {
                    0 => rng.gen_range(0.0..1.0),
                    1 => (i as f32 * 0.37).sin() * 0.5 + 0.5,
                    _ => 0.25,
                })
                .collect();
            let mut portable = vec![1.0; kernel.out_len()];
            set_simd(false);
            kernel.describe(&patch, &mut work, &mut portable);
            set_simd(true);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            // The AVX-512 build where the CPU has it, then the AVX2 one (what CPUs without
            // AVX-512 run).
            for wide in [true, false] {
                set_avx512(wide);
                let (simd, avx512) = (simd_active(), avx512_active());
                let mut fast = vec![0.0; kernel.out_len()];
                kernel.describe(&patch, &mut work, &mut fast);
                assert_eq!(
                    bits(&fast),
                    bits(&portable),
                    "{params:?} case {case} (simd: {simd}, avx512: {avx512})"
                );
                if case % 3 == 0 {
                    assert!(fast.iter().any(|&v| v > 0.05), "a real descriptor");
                }
            }
            set_avx512(true);
        }
    }
}
