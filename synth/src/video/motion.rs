//! The slow motion of a video: pose angles, a small drift and a few expression rows, each a
//! normalised sum of sinusoids.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// A smooth signal in [-1, 1]: a normalised sum of three sinusoids of random phase and
/// frequency (cycles per 100 frames).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub amplitudes: [f32; 3],
    pub cycles_per_100_frames: [f32; 3],
    pub phases: [f32; 3],
}

impl Trajectory {
    pub fn sample<R: Rng>(rng: &mut R, cycles: [f32; 2]) -> Self {
        let f = |rng: &mut R| {
            if cycles[1] > cycles[0] {
                rng.gen_range(cycles[0]..cycles[1])
            } else {
                cycles[0]
            }
        };
        Trajectory {
            amplitudes: [
                rng.gen_range(0.3..1.0),
                rng.gen_range(0.3..1.0),
                rng.gen_range(0.3..1.0),
            ],
            cycles_per_100_frames: [f(rng), f(rng), f(rng)],
            phases: [0, 1, 2].map(|_| rng.gen_range(0.0..std::f32::consts::TAU)),
        }
    }

    pub fn at(&self, frame: f32) -> f32 {
        let total: f32 = self.amplitudes.iter().sum();
        let s: f32 = (0..3)
            .map(|k| {
                let w = std::f32::consts::TAU * self.cycles_per_100_frames[k] / 100.0;
                self.amplitudes[k] * (w * frame + self.phases[k]).sin()
            })
            .sum();
        s / total.max(1e-6)
    }
}

/// The whole video's motion: pose angles, a small drift, and one weight per animated
/// expression row.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Motion {
    pub yaw: Trajectory,
    pub pitch: Trajectory,
    pub roll: Trajectory,
    pub drift_x: Trajectory,
    pub drift_y: Trajectory,
    pub expression_rows: Vec<usize>,
    pub expression: Vec<Trajectory>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn trajectories_are_bounded_and_smooth() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let t = Trajectory::sample(&mut rng, [0.3, 1.5]);
        let mut prev = t.at(0.0);
        for f in 1..500 {
            let v = t.at(f as f32);
            assert!((-1.0..=1.0).contains(&v));
            // At most 1.5 cycles per 100 frames: the slope is below 2 pi 1.5 / 100 per frame.
            assert!((v - prev).abs() <= std::f32::consts::TAU * 1.5 / 100.0 + 1e-4);
            prev = v;
        }
    }
}
