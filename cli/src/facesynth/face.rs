//! Building the face the shots are rendered from, as the config's `[dataset]` section says.

use facecap_synth::config::{DatasetSection, FaceKind};
use facecap_synth::scene::morphable_face::MorphableFace;
use facecap_synth::scene::test_head::TestHead;
use facecap_synth::scene::FaceSource;

pub fn build(section: &DatasetSection) -> anyhow::Result<Box<dyn FaceSource>> {
    match section.face {
        FaceKind::TestHead => Ok(Box::new(TestHead::default())),
        FaceKind::Morphable => Ok(Box::new(MorphableFace::with_mean_face(
            section.n_id,
            section.n_exp,
            section.model_seed,
            section.mean_face,
        )?)),
    }
}
