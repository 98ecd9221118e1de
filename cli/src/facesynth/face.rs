//! Building the face the shots are rendered from, as the config's `[dataset]` section says.

use facecap_synth::config::{DatasetSection, FaceKind};
use facecap_synth::scene::test_head::TestHead;
use facecap_synth::scene::FaceSource;

pub fn build(section: &DatasetSection) -> anyhow::Result<Box<dyn FaceSource>> {
    match section.face {
        FaceKind::TestHead => Ok(Box::new(TestHead::default())),
        FaceKind::Morphable => anyhow::bail!(
            "the morphable face model is not merged into this build yet; use face = \"test-head\""
        ),
    }
}
