//! What a training run did that a retrain does not reproduce (wall times, where it wrote and
//! from which config file) is kept beside the model in `<model>.run.json`, out of the
//! checksummed model file, so a model's bytes depend only on its data, config and seed and a
//! retrain can be checked byte for byte.

use crate::io::write_atomic_bytes;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// `models/x.bin` -> `models/x.bin.run.json`.
pub fn path_of(model: &Path) -> PathBuf {
    let mut name = model.file_name().unwrap_or_default().to_os_string();
    name.push(".run.json");
    model.with_file_name(name)
}

/// Writes the run facts of the model at `model` (atomically).
pub fn write(model: &Path, facts: &serde_json::Value) -> Result<()> {
    let path = path_of(model);
    let text = serde_json::to_string_pretty(facts).map_err(|e| Error::ModelFile {
        path: path.clone(),
        msg: format!("run facts: {e}"),
    })?;
    write_atomic_bytes(path, text.as_bytes())
}

/// The run facts beside `model`, if any were written and they parse.
pub fn read(model: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(path_of(model)).ok()?;
    serde_json::from_str(&text).ok()
}

/// The training time a run recorded: from the run facts, else from the `seconds` that models
/// written before the split kept in their metadata.
pub fn training_seconds(model: &Path, info: &serde_json::Value) -> Option<f64> {
    read(model)
        .and_then(|f| f.get("seconds").and_then(|v| v.as_f64()))
        .or_else(|| info.get("seconds").and_then(|v| v.as_f64()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_facts_sit_beside_the_model_and_take_precedence() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("m.bin");
        assert_eq!(path_of(&model), dir.path().join("m.bin.run.json"));
        let old = serde_json::json!({ "seconds": 3.0 });
        assert_eq!(training_seconds(&model, &old), Some(3.0));
        write(&model, &serde_json::json!({ "seconds": 1.5 })).unwrap();
        assert_eq!(training_seconds(&model, &old), Some(1.5));
        assert_eq!(training_seconds(&model, &serde_json::json!({})), Some(1.5));
    }
}
