//! The photo's colours on the model (the texture generation of the thesis's Fig. 4.6, in
//! colour): each atlas texel the photo shows (the visibility test of
//! `facecap::render::uv::for_each_seen`) takes the photo's colour there; unseen texels take the
//! colour of their mirror image on the other half of the face when that was seen; the rest is
//! filled by push-pull from its surroundings. Every texel remembers which of the three it is,
//! so a rendered view can say how much of it was invented.

use super::fill::push_pull;
use facecap::face3d::{Camera, FaceModel, MirrorMap};
use facecap::render::uv::{for_each_seen, LiftParams, UvAtlas};
use facecap::render::DepthImage;
use image::RgbImage;

/// Where a texel's colour came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexelSource {
    /// Not on the model's UV chart (filled only so that bilinear lookups near the chart's edge
    /// stay defined).
    Outside,
    /// Seen in the photo.
    Seen,
    /// Copied from the seen mirror-image texel.
    Mirrored,
    /// Invented by the push-pull fill.
    Filled,
}

/// A colour UV map, 8-bit sRGB values as floats (no gamma change: it is resampled, not lit).
#[derive(Clone, Debug)]
pub struct ColourTexture {
    pub size: usize,
    pub rgb: Vec<[f32; 3]>,
    pub source: Vec<TexelSource>,
}

/// Bilinear colour of an image at a 0-based pixel position; `None` outside the pixel centres.
pub fn sample_rgb(img: &RgbImage, x: f32, y: f32) -> Option<[f32; 3]> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w == 0 || h == 0 {
        return None;
    }
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f32 && y <= (h - 1) as f32) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (ax, ay) = (x - x0 as f32, y - y0 as f32);
    let p = |xx: usize, yy: usize| img.get_pixel(xx as u32, yy as u32).0;
    let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
    Some([0, 1, 2].map(|k| {
        let top = a[k] as f32 * (1.0 - ax) + b[k] as f32 * ax;
        let bottom = c[k] as f32 * (1.0 - ax) + d[k] as f32 * ax;
        top * (1.0 - ay) + bottom * ay
    }))
}

impl ColourTexture {
    fn texel_coords(&self, uv: [f32; 2]) -> (f32, f32) {
        (uv[0] * self.size as f32 - 0.5, uv[1] * self.size as f32 - 0.5)
    }

    /// Bilinear colour at a UV coordinate, clamped to the map.
    pub fn sample(&self, uv: [f32; 2]) -> [f32; 3] {
        let n = self.size;
        let (x, y) = self.texel_coords(uv);
        let x = x.clamp(0.0, (n - 1) as f32);
        let y = y.clamp(0.0, (n - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(n - 1), (y0 + 1).min(n - 1));
        let (ax, ay) = (x - x0 as f32, y - y0 as f32);
        let t = |xx: usize, yy: usize| self.rgb[yy * n + xx];
        let (a, b, c, d) = (t(x0, y0), t(x1, y0), t(x0, y1), t(x1, y1));
        [0, 1, 2].map(|k| (a[k] * (1.0 - ax) + b[k] * ax) * (1.0 - ay) + (c[k] * (1.0 - ax) + d[k] * ax) * ay)
    }

    /// The source of the texel nearest a UV coordinate.
    pub fn source_at(&self, uv: [f32; 2]) -> TexelSource {
        let n = self.size;
        let (x, y) = self.texel_coords(uv);
        let x = x.round().clamp(0.0, (n - 1) as f32) as usize;
        let y = y.round().clamp(0.0, (n - 1) as f32) as usize;
        self.source[y * n + x]
    }

    /// Colour at a UV coordinate from seen texels only (bilinear weights renormalised over the
    /// seen neighbours); `None` when less than half the weight is seen.
    fn sample_seen(&self, uv: [f32; 2]) -> Option<[f32; 3]> {
        let n = self.size;
        let (x, y) = self.texel_coords(uv);
        if !(x >= 0.0 && y >= 0.0 && x <= (n - 1) as f32 && y <= (n - 1) as f32) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(n - 1), (y0 + 1).min(n - 1));
        let (ax, ay) = (x - x0 as f32, y - y0 as f32);
        let mut sum = [0.0f32; 3];
        let mut wsum = 0.0f32;
        for (xx, yy, w) in [
            (x0, y0, (1.0 - ax) * (1.0 - ay)),
            (x1, y0, ax * (1.0 - ay)),
            (x0, y1, (1.0 - ax) * ay),
            (x1, y1, ax * ay),
        ] {
            let i = yy * n + xx;
            if self.source[i] == TexelSource::Seen {
                for (s, c) in sum.iter_mut().zip(self.rgb[i]) {
                    *s += w * c;
                }
                wsum += w;
            }
        }
        (wsum >= 0.5).then(|| sum.map(|s| s / wsum))
    }

    /// Share of the atlas texels with each source: (seen, mirrored, filled).
    pub fn shares(&self) -> (f64, f64, f64) {
        let mut c = [0usize; 4];
        for s in &self.source {
            c[*s as usize] += 1;
        }
        let on = (c[1] + c[2] + c[3]).max(1) as f64;
        (c[1] as f64 / on, c[2] as f64 / on, c[3] as f64 / on)
    }
}

/// The photo's colour at every atlas texel it shows; the others are `Filled` placeholders (black)
/// until [`mirror_fill`] and [`fill_rest`] run.
pub fn lift_colour(
    atlas: &UvAtlas,
    model: &FaceModel,
    vertices: &[[f32; 3]],
    camera: &Camera,
    gbuffer: &(impl DepthImage + ?Sized),
    params: &LiftParams,
    image: &RgbImage,
) -> ColourTexture {
    let n = atlas.size;
    let mut tex = ColourTexture {
        size: n,
        rgb: vec![[0.0; 3]; n * n],
        source: vec![TexelSource::Outside; n * n],
    };
    for &t in &atlas.texels {
        tex.source[t as usize] = TexelSource::Filled;
    }
    for_each_seen(
        atlas,
        model,
        vertices,
        camera,
        gbuffer,
        params,
        None,
        |k, q, _, _| {
            if let Some(c) = sample_rgb(image, q[0], q[1]) {
                let t = atlas.texels[k] as usize;
                tex.rgb[t] = c;
                tex.source[t] = TexelSource::Seen;
            }
        },
    );
    tex
}

/// Twice the signed area of a UV triangle.
fn uv_area(a: [f32; 2], b: [f32; 2], c: [f32; 2]) -> f32 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Gives each unseen atlas texel the colour of its mirror image where that was seen: the same
/// barycentric point on the mirrored triangle, looked up through the mirrored vertices' UVs.
/// A mirrored triangle whose UV area differs from the original's by more than 2x (a seam or a
/// duplicated vertex matched to the wrong copy) is not used. Returns the texels filled.
pub fn mirror_fill(tex: &mut ColourTexture, atlas: &UvAtlas, model: &FaceModel, mirror: &MirrorMap) -> usize {
    let updates: Vec<(usize, [f32; 3])> = (0..atlas.len())
        .filter_map(|k| {
            let t = atlas.texels[k] as usize;
            if tex.source[t] == TexelSource::Seen {
                return None;
            }
            let tri = model.triangles[atlas.triangle[k] as usize];
            let m = [
                mirror.mirror[tri[0] as usize]?,
                mirror.mirror[tri[1] as usize]?,
                mirror.mirror[tri[2] as usize]?,
            ];
            let uv = |v: u32| model.uv[v as usize];
            let a0 = uv_area(uv(tri[0]), uv(tri[1]), uv(tri[2])).abs();
            let a1 = uv_area(uv(m[0]), uv(m[1]), uv(m[2])).abs();
            if !(a1 > 0.5 * a0 && a1 < 2.0 * a0) {
                return None;
            }
            let w = atlas.bary[k];
            let p = [0, 1].map(|i| w[0] * uv(m[0])[i] + w[1] * uv(m[1])[i] + w[2] * uv(m[2])[i]);
            tex.sample_seen(p).map(|c| (t, c))
        })
        .collect();
    for &(t, c) in &updates {
        tex.rgb[t] = c;
        tex.source[t] = TexelSource::Mirrored;
    }
    updates.len()
}

/// Fills every texel neither seen nor mirrored (off-chart texels too, for clean bilinear lookups
/// at the chart's edges) by push-pull from the known ones.
pub fn fill_rest(tex: &mut ColourTexture) {
    let known: Vec<bool> = tex
        .source
        .iter()
        .map(|s| matches!(s, TexelSource::Seen | TexelSource::Mirrored))
        .collect();
    push_pull(&mut tex.rgb, &known, tex.size, tex.size);
}
