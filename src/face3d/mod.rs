//! The 3D face vocabulary: data tensors and their N-mode SVD into a bilinear core, blendshapes,
//! camera and head pose, convex-hull contour landmarks, the face model and mesh writers.
//!
//! Axes (model and camera space alike): x to the image right (the subject's left in a frontal
//! view), y down, z away from the camera. Triangles wind counter-clockwise seen from outside the
//! surface: the right-handed cross product `(b - a) × (c - a)` points outward.

pub mod bilinear;
pub mod blendshapes;
pub mod camera;
pub mod contour;
pub mod face_model;
pub mod landmark_model;
pub mod landmarks;
pub mod mesh_io;
pub mod symmetry;
pub mod tensor;

pub use bilinear::BilinearCore;
pub use blendshapes::{Blendshapes, DeltaBlendshapes};
pub use camera::{Camera, Pose};
pub use contour::{convex_hull, sample_contour, ContourRows};
pub use face_model::{FaceModel, FaceModelArrays, FaceModelMeta};
pub use landmark_model::LandmarkModel;
pub use landmarks::LandmarkMap;
pub use mesh_io::{write_obj, write_ply};
pub use symmetry::MirrorMap;
pub use tensor::Tensor3;
