//! The z-buffered triangle rasteriser lives in the library (`facecap::render::raster`), so the
//! runtime renders with the same code the synthetic images are drawn with; this module
//! re-exports it and draws a [`RenderMesh`].

use super::RenderMesh;
use facecap::face3d::Camera;
pub use facecap::render::raster::{Cull, GBuffer, RasterParams, NO_TRIANGLE};

/// Rasterises `mesh` (positions in camera space) into a `width x height` G-buffer.
pub fn rasterize(
    mesh: &RenderMesh,
    cam: &Camera,
    width: usize,
    height: usize,
    params: &RasterParams,
) -> GBuffer {
    facecap::render::rasterize(&mesh.positions, &mesh.triangles, cam, width, height, params)
}
