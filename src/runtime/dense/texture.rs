//! The person's texture, learned from the video (Sec. 4.2.2 "Average texture estimation",
//! Sec. 5.2.2): a grey-level UV map lifted from tracked frames through the model's UVs, with a
//! per-texel visibility test (depth against the rendered mesh, back faces and grazing angles
//! excluded). The coarse pass keeps a running mean (no frames held); after a dense pass the
//! median over the good frames gives a sharper map. The eyes and the mouth interior are
//! outside the [`FaceRegion`] and stay untextured (masked out).
//!
//! Never reads the synthetic generator: the texture comes from frames and tracked parameters.

use super::image::GrayF32;
use super::region::FaceRegion;
use crate::face3d::{Camera, FaceModel};
pub use crate::render::uv::{
    away_from_edges, depth_visible, for_each_seen, render_depth, render_gbuffer, seen, LiftParams, UvAtlas,
};
use crate::render::DepthImage;
use rayon::prelude::*;

impl UvAtlas {
    /// The atlas of the dense region's triangles.
    pub fn new(model: &FaceModel, region: &FaceRegion, size: usize) -> UvAtlas {
        UvAtlas::of_triangles(model, &region.triangle, size)
    }
}

/// Where a bilinear sample of a `size x size` map at `uv` reads: the row-major index of its
/// upper-left texel (the others are `+1`, `+size`, `+size+1`) and the fractions; `None` off the
/// map.
fn bilinear_corner(size: usize, uv: [f32; 2]) -> Option<(usize, f32, f32)> {
    let (x, y) = (uv[0] * size as f32 - 0.5, uv[1] * size as f32 - 0.5);
    if !(x >= 0.0 && y >= 0.0) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    if x0 + 1 >= size || y0 + 1 >= size {
        return None;
    }
    Some((y0 * size + x0, x - x0 as f32, y - y0 as f32))
}

/// The atlas's texels that [`FaceTexture::sample`] reads at any of `uvs`, in atlas order: a
/// texture lifted through it gives the samples at `uvs` exactly as the whole atlas's would
/// (each texel is lifted on its own).
pub fn atlas_sampled_at(atlas: &UvAtlas, uvs: &[[f32; 2]]) -> UvAtlas {
    let mut read = vec![false; atlas.size * atlas.size];
    for &uv in uvs {
        if let Some((i, _, _)) = bilinear_corner(atlas.size, uv) {
            for j in [i, i + 1, i + atlas.size, i + atlas.size + 1] {
                read[j] = true;
            }
        }
    }
    let keep: Vec<bool> = atlas.texels.iter().map(|&t| read[t as usize]).collect();
    atlas.retain(&keep)
}

/// A grey-level UV map; `None` texels were never seen.
#[derive(Clone, Debug, PartialEq)]
pub struct FaceTexture {
    pub size: usize,
    pub value: Vec<Option<f32>>,
}

impl FaceTexture {
    /// Bilinear value at a UV coordinate; `None` when a neighbouring texel is unknown.
    pub fn sample(&self, uv: [f32; 2]) -> Option<f32> {
        let (i, fx, fy) = bilinear_corner(self.size, uv)?;
        let (a, b, c, d) = (
            self.value[i]?,
            self.value[i + 1]?,
            self.value[i + self.size]?,
            self.value[i + self.size + 1]?,
        );
        Some((a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy)
    }

    /// The texture at each listed vertex (through its UV).
    pub fn at_vertices(&self, model: &FaceModel, vertices: &[usize]) -> Vec<Option<f32>> {
        vertices.iter().map(|&v| self.sample(model.uv[v])).collect()
    }

    pub fn known(&self) -> usize {
        self.value.iter().filter(|v| v.is_some()).count()
    }

    /// [`Self::mean_abs_difference`] after the best affine map `a x + b` of this texture onto
    /// `other` (least squares over the shared texels): the difference a per-frame gain and
    /// bias cannot tell apart is left out, so textures with their lighting undone and raw
    /// lifted ones compare on their content.
    pub fn mean_abs_difference_affine(&self, other: &FaceTexture) -> (f64, usize) {
        let pairs: Vec<(f64, f64)> = self
            .value
            .iter()
            .zip(&other.value)
            .filter_map(|(a, b)| Some((a.as_ref().copied()? as f64, b.as_ref().copied()? as f64)))
            .collect();
        let n = pairs.len() as f64;
        if pairs.len() < 2 {
            return (f64::NAN, pairs.len());
        }
        let (sx, sy) = pairs.iter().fold((0.0, 0.0), |(sx, sy), (x, y)| (sx + x, sy + y));
        let (mx, my) = (sx / n, sy / n);
        let (sxx, sxy) = pairs.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
            (a + (x - mx) * (x - mx), b + (x - mx) * (y - my))
        });
        let gain = if sxx > 0.0 { sxy / sxx } else { 1.0 };
        let err = pairs
            .iter()
            .map(|(x, y)| (gain * (x - mx) + my - y).abs())
            .sum::<f64>()
            / n;
        (err, pairs.len())
    }

    /// Mean absolute difference over the texels both maps know, and how many they share.
    pub fn mean_abs_difference(&self, other: &FaceTexture) -> (f64, usize) {
        let (mut sum, mut n) = (0.0f64, 0usize);
        for (a, b) in self.value.iter().zip(&other.value) {
            if let (Some(a), Some(b)) = (a, b) {
                sum += (a - b).abs() as f64;
                n += 1;
            }
        }
        (if n > 0 { sum / n as f64 } else { f64::NAN }, n)
    }
}

/// One frame as the texture sees it: the model's vertices in camera space, the camera, the
/// frame, and the depth of the whole mesh (the depth test's reference).
pub struct FrameView<'a> {
    pub vertices: &'a [[f32; 3]],
    pub camera: &'a Camera,
    pub image: &'a GrayF32,
    pub depth: &'a dyn DepthImage,
}

/// The frame's grey level at every region texel it shows (`None`: hidden, grazing, outside
/// the frame, or on a vertex listed in `excluded`), passed through `correct(value, model
/// triangle, barycentric weights)` (`None` drops the texel).
pub fn lift(
    atlas: &UvAtlas,
    model: &FaceModel,
    view: &FrameView,
    params: &LiftParams,
    excluded: Option<&[bool]>,
    mut correct: impl FnMut(f32, [u32; 3], [f32; 3]) -> Option<f32>,
) -> Vec<Option<f32>> {
    let mut out = vec![None; atlas.len()];
    for_each_seen(
        atlas,
        model,
        view.vertices,
        view.camera,
        view.depth,
        params,
        excluded,
        |k, q, tri, w| out[k] = view.image.sample(q[0], q[1]).and_then(|v| correct(v, tri, w)),
    );
    out
}

/// Accumulates lifted frames: the running mean (coarse pass) and, for frames marked good, the
/// samples a per-texel median needs (dense pass).
#[derive(Clone, Debug)]
pub struct TextureBuilder {
    size: usize,
    texels: Vec<u32>,
    sum: Vec<f32>,
    count: Vec<u32>,
    /// Per kept frame, per region texel: the grey level rounded into 1..=255, 0 when unseen.
    kept: Vec<Vec<u8>>,
}

impl TextureBuilder {
    pub fn new(atlas: &UvAtlas) -> TextureBuilder {
        TextureBuilder {
            size: atlas.size,
            texels: atlas.texels.clone(),
            sum: vec![0.0; atlas.len()],
            count: vec![0; atlas.len()],
            kept: Vec::new(),
        }
    }

    /// Adds one lifted frame to the mean; `keep` also stores it for the median.
    pub fn add(&mut self, lifted: &[Option<f32>], keep: bool) {
        for ((s, c), v) in self.sum.iter_mut().zip(&mut self.count).zip(lifted) {
            if let Some(v) = v {
                *s += v;
                *c += 1;
            }
        }
        if keep {
            self.kept.push(
                lifted
                    .iter()
                    .map(|v| v.map_or(0, |v| v.round().clamp(1.0, 255.0) as u8))
                    .collect(),
            );
        }
    }

    pub fn frames_kept(&self) -> usize {
        self.kept.len()
    }

    fn map(&self, values: impl Iterator<Item = Option<f32>>) -> FaceTexture {
        let mut value = vec![None; self.size * self.size];
        for (&t, v) in self.texels.iter().zip(values) {
            value[t as usize] = v;
        }
        FaceTexture {
            size: self.size,
            value,
        }
    }

    /// The running mean over every frame added; texels seen fewer than `min_count` times are
    /// unknown.
    pub fn mean(&self, min_count: u32) -> FaceTexture {
        self.map(
            self.sum
                .iter()
                .zip(&self.count)
                .map(|(&s, &c)| (c >= min_count.max(1)).then(|| s / c as f32)),
        )
    }

    /// The per-texel median over the kept frames that saw it (Sec. 5.2.2: the median of the
    /// extracted surface maps as a robust texture).
    pub fn median(&self, min_count: u32) -> FaceTexture {
        let values: Vec<Option<f32>> = (0..self.texels.len())
            .into_par_iter()
            .map_init(
                || Vec::with_capacity(self.kept.len()),
                |buf, k| {
                    buf.clear();
                    buf.extend(self.kept.iter().map(|f| f[k]).filter(|&v| v > 0));
                    if buf.len() < min_count.max(1) as usize {
                        return None;
                    }
                    // The middle order statistics without a sort: after the selection every
                    // value left of `m` is at most `buf[m]`, so the lower middle is their largest.
                    let (m, odd) = (buf.len() / 2, buf.len() % 2 == 1);
                    let (left, &mut upper, _) = buf.select_nth_unstable(m);
                    Some(match left.iter().max() {
                        Some(&lower) if !odd => 0.5 * (lower as f32 + upper as f32),
                        _ => upper as f32,
                    })
                },
            )
            .collect();
        self.map(values.into_iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_affine_difference_ignores_gain_and_bias() {
        let a = FaceTexture {
            size: 2,
            value: vec![Some(10.0), Some(20.0), Some(40.0), None],
        };
        let b = FaceTexture {
            size: 2,
            value: vec![Some(15.0), Some(35.0), Some(78.0), Some(1.0)],
        };
        let (raw, n) = a.mean_abs_difference(&b);
        assert_eq!(n, 3);
        assert!((raw - (5.0 + 15.0 + 38.0) / 3.0).abs() < 1e-9);
        // b is 2 a - 5 with 3 grey levels added to one texel: the fit leaves less than that.
        let (affine, n) = a.mean_abs_difference_affine(&b);
        assert_eq!(n, 3);
        assert!(affine > 0.0 && affine < 3.0, "{affine}");
        let exact = FaceTexture {
            size: 2,
            value: vec![Some(15.0), Some(35.0), Some(75.0), None],
        };
        assert!(a.mean_abs_difference_affine(&exact).0 < 1e-9);
    }

    #[test]
    fn the_texels_sampled_at_some_uvs_give_those_samples() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let size = 16;
        // Every texel but one corner block of the map is in the atlas.
        let texels: Vec<u32> = (0..(size * size) as u32)
            .filter(|t| t % 16 > 2 || t / 16 > 2)
            .collect();
        let atlas = UvAtlas {
            size,
            triangle: vec![0; texels.len()],
            bary: vec![[1.0, 0.0, 0.0]; texels.len()],
            texels,
        };
        let full = FaceTexture {
            size,
            value: (0..size * size)
                .map(|t| {
                    atlas
                        .texels
                        .contains(&(t as u32))
                        .then(|| rng.gen_range(0.0..255.0f32))
                })
                .collect(),
        };
        let uvs: Vec<[f32; 2]> = (0..40)
            .map(|_| [rng.gen_range(-0.1..1.1), rng.gen_range(-0.1..1.1)])
            .collect();
        let part = atlas_sampled_at(&atlas, &uvs);
        assert!(
            part.len() < atlas.len() / 2 && part.len() >= 40,
            "{} of {}",
            part.len(),
            atlas.len()
        );
        let mut known = FaceTexture {
            size,
            value: vec![None; size * size],
        };
        for &t in &part.texels {
            known.value[t as usize] = full.value[t as usize];
        }
        let mut sampled = 0;
        for &uv in &uvs {
            assert_eq!(known.sample(uv), full.sample(uv), "at {uv:?}");
            sampled += usize::from(full.sample(uv).is_some());
        }
        // Samples off the map, on the missing block and inside it all occurred.
        assert!(sampled > 20 && sampled < uvs.len(), "{sampled}");
    }

    #[test]
    fn mean_and_median_of_three_lifted_frames_by_hand() {
        let atlas = UvAtlas {
            size: 2,
            texels: vec![0, 3],
            triangle: vec![0, 0],
            bary: vec![[1.0, 0.0, 0.0]; 2],
        };
        let mut b = TextureBuilder::new(&atlas);
        b.add(&[Some(10.0), None], true);
        b.add(&[Some(20.0), Some(5.0)], true);
        b.add(&[Some(90.0), None], true);
        let mean = b.mean(1);
        assert_eq!(mean.value, vec![Some(40.0), None, None, Some(5.0)]);
        let median = b.median(1);
        assert_eq!(median.value, vec![Some(20.0), None, None, Some(5.0)]);
        // An even count: the mean of the two middle values.
        let mut even = b.clone();
        even.add(&[Some(30.0), Some(7.0)], true);
        assert_eq!(even.median(1).value, vec![Some(25.0), None, None, Some(6.0)]);
        // Texel 3 was seen once: unknown when two sightings are required.
        assert_eq!(b.median(2).value[3], None);
        assert_eq!(b.mean(2).value[3], None);
    }
}
