//! Events of a benchmark video: a hand passing in front of the face, the head leaving the frame
//! and coming back, motion-blurred frames and a lighting change. Each kind is scheduled by
//! explicit frame ranges or by a count placed at random (seeded); each scheduled event carries
//! every parameter it was drawn with, so `video.json` reproduces it.

use crate::render::Light;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Where events of one kind happen: `frames` (half-open `[start, end)` ranges) plus `count`
/// more of `duration` frames at random non-overlapping places drawn from `seed`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    pub frames: Vec<[usize; 2]>,
    pub count: usize,
    pub duration: [usize; 2],
    pub seed: u64,
}

/// Frames left free between two random events of one kind.
const GAP: usize = 5;

impl Schedule {
    /// The frame ranges over a video of `n_frames`, sorted. `Err` says what is wrong (the
    /// caller names the key).
    pub fn ranges(&self, n_frames: usize) -> Result<Vec<[usize; 2]>, String> {
        let mut out = Vec::new();
        for r in &self.frames {
            if r[0] >= r[1] || r[1] > n_frames {
                return Err(format!(
                    "[{}, {}] must be a non-empty range [start, end) within the video's {n_frames} frames",
                    r[0], r[1]
                ));
            }
            out.push(*r);
        }
        if self.count > 0 {
            let d = self.duration;
            if d[0] == 0 || d[0] > d[1] || d[1] > n_frames {
                return Err(format!(
                    "duration [{}, {}] must be an ordered range of at least 1 frame within the video's {n_frames}",
                    d[0], d[1]
                ));
            }
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0x6576_656E_7473);
            let mut placed = 0;
            for _ in 0..1000 * self.count {
                if placed == self.count {
                    break;
                }
                let len = rng.gen_range(d[0]..=d[1]);
                let start = rng.gen_range(0..=n_frames - len);
                let r = [start, start + len];
                if out
                    .iter()
                    .all(|o: &[usize; 2]| r[1] + GAP <= o[0] || o[1] + GAP <= r[0])
                {
                    out.push(r);
                    placed += 1;
                }
            }
            if placed < self.count {
                return Err(format!(
                    "cannot place {} events of {}-{} frames in {n_frames} frames without overlap",
                    self.count, d[0], d[1]
                ));
            }
        }
        out.sort();
        for w in out.windows(2) {
            if w[1][0] < w[0][1] {
                return Err(format!(
                    "ranges [{}, {}] and [{}, {}] overlap",
                    w[0][0], w[0][1], w[1][0], w[1][1]
                ));
            }
        }
        Ok(out)
    }
}

/// The hand event's drawing ranges.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandSpec {
    pub schedule: Schedule,
    /// Gap between the palm's back and the nearest point of the face, millimetres.
    pub distance: [f32; 2],
    /// Palm width, millimetres.
    pub size: [f32; 2],
    /// Landmarks (0-based iBUG indices) the hand passes over; one is drawn per event.
    pub targets: Vec<usize>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeaveSpec {
    pub schedule: Schedule,
    /// Frames the head takes to slide out (and, at the end, back in).
    pub travel_frames: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionBlurSpec {
    pub schedule: Schedule,
    /// Blur length range, pixels.
    pub length_px: [f32; 2],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightingSpec {
    pub schedule: Schedule,
    /// Diffuse intensity of the new light relative to the base light.
    pub intensity: [f32; 2],
}

/// All event kinds of a video.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EventsSpec {
    pub hand: HandSpec,
    pub leave: LeaveSpec,
    pub motion_blur: MotionBlurSpec,
    pub lighting: LightingSpec,
}

impl Default for EventsSpec {
    fn default() -> Self {
        EventsSpec {
            hand: HandSpec {
                schedule: Schedule {
                    duration: [25, 35],
                    ..Schedule::default()
                },
                distance: [25.0, 60.0],
                size: [75.0, 90.0],
                // Nose tip, mouth corners, an eye corner each side, the chin.
                targets: vec![30, 48, 54, 36, 45, 8],
            },
            leave: LeaveSpec {
                schedule: Schedule {
                    duration: [40, 60],
                    ..Schedule::default()
                },
                travel_frames: 10,
            },
            motion_blur: MotionBlurSpec {
                schedule: Schedule {
                    duration: [1, 3],
                    ..Schedule::default()
                },
                length_px: [6.0, 16.0],
            },
            lighting: LightingSpec {
                schedule: Schedule {
                    duration: [30, 60],
                    ..Schedule::default()
                },
                intensity: [0.5, 1.5],
            },
        }
    }
}

/// One scheduled event, frames `[start, end)`, with the parameters it was drawn with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Event {
    Hand {
        start: usize,
        end: usize,
        /// Landmark the palm's centre passes over at the event's midpoint.
        target: usize,
        /// Direction of travel in the image, radians (0 = towards +x); fingers lead.
        direction: f32,
        distance: f32,
        size: f32,
    },
    Leave {
        start: usize,
        end: usize,
        /// +1: out through the right edge; -1: the left.
        side: f32,
        travel_frames: usize,
    },
    MotionBlur {
        start: usize,
        end: usize,
        length_px: f32,
    },
    Lighting {
        start: usize,
        end: usize,
        /// The light at the change's peak.
        light: Light,
    },
}

fn uniform<R: Rng>(rng: &mut R, r: [f32; 2]) -> f32 {
    if r[1] > r[0] {
        rng.gen_range(r[0]..r[1])
    } else {
        r[0]
    }
}

impl Event {
    pub fn name(&self) -> &'static str {
        match self {
            Event::Hand { .. } => "hand",
            Event::Leave { .. } => "leave",
            Event::MotionBlur { .. } => "motion_blur",
            Event::Lighting { .. } => "lighting",
        }
    }

    pub fn range(&self) -> [usize; 2] {
        match *self {
            Event::Hand { start, end, .. }
            | Event::Leave { start, end, .. }
            | Event::MotionBlur { start, end, .. }
            | Event::Lighting { start, end, .. } => [start, end],
        }
    }

    pub fn active(&self, frame: usize) -> bool {
        let [s, e] = self.range();
        s <= frame && frame < e
    }

    /// Position inside the event in (0, 1): frame centres, so the first and last frame are
    /// symmetric about the midpoint.
    pub fn phase(&self, frame: usize) -> f32 {
        let [s, e] = self.range();
        (frame as f32 - s as f32 + 0.5) / (e - s) as f32
    }
}

/// Why a schedule failed: the event kind's config key and the message.
#[derive(Debug)]
pub struct ScheduleError {
    pub key: &'static str,
    pub msg: String,
}

impl EventsSpec {
    /// Every event of a video of `n_frames`, sorted by start; `base_light` is the light the
    /// lighting change departs from.
    pub fn schedule(
        &self,
        n_frames: usize,
        base_light: &Light,
        specular: bool,
    ) -> Result<Vec<Event>, ScheduleError> {
        let ranges =
            |s: &Schedule, key: &'static str| s.ranges(n_frames).map_err(|msg| ScheduleError { key, msg });
        let mut out = Vec::new();
        let h = &self.hand;
        let mut rng = ChaCha8Rng::seed_from_u64(h.schedule.seed ^ 0x68616E64);
        for [start, end] in ranges(&h.schedule, "video.hand")? {
            let target = h.targets[rng.gen_range(0..h.targets.len())];
            out.push(Event::Hand {
                start,
                end,
                target,
                direction: rng.gen_range(0.0..std::f32::consts::TAU),
                distance: uniform(&mut rng, h.distance),
                size: uniform(&mut rng, h.size),
            });
        }
        let l = &self.leave;
        let mut rng = ChaCha8Rng::seed_from_u64(l.schedule.seed ^ 0x6C65617665);
        for [start, end] in ranges(&l.schedule, "video.leave")? {
            out.push(Event::Leave {
                start,
                end,
                side: if rng.gen_bool(0.5) { 1.0 } else { -1.0 },
                travel_frames: l.travel_frames.min((end - start) / 2).max(1),
            });
        }
        let b = &self.motion_blur;
        let mut rng = ChaCha8Rng::seed_from_u64(b.schedule.seed ^ 0x626C7572);
        for [start, end] in ranges(&b.schedule, "video.motion_blur")? {
            out.push(Event::MotionBlur {
                start,
                end,
                length_px: uniform(&mut rng, b.length_px),
            });
        }
        let g = &self.lighting;
        let mut rng = ChaCha8Rng::seed_from_u64(g.schedule.seed ^ 0x6C69676874);
        for [start, end] in ranges(&g.schedule, "video.lighting")? {
            let mut light = Light::sample(&mut rng, specular);
            light.ambient = base_light.ambient;
            light.diffuse = base_light.diffuse * uniform(&mut rng, g.intensity);
            out.push(Event::Lighting { start, end, light });
        }
        out.sort_by_key(|e| (e.range()[0], e.name()));
        Ok(out)
    }
}

/// Linear interpolation of two lights (`w` = 0: `a`, 1: `b`), the direction renormalised.
pub fn blend_light(a: &Light, b: &Light, w: f32) -> Light {
    let lerp = |x: f32, y: f32| x + w * (y - x);
    let d = [0, 1, 2].map(|k| lerp(a.direction[k], b.direction[k]));
    Light {
        direction: crate::render::normalize(d),
        colour: [0, 1, 2].map(|k| lerp(a.colour[k], b.colour[k])),
        ambient: lerp(a.ambient, b.ambient),
        diffuse: lerp(a.diffuse, b.diffuse),
        specular: lerp(a.specular, b.specular),
        shininess: lerp(a.shininess, b.shininess),
    }
}

/// `0 -> 1 -> 0` over an event: `sin^2(pi phase)`, smooth at both ends.
pub fn bump(phase: f32) -> f32 {
    (std::f32::consts::PI * phase).sin().powi(2)
}

/// How far out of the frame the head is during a leave event, in [0, 1]: a smoothstep out over
/// `travel` frames, held, and back over the last `travel` frames.
pub fn leave_fraction(start: usize, end: usize, travel: usize, frame: usize) -> f32 {
    if frame < start || frame >= end {
        return 0.0;
    }
    let smooth = |x: f32| {
        let x = x.clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    };
    let t = travel.max(1) as f32;
    let into = (frame - start) as f32 + 1.0;
    let left = (end - frame) as f32;
    smooth(into / t).min(smooth(left / t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_ranges_are_reproducible_inside_the_video_and_apart() {
        let s = Schedule {
            frames: vec![[10, 20]],
            count: 4,
            duration: [5, 9],
            seed: 3,
        };
        let a = s.ranges(200).expect("ranges");
        assert_eq!(a, s.ranges(200).expect("ranges"));
        assert_eq!(a.len(), 5);
        assert!(a.contains(&[10, 20]));
        for w in a.windows(2) {
            assert!(w[0][1] <= w[1][0], "{a:?}");
        }
        for r in &a {
            assert!(r[0] < r[1] && r[1] <= 200);
        }
        let bad = Schedule {
            frames: vec![[190, 210]],
            ..Schedule::default()
        };
        assert!(bad.ranges(200).is_err());
        let crowded = Schedule {
            count: 30,
            duration: [20, 20],
            ..Schedule::default()
        };
        assert!(crowded.ranges(200).is_err());
    }

    #[test]
    fn leave_fraction_goes_out_holds_and_comes_back() {
        let f: Vec<f32> = (0..40).map(|k| leave_fraction(10, 30, 4, k)).collect();
        assert!(f[..10].iter().chain(&f[30..]).all(|&v| v == 0.0));
        assert!(f[13..27].iter().all(|&v| v == 1.0), "{f:?}");
        for k in 10..13 {
            assert!(f[k] < f[k + 1]);
        }
        for k in 27..29 {
            assert!(f[k] > f[k + 1]);
        }
    }

    #[test]
    fn light_blend_ends_at_both_lights() {
        let a = Light::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let b = Light::sample(&mut rng, true);
        let l0 = blend_light(&a, &b, 0.0);
        let l1 = blend_light(&a, &b, 1.0);
        for k in 0..3 {
            assert!((l0.direction[k] - a.direction[k]).abs() < 1e-5);
            assert!((l1.direction[k] - b.direction[k]).abs() < 1e-5);
        }
        assert!((bump(0.5) - 1.0).abs() < 1e-6 && bump(0.0).abs() < 1e-6);
    }
}
