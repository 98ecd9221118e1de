//! Windowed temporal smoothing of tracked pose and expression (the DCT smoother of
//! Eq. 5.7-5.8 over a short window, Sec. 5.2.2), causal or centred.

use super::params::SmoothingMode;
use crate::fit::rigid::{exp_so3, log_so3, Rigid};
use crate::fit::smooth::dct_smooth;
use crate::Result;
use nalgebra::Vector3;

/// The window of `n` frames used for frame `t` of a run of `len` consecutive fitted frames:
/// `[start, end)`, holding `t`.
pub fn window(mode: SmoothingMode, n: usize, t: usize, len: usize) -> (usize, usize) {
    match mode {
        SmoothingMode::Off => (t, t + 1),
        SmoothingMode::Causal => (t + 1 - n.min(t + 1), t + 1),
        SmoothingMode::TwoSided => {
            let before = n / 2;
            let start = t.saturating_sub(before);
            let end = (start + n).min(len);
            (end.saturating_sub(n).min(start), end)
        }
    }
}

/// The smoothed pose and expression of `frames[at]`: rotation as a rotation vector about the
/// frame's own rotation, translation and every expression coefficient, each smoothed with
/// strength `s` over `frames` (one window), then clamped into `[lo, hi]`.
pub fn smooth_at(
    frames: &[(&Rigid, &[f64])],
    at: usize,
    s: f64,
    lo: &[f64],
    hi: &[f64],
) -> Result<(Rigid, Vec<f64>)> {
    let reference = frames[at].0.rotation;
    let n_exp = frames[at].1.len();
    let mut tracks = vec![Vec::with_capacity(frames.len()); 6 + n_exp];
    for (pose, e) in frames {
        let w = log_so3(&(reference.transpose() * pose.rotation));
        for k in 0..3 {
            tracks[k].push(w[k]);
            tracks[3 + k].push(pose.translation[k]);
        }
        for (k, v) in e.iter().enumerate().take(n_exp) {
            tracks[6 + k].push(*v);
        }
    }
    let mut out = Vec::with_capacity(tracks.len());
    for t in &tracks {
        out.push(dct_smooth(t, s)?[at]);
    }
    let w = Vector3::new(out[0], out[1], out[2]);
    let pose = Rigid {
        rotation: reference * exp_so3(&w),
        translation: Vector3::new(out[3], out[4], out[5]),
    };
    let e = (0..n_exp).map(|j| out[6 + j].clamp(lo[j], hi[j])).collect();
    Ok((pose, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_hold_the_frame_and_respect_the_run() {
        assert_eq!(window(SmoothingMode::Causal, 10, 3, 100), (0, 4));
        assert_eq!(window(SmoothingMode::Causal, 10, 30, 100), (21, 31));
        assert_eq!(window(SmoothingMode::TwoSided, 10, 30, 100), (25, 35));
        assert_eq!(window(SmoothingMode::TwoSided, 10, 2, 100), (0, 10));
        assert_eq!(window(SmoothingMode::TwoSided, 10, 98, 100), (90, 100));
        assert_eq!(window(SmoothingMode::TwoSided, 10, 1, 3), (0, 3));
        assert_eq!(window(SmoothingMode::Off, 10, 7, 100), (7, 8));
    }

    #[test]
    fn smoothing_removes_jitter_and_keeps_a_constant_track() {
        // yaw alternating +-1 degree about 20 degrees, expression alternating about 0.4
        let poses: Vec<Rigid> = (0..10usize)
            .map(|i| {
                let yaw =
                    (20.0 + if i.is_multiple_of(2) { 1.0 } else { -1.0 }) * std::f64::consts::PI / 180.0;
                Rigid::from_euler(0.0, yaw, 0.0, Vector3::new(0.0, 0.0, 500.0))
            })
            .collect();
        let exps: Vec<Vec<f64>> = (0..10usize)
            .map(|i| vec![0.4 + if i.is_multiple_of(2) { 0.1 } else { -0.1 }])
            .collect();
        let frames: Vec<(&Rigid, &[f64])> = poses.iter().zip(&exps).map(|(p, e)| (p, e.as_slice())).collect();
        let (p, e) = smooth_at(&frames, 5, 5.0, &[0.0], &[1.0]).unwrap();
        let yaw = p.euler()[1].to_degrees();
        assert!((yaw - 20.0).abs() < 0.3, "{yaw}");
        assert!((e[0] - 0.4).abs() < 0.03, "{}", e[0]);
        assert!((p.translation.z - 500.0).abs() < 1e-9);
        // no strength: the frame's own values
        let (p0, e0) = smooth_at(&frames, 5, 0.0, &[0.0], &[1.0]).unwrap();
        assert!((p0.euler()[1].to_degrees() - 19.0).abs() < 1e-9);
        assert!((e0[0] - 0.3).abs() < 1e-12);
    }
}
