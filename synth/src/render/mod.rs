//! The CPU renderer: procedural albedo and lighting, backgrounds, occluders and image
//! degradations around the library's z-buffered rasteriser (`facecap::render`, re-exported
//! here as `raster`).
//!
//! Camera space is the pinhole camera's frame: x right, y down, z forward (into the scene), in
//! the face model's units (millimetres). Pixels follow facecap's convention: 0-based, the centre
//! of the top-left pixel is (0, 0).

pub mod accessories;
pub mod albedo;
pub mod backdrop;
pub mod background;
pub mod degrade;
pub mod hand;
pub mod lighting;
pub mod noise;
pub mod occluder;
pub mod primitives;
pub mod raster;
pub mod shade;

pub use albedo::{Appearance, Material};
pub use facecap::face3d::Camera;
pub use facecap::render::{cross, dot, normalize, sub};
pub use lighting::Light;
pub use occluder::{Occluder, OccluderShape};
pub use raster::{Cull, GBuffer, RasterParams, NO_TRIANGLE};

/// A triangle mesh ready to draw: positions in camera space, a material per vertex and a solid
/// texture coordinate per vertex (the vertex in the face's own frame, so skin noise sticks to the
/// face when it moves).
#[derive(Clone, Debug, Default)]
pub struct RenderMesh {
    pub positions: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    pub materials: Vec<Material>,
    pub texcoords: Vec<[f32; 3]>,
}

impl RenderMesh {
    /// Appends another mesh (an accessory such as glasses), renumbering its triangles.
    pub fn append(&mut self, other: &RenderMesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.materials.extend_from_slice(&other.materials);
        self.texcoords.extend_from_slice(&other.texcoords);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Area-weighted vertex normals, oriented by the triangles' winding.
    pub fn vertex_normals(&self) -> Vec<[f32; 3]> {
        facecap::render::vertex_normals(&self.positions, &self.triangles)
    }
}

/// 8-bit display values (gamma 2.2, as `Canvas::to_rgb8` writes them) to linear intensity.
pub fn linear_from_8bit() -> [f32; 256] {
    let mut lut = [0f32; 256];
    for (i, v) in lut.iter_mut().enumerate() {
        *v = (i as f32 / 255.0).powf(2.2);
    }
    lut
}

/// A linear-RGB float image, row-major; converted to 8-bit sRGB-like values only at the end.
#[derive(Clone, Debug, PartialEq)]
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    pub data: Vec<[f32; 3]>,
}

impl Canvas {
    pub fn new(width: usize, height: usize, fill: [f32; 3]) -> Self {
        Canvas {
            width,
            height,
            data: vec![fill; width * height],
        }
    }

    /// 8-bit RGB with a 1/2.2 display gamma.
    pub fn to_rgb8(&self) -> image::RgbImage {
        let mut lut = [0u8; 1025];
        for (i, v) in lut.iter_mut().enumerate() {
            *v = ((i as f32 / 1024.0).powf(1.0 / 2.2) * 255.0 + 0.5) as u8;
        }
        let mut buf = Vec::with_capacity(self.data.len() * 3);
        for px in &self.data {
            for c in px {
                buf.push(lut[(c.clamp(0.0, 1.0) * 1024.0) as usize]);
            }
        }
        image::RgbImage::from_raw(self.width as u32, self.height as u32, buf)
            .unwrap_or_else(|| image::RgbImage::new(self.width as u32, self.height as u32))
    }

    /// Back from 8-bit RGB (after a JPEG round trip), inverting `to_rgb8`'s gamma.
    pub fn from_rgb8(img: &image::RgbImage) -> Self {
        let lut = linear_from_8bit();
        Canvas {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img
                .pixels()
                .map(|p| [lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]])
                .collect(),
        }
    }
}
