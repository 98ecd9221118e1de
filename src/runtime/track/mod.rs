//! Video tracking (thesis Algorithm 1, Sec. 4.2.2 and 5.2.1): a face detector starts and
//! re-starts the track, the landmark model follows the face from frame to frame, the bilinear
//! face is fitted warm-started from the previous frame, blurry and failed frames are flagged
//! and kept out of the online estimate of the person's identity and the camera's focal
//! length, and pose and expression are smoothed over a short window.

pub mod adapt;
pub mod output;
pub mod params;
pub mod quality;
pub mod smooth;
pub mod tracker;
pub mod video;

pub use adapt::{AdaptEvent, UserAdaptation};
pub use output::{read_track, FrameRecord, OutputOptions, TrackWriter};
pub use params::{AdaptParams, LandmarkOutput, SmoothingMode, TrackBox, TrackMode, TrackParams, TrackSpec};
pub use tracker::{
    box_from_shape, landmark_box, mean_in_box, DetectorFinder, FaceFinder, FrameStatus, GivenBoxes,
    StepTimes, TrackedFrame, Tracker,
};
pub use video::{track_video, TrackSummary};
