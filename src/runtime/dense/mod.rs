//! Dense photometric tracking with the face as prior (thesis Sec. 4.2.2 texture, 4.2.3,
//! 5.2.2; Algorithms 2 and 3): the person's texture learned from the video through the model's
//! UVs, the textured model rendered by the library's rasteriser, every visible frontal vertex
//! tracked by the Huber photometric difference between rendering and frame (Eq. 5.6, 5.9) with
//! DCT temporal smoothness (Eq. 5.7-5.8), and an occlusion test by forward-backward flow
//! between rendering and frame (Eq. 4.21-4.24) that keeps hands and glasses out of the solve.
//!
//! It runs after the landmark tracker (`runtime::track`) on the whole video and replaces the
//! tracked frames' pose, expression and landmarks.

pub mod flow;
pub mod image;
pub mod params;
pub mod photometric;
pub mod region;
pub mod sequence;
pub mod texture;
pub mod video;

pub use params::{DenseParams, DenseSpec, OcclusionParams};
pub use photometric::{solve_frame, vertex_term, FrameParams, SolveSettings, VertexData, VertexTerm};
pub use region::FaceRegion;
pub use sequence::{DenseFrame, DenseInput, DenseIteration, DenseTracker};
pub use texture::{FaceTexture, TextureBuilder, UvAtlas};
