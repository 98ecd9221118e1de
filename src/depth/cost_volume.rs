//! The inverse-depth photometric cost volume of Eq. 5.10, accumulated frame by frame.
//!
//! For a reference pixel `u` and inverse depth `d`, the camera-space point is
//! `X_s = A^{-1} [u, 1] / d`; the head moves rigidly between frames, so it lands in a
//! measurement frame at `X_t = R X_s + t`, with the relative pose of [`RelativePose`]. The cost
//! is the mean absolute intensity difference over the measurement frames that see the point.
//! Cameras are pinhole (the tracker's model); distortion is not undone.

use super::Plane;
use crate::face3d::{Camera, Pose};
use crate::{Error, Result};
use rayon::prelude::*;

/// The sampled inverse depths: `levels` steps, uniform in inverse depth from `1 / far` (level
/// 0, normalised inverse depth 0) to `1 / near` (level `levels - 1`, normalised 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseDepthRange {
    /// Nearest depth, mm.
    pub near: f32,
    /// Farthest depth, mm.
    pub far: f32,
    pub levels: usize,
}

impl InverseDepthRange {
    pub fn new(near: f32, far: f32, levels: usize) -> Result<InverseDepthRange> {
        if !(near.is_finite() && near > 0.0 && far.is_finite() && far > near) {
            return Err(Error::invalid(
                "depth range",
                format!("{near}..{far} mm"),
                "needs 0 < near < far",
            ));
        }
        if levels < 3 {
            return Err(Error::invalid("levels", levels, "needs at least 3 levels"));
        }
        Ok(InverseDepthRange { near, far, levels })
    }

    /// Inverse depth (1/mm) at normalised inverse depth `x`.
    pub fn inverse_depth(&self, x: f32) -> f32 {
        1.0 / self.far + x * (1.0 / self.near - 1.0 / self.far)
    }

    /// Depth (mm) at normalised inverse depth `x`.
    pub fn depth(&self, x: f32) -> f32 {
        1.0 / self.inverse_depth(x)
    }

    /// Normalised inverse depth of a depth in mm (outside [0, 1] beyond the range).
    pub fn normalised(&self, depth_mm: f32) -> f32 {
        (1.0 / depth_mm - 1.0 / self.far) / (1.0 / self.near - 1.0 / self.far)
    }

    /// Normalised inverse depth of level `l`.
    pub fn level_x(&self, l: usize) -> f32 {
        l as f32 / (self.levels - 1) as f32
    }

    /// Spacing of the levels in normalised inverse depth.
    pub fn step(&self) -> f32 {
        1.0 / (self.levels - 1) as f32
    }
}

/// The rigid motion of head-fixed points from the reference (source) camera frame to a
/// measurement (target) frame. With the tracker's poses `X = R_s V + t_s` and `X = R_t V + t_t`
/// (model to camera), `R = R_t R_s^T` and `t = t_t - R t_s`: the thesis's `R^{-1} = R_t^T R_s`,
/// `t^{-1} = t_t - R_t^T t_s` written for camera-to-model rotations (Sec. 5.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelativePose {
    pub rotation: [[f32; 3]; 3],
    pub translation: [f32; 3],
}

impl RelativePose {
    pub fn between(source: &Pose, target: &Pose) -> RelativePose {
        let r = target.rotation * source.rotation.inverse();
        let t = target.translation - r * source.translation;
        let m = r.matrix();
        RelativePose {
            rotation: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
            translation: [t.x, t.y, t.z],
        }
    }

    /// The rotation angle, radians: the parallax a measurement frame brings.
    pub fn angle(&self) -> f32 {
        let r = &self.rotation;
        (((r[0][0] + r[1][1] + r[2][2]) - 1.0) * 0.5)
            .clamp(-1.0, 1.0)
            .acos()
    }
}

/// Per pixel and level, the sum of absolute photometric differences and the number of
/// measurement frames that saw the point. Layout: pixel-major, `(y * width + x) * levels + l`,
/// so the point-wise search reads one contiguous run per pixel.
#[derive(Clone, Debug)]
pub struct CostVolume {
    pub width: usize,
    pub height: usize,
    pub range: InverseDepthRange,
    pub camera: Camera,
    /// The reference image over the reconstructed window (the whole frame or a crop of it).
    pub reference: Plane,
    /// The window's top-left pixel in the frame, and the frame size every measurement must have.
    pub origin: [usize; 2],
    pub frame_size: [usize; 2],
    pub sum: Vec<f32>,
    pub count: Vec<f32>,
    /// Measurement frames accumulated so far.
    pub frames: usize,
}

/// The reference pixel's ray `A^{-1} [u, 1]` (pinhole).
#[inline]
pub fn ray(camera: &Camera, x: usize, y: usize) -> [f32; 3] {
    [
        (x as f32 - camera.cx) / camera.fx,
        (y as f32 - camera.cy) / camera.fy,
        1.0,
    ]
}

impl CostVolume {
    /// A volume over the whole reference frame.
    pub fn new(reference: Plane, camera: Camera, range: InverseDepthRange) -> CostVolume {
        let size = [reference.width, reference.height];
        CostVolume::window(reference, [0, 0], size, camera, range)
    }

    /// A volume over the window of a `frame_size` frame whose top-left pixel is `origin`;
    /// `reference` is the reference frame's crop to that window.
    pub fn window(
        reference: Plane,
        origin: [usize; 2],
        frame_size: [usize; 2],
        camera: Camera,
        range: InverseDepthRange,
    ) -> CostVolume {
        let n = reference.len() * range.levels;
        CostVolume {
            width: reference.width,
            height: reference.height,
            range,
            camera,
            reference,
            origin,
            frame_size,
            sum: vec![0.0; n],
            count: vec![0.0; n],
            frames: 0,
        }
    }

    /// Adds one measurement frame (Eq. 5.10): `target` seen by `camera` with the head at
    /// `pose` relative to the reference.
    pub fn accumulate(&mut self, target: &Plane, camera: &Camera, pose: &RelativePose) -> Result<()> {
        let [fw, fh] = self.frame_size;
        if target.width != fw || target.height != fh {
            return Err(Error::Dimension {
                context: format!(
                    "measurement frame {}x{} against the reference {fw}x{fh}",
                    target.width, target.height
                ),
                expected: fw * fh,
                got: target.len(),
            });
        }
        let (w, levels) = (self.width, self.range.levels);
        let (cref, range, reference) = (self.camera, self.range, &self.reference);
        let [ox, oy] = self.origin;
        let rhos: Vec<f32> = (0..levels)
            .map(|l| range.inverse_depth(range.level_x(l)))
            .collect();
        self.sum
            .par_chunks_mut(w * levels)
            .zip(self.count.par_chunks_mut(w * levels))
            .enumerate()
            .for_each(|(y, (srow, crow))| {
                for x in 0..w {
                    let f_r = reference.data[y * w + x];
                    let rotated = rotate_ray(pose, ray(&cref, x + ox, y + oy));
                    let base = x * levels;
                    let (s, c) = (&mut srow[base..base + levels], &mut crow[base..base + levels]);
                    for (l, &rho) in rhos.iter().enumerate() {
                        if let Some(f_t) = sample_rotated(target, camera, rotated, &pose.translation, rho) {
                            s[l] += (f_r - f_t).abs();
                            c[l] += 1.0;
                        }
                    }
                }
            });
        self.frames += 1;
        Ok(())
    }

    /// The mean costs (Eq. 5.10 divided by the frames that saw each point). A level no frame
    /// saw gets the pixel's highest seen cost, so it is never preferred; a pixel no frame saw
    /// at any level is flat (0), leaving it to the regulariser.
    pub fn mean_costs(&self) -> Result<Costs> {
        let levels = self.range.levels;
        let seen: Vec<f32> = self
            .count
            .par_chunks(levels)
            .map(|c| c.iter().fold(0.0f32, |m, &v| m.max(v)))
            .collect();
        // the means are formed twice (for the interval, then for the codes) rather than held as
        // f32: that would be twice the finished volume's memory at the peak
        Costs::from_pixels(self.width, self.height, levels, seen, |i, out| {
            let s = &self.sum[i * levels..(i + 1) * levels];
            let c = &self.count[i * levels..(i + 1) * levels];
            let mut max = 0.0f32;
            for l in 0..levels {
                if c[l] > 0.0 {
                    out[l] = s[l] / c[l];
                    max = max.max(out[l]);
                }
            }
            for l in 0..levels {
                if c[l] <= 0.0 {
                    out[l] = max;
                }
            }
        })
    }
}

/// The target intensity seen by reference ray `ray` at inverse depth `rho`, if it lands inside
/// the target image in front of its camera.
#[inline]
pub fn sample_target(
    target: &Plane,
    camera: &Camera,
    pose: &RelativePose,
    ray: [f32; 3],
    rho: f32,
) -> Option<f32> {
    sample_rotated(target, camera, rotate_ray(pose, ray), &pose.translation, rho)
}

/// `R ray`: the part of a reference ray's point in the target camera that does not change with
/// the inverse depth, formed once per pixel instead of once per level.
#[inline]
pub fn rotate_ray(pose: &RelativePose, ray: [f32; 3]) -> [f32; 3] {
    let r = &pose.rotation;
    [
        r[0][0] * ray[0] + r[0][1] * ray[1] + r[0][2] * ray[2],
        r[1][0] * ray[0] + r[1][1] * ray[1] + r[1][2] * ray[2],
        r[2][0] * ray[0] + r[2][1] * ray[1] + r[2][2] * ray[2],
    ]
}

/// [`sample_target`] from the rotated ray of [`rotate_ray`] (the same arithmetic, term for term).
#[inline]
pub fn sample_rotated(
    target: &Plane,
    camera: &Camera,
    rotated: [f32; 3],
    t: &[f32; 3],
    rho: f32,
) -> Option<f32> {
    // X_t = R ray / rho + t, scaled by rho > 0 (the projection is scale invariant).
    let bx = rotated[0] + rho * t[0];
    let by = rotated[1] + rho * t[1];
    let bz = rotated[2] + rho * t[2];
    if bz <= 0.0 {
        return None;
    }
    let u = camera.fx * bx / bz + camera.cx;
    let v = camera.fy * by / bz + camera.cy;
    target.bilinear(u, v)
}

/// Mean photometric costs per pixel and level (pixel-major, like [`CostVolume`]), stored as
/// 16-bit codes of the volume's cost interval: the point-wise search reads the whole volume
/// every iteration and is bound by memory, so half the bytes is nearly half the time. A code
/// is off its cost by at most half of [`Costs::scale`] (the interval over 65,535 steps).
#[derive(Clone, Debug)]
pub struct Costs {
    pub width: usize,
    pub height: usize,
    pub levels: usize,
    /// `cost = offset + code * scale`.
    pub codes: Vec<u16>,
    pub offset: f32,
    pub scale: f32,
    /// Per pixel, the most measurement frames that saw any of its levels.
    pub seen: Vec<f32>,
}

/// One pixel's costs: its run of codes and the volume's code-to-cost map.
#[derive(Clone, Copy, Debug)]
pub struct PixelCosts<'a> {
    pub codes: &'a [u16],
    pub offset: f32,
    pub scale: f32,
}

impl PixelCosts<'_> {
    pub fn len(&self) -> usize {
        self.codes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.codes.is_empty()
    }

    /// The cost at level `l`.
    #[inline]
    pub fn get(&self, l: usize) -> f32 {
        self.offset + self.codes[l] as f32 * self.scale
    }
}

impl Costs {
    /// Codes `values` (pixel-major, `width * height * levels` finite costs) to 16 bits.
    pub fn quantize(
        width: usize,
        height: usize,
        levels: usize,
        values: &[f32],
        seen: Vec<f32>,
    ) -> Result<Costs> {
        let n = width * height;
        if values.len() != n * levels || seen.len() != n {
            return Err(Error::Dimension {
                context: format!("costs of {width}x{height} pixels, {levels} levels"),
                expected: n * levels,
                got: if seen.len() != n { seen.len() } else { values.len() },
            });
        }
        Costs::from_pixels(width, height, levels, seen, |i, out| {
            out.copy_from_slice(&values[i * levels..(i + 1) * levels])
        })
    }

    /// Codes the costs `fill(i, run)` writes for each pixel `i`: one pass for the volume's
    /// interval, one for the codes.
    fn from_pixels(
        width: usize,
        height: usize,
        levels: usize,
        seen: Vec<f32>,
        fill: impl Fn(usize, &mut [f32]) + Sync,
    ) -> Result<Costs> {
        let n = width * height;
        let empty = (f32::INFINITY, f32::NEG_INFINITY, None);
        let (lo, hi, bad) = (0..n)
            .into_par_iter()
            .map_init(
                || vec![0.0f32; levels],
                |run, i| {
                    fill(i, run);
                    run.iter().fold(empty, |(a, b, bad), &v| {
                        (a.min(v), b.max(v), bad.or((!v.is_finite()).then_some(v)))
                    })
                },
            )
            .reduce(|| empty, |(a, b, x), (c, d, y)| (a.min(c), b.max(d), x.or(y)));
        if let Some(bad) = bad {
            return Err(Error::invalid("photometric cost", bad, "must be finite"));
        }
        let offset = if n * levels == 0 { 0.0 } else { lo };
        let scale = if hi > lo { (hi - lo) / u16::MAX as f32 } else { 0.0 };
        let inv = if scale > 0.0 { 1.0 / scale } else { 0.0 };
        let mut codes = vec![0u16; n * levels];
        codes.par_chunks_mut(levels.max(1)).enumerate().for_each_init(
            || vec![0.0f32; levels],
            |run, (i, out)| {
                fill(i, run);
                for (o, &v) in out.iter_mut().zip(run.iter()) {
                    *o = ((v - offset) * inv).round().clamp(0.0, u16::MAX as f32) as u16;
                }
            },
        );
        Ok(Costs {
            width,
            height,
            levels,
            codes,
            offset,
            scale,
            seen,
        })
    }

    pub fn pixel(&self, i: usize) -> PixelCosts<'_> {
        PixelCosts {
            codes: &self.codes[i * self.levels..(i + 1) * self.levels],
            offset: self.offset,
            scale: self.scale,
        }
    }

    /// Linear interpolation of pixel `i`'s costs at normalised inverse depth `x` (clamped).
    pub fn at(&self, i: usize, x: f32) -> f32 {
        super::search::interpolate(self.pixel(i), x)
    }

    /// Per pixel, the normalised inverse depth of the lowest cost (the data term alone).
    pub fn argmin(&self) -> Plane {
        let step = 1.0 / (self.levels - 1) as f32;
        let data = (0..self.width * self.height)
            .into_par_iter()
            .map(|i| {
                let c = self.pixel(i).codes;
                let mut best = 0;
                for l in 1..self.levels {
                    if c[l] < c[best] {
                        best = l;
                    }
                }
                best as f32 * step
            })
            .collect();
        Plane {
            width: self.width,
            height: self.height,
            data,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sixteen_bit_codes_are_within_half_a_step_of_the_costs() {
        let values: Vec<f32> = (0..6 * 5 * 7)
            .map(|i| 0.02 + ((i * 37 % 101) as f32 / 101.0).powi(3))
            .collect();
        let costs = Costs::quantize(6, 5, 7, &values, vec![1.0; 30]).unwrap();
        let hi = values.iter().cloned().fold(f32::MIN, f32::max);
        assert!((costs.scale - (hi - costs.offset) / 65535.0).abs() < 1e-12);
        for (i, &v) in values.iter().enumerate() {
            let got = costs.pixel(i / 7).get(i % 7);
            assert!((got - v).abs() <= 0.5 * costs.scale + 1e-7, "{i}: {got} vs {v}");
        }
        assert!((costs.at(3, 0.5) - 0.5 * (values[3 * 7 + 3] + values[3 * 7 + 3])).abs() < 1e-4);
        // a flat volume codes exactly
        let flat = Costs::quantize(2, 1, 3, &[0.25; 6], vec![1.0; 2]).unwrap();
        assert_eq!((flat.scale, flat.pixel(1).get(2)), (0.0, 0.25));
    }

    #[test]
    fn bad_costs_are_errors() {
        let err = Costs::quantize(2, 1, 3, &[0.1, 0.2, f32::NAN, 0.0, 0.0, 0.0], vec![1.0; 2]).unwrap_err();
        assert!(err.to_string().contains("finite"), "{err}");
        let err = Costs::quantize(2, 2, 3, &[0.1; 6], vec![1.0; 4]).unwrap_err();
        assert!(err.to_string().contains("2x2"), "{err}");
    }
}
