//! A speech-like expression track: the jaw opens and closes once per syllable (3-6 Hz at
//! 30 fps), syllables run in phrases separated by pauses, each syllable picks a vowel shape
//! (open, rounded, wide), and a smile and a brow raise drift slowly on top.

use super::motion::Trajectory;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Validated talking parameters (see `config::TalkingSection` for the keys).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TalkingSpec {
    pub seed: u64,
    /// Syllable rate range, syllables per second.
    pub syllable_hz: [f32; 2],
    /// Phrase length range, seconds.
    pub phrase_s: [f32; 2],
    /// Pause length range between phrases, seconds.
    pub pause_s: [f32; 2],
    /// Peak weight of the jaw-open row in a stressed syllable.
    pub jaw_open: f32,
    /// Peak weight of the rounded (lip funnel) and wide (mouth stretch) vowel rows.
    pub vowel: f32,
    /// Peak weights of the slow smile and brow-raise rows.
    pub smile: f32,
    pub brow: f32,
    /// Slowest and fastest component of the smile and brow trajectories, cycles per 100 frames.
    pub slow_cycles_per_100_frames: [f32; 2],
}

/// The expression rows the track drives, as rows of the face source.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TalkingRows {
    pub jaw_open: usize,
    pub rounded: Option<usize>,
    pub wide: Option<usize>,
    pub smile: Option<usize>,
    pub brow: Option<usize>,
}

/// One syllable: frames `[start, end)`, its peak openness and vowel shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Syllable {
    pub start: f32,
    pub end: f32,
    pub peak: f32,
    pub vowel: Vowel,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Vowel {
    Open,
    Rounded,
    Wide,
}

/// The sampled track of a whole video.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TalkingTrack {
    pub rows: TalkingRows,
    /// Phrases as frame ranges `[start, end)`; the frames between them are pauses.
    pub phrases: Vec<[f32; 2]>,
    pub syllables: Vec<Syllable>,
    pub smile: Trajectory,
    pub brow: Trajectory,
    pub spec: TalkingSpec,
}

fn uniform<R: Rng>(rng: &mut R, r: [f32; 2]) -> f32 {
    if r[1] > r[0] {
        rng.gen_range(r[0]..r[1])
    } else {
        r[0]
    }
}

impl TalkingTrack {
    /// Samples phrases and syllables over `frames` frames at `fps`.
    pub fn sample(spec: &TalkingSpec, rows: TalkingRows, frames: usize, fps: f32) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x7461_6C6B);
        let mut phrases = Vec::new();
        let mut syllables = Vec::new();
        // Start mid-pause so frame 0 is not always the onset of speech.
        let mut t = uniform(&mut rng, spec.pause_s) * fps * rng.gen_range(0.0f32..1.0);
        while t < frames as f32 {
            let end = t + uniform(&mut rng, spec.phrase_s) * fps;
            let mut s = t;
            while s < end {
                let d = fps / uniform(&mut rng, spec.syllable_hz);
                let vowel = match rng.gen_range(0..4) {
                    0 => Vowel::Rounded,
                    1 => Vowel::Wide,
                    _ => Vowel::Open,
                };
                syllables.push(Syllable {
                    start: s,
                    end: (s + d).min(end),
                    peak: rng.gen_range(0.35f32..1.0),
                    vowel,
                });
                s += d;
            }
            phrases.push([t, end]);
            t = end + uniform(&mut rng, spec.pause_s) * fps;
        }
        let slow = spec.slow_cycles_per_100_frames;
        TalkingTrack {
            rows,
            phrases,
            syllables,
            smile: Trajectory::sample(&mut rng, slow),
            brow: Trajectory::sample(&mut rng, slow),
            spec: spec.clone(),
        }
    }

    /// Mouth openness in [0, 1] at frame `t`: `peak sin^2` over each syllable, 0 in pauses.
    pub fn openness(&self, t: f32) -> (f32, Option<Vowel>) {
        let k = self.syllables.partition_point(|s| s.end <= t);
        match self.syllables.get(k) {
            Some(s) if s.start <= t && t < s.end => {
                let phase = std::f32::consts::PI * (t - s.start) / (s.end - s.start);
                (s.peak * phase.sin().powi(2), Some(s.vowel))
            }
            _ => (0.0, None),
        }
    }

    /// Whether frame `t` lies inside a phrase.
    pub fn speaking(&self, t: f32) -> bool {
        self.phrases.iter().any(|p| p[0] <= t && t < p[1])
    }

    /// The weights `(row, weight)` the track adds at frame `t`.
    pub fn weights(&self, t: f32) -> Vec<(usize, f32)> {
        let (open, vowel) = self.openness(t);
        let s = &self.spec;
        let mut w = Vec::with_capacity(5);
        let (jaw, shape) = match (vowel, self.rows.rounded, self.rows.wide) {
            (Some(Vowel::Rounded), Some(r), _) => (0.6, Some(r)),
            (Some(Vowel::Wide), _, Some(r)) => (0.5, Some(r)),
            _ => (1.0, None),
        };
        w.push((self.rows.jaw_open, s.jaw_open * jaw * open));
        if let Some(r) = shape {
            w.push((r, s.vowel * open));
        }
        // Squared half-waves, as the slow rows of the base motion: mostly mild, sometimes full.
        if let Some(r) = self.rows.smile {
            w.push((r, s.smile * (0.5 + 0.5 * self.smile.at(t)).powi(2)));
        }
        if let Some(r) = self.rows.brow {
            w.push((r, s.brow * (0.5 + 0.5 * self.brow.at(t)).powi(2)));
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> TalkingSpec {
        TalkingSpec {
            seed: 3,
            syllable_hz: [3.0, 6.0],
            phrase_s: [1.5, 3.0],
            pause_s: [0.4, 1.0],
            jaw_open: 0.8,
            vowel: 0.5,
            smile: 0.4,
            brow: 0.3,
            slow_cycles_per_100_frames: [0.3, 1.0],
        }
    }

    const ROWS: TalkingRows = TalkingRows {
        jaw_open: 1,
        rounded: Some(13),
        wide: Some(14),
        smile: Some(2),
        brow: Some(6),
    };

    #[test]
    fn the_mouth_opens_at_syllable_rate_and_rests_in_pauses() {
        let fps = 30.0;
        let frames = 900;
        let t = TalkingTrack::sample(&spec(), ROWS, frames, fps);
        assert!(t.phrases.len() >= 5, "{} phrases", t.phrases.len());
        // Count openings (local maxima above a small threshold) while speaking.
        let open: Vec<f32> = (0..frames).map(|f| t.openness(f as f32).0).collect();
        let speaking: usize = (0..frames).filter(|&f| t.speaking(f as f32)).count();
        let peaks = (1..frames - 1)
            .filter(|&f| open[f] > 0.1 && open[f] >= open[f - 1] && open[f] > open[f + 1])
            .count();
        let rate = peaks as f32 / (speaking as f32 / fps);
        assert!(
            (2.5..=6.5).contains(&rate),
            "{rate} openings per second of speech"
        );
        for (f, &o) in open.iter().enumerate().take(frames) {
            if !t.speaking(f as f32) {
                assert_eq!(o, 0.0, "frame {f} is a pause");
            }
            assert!((0.0..=1.0).contains(&o));
        }
        let paused = frames - speaking;
        assert!(
            paused > 60 && speaking > 400,
            "speaking {speaking}, paused {paused}"
        );
    }

    #[test]
    fn weights_stay_within_their_peaks() {
        let s = spec();
        let t = TalkingTrack::sample(&s, ROWS, 300, 30.0);
        for f in 0..300 {
            for (row, w) in t.weights(f as f32) {
                let peak = match row {
                    1 => s.jaw_open,
                    13 | 14 => s.vowel,
                    2 => s.smile,
                    6 => s.brow,
                    _ => panic!("row {row}"),
                };
                assert!(w >= 0.0 && w <= peak + 1e-6, "row {row} weight {w}");
            }
        }
    }
}
