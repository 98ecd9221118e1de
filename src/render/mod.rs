//! The one rasteriser: a z-buffered perspective triangle rasteriser that the synthetic
//! generator (`facecap-synth`) draws its images with and the runtime renders the tracked face
//! with (dense tracking, visibility, depth), plus the small vector helpers it needs.
//!
//! Camera space is the pinhole camera's frame (`face3d::camera`): x right, y down, z forward,
//! in the face model's units (millimetres). Pixels follow facecap's convention: 0-based, the
//! centre of the top-left pixel is (0, 0).

pub mod mesh;
pub mod raster;
pub mod uv;

pub use mesh::{cross, dot, normalize, sub, vertex_normals};
pub use raster::{
    rasterize, rasterize_depth, Cull, DepthBuffer, DepthImage, GBuffer, RasterParams, NO_TRIANGLE,
};
