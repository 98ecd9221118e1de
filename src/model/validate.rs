//! The one validation step every model reader runs after decoding, so a file whose checksum is
//! right but whose content is not (edited metadata, a relabelled kind, reshaped arrays, a stage
//! left out of the layout) is refused before inference allocates or computes anything from it.
//!
//! What it checks, for every kind of model:
//! - the landmark scheme ([`LandmarkScheme::check`]), the HOG parameters and the face crop
//!   against the same `check()` rules a training config goes through;
//! - that the file's kind says what the content is (an `sdm` holds no descent domains);
//! - that the file holds exactly the arrays the layout implies, each with the implied shape;
//! - that every floating-point array is finite.
//!
//! Every error is an [`Error::ModelFile`] naming the file.

use super::cascade::CascadeModel;
use super::domain::DomainRule;
use super::file::ModelFile;
use super::scdm::{Block, ScdmModel, SCDM_KIND};
use crate::features::FaceCrop;
use crate::features::HogParams;
use crate::scheme::LandmarkScheme;
use crate::{Error, Result};
use std::collections::BTreeMap;

/// What a decoded model shows the validator.
pub trait ModelContent {
    fn scheme(&self) -> &LandmarkScheme;
    fn hog(&self) -> &HogParams;
    fn crop(&self) -> &FaceCrop;
    /// Every array the decoded layout implies, with its shape; the file must hold exactly these.
    fn expected_arrays(&self) -> Vec<(String, Vec<usize>)>;
    /// Why the file's `kind` does not describe this content, if it does not.
    fn kind_mismatch(&self, kind: &str) -> Option<String>;
}

/// Why the stages' rules (`names`, in order) do not fit a `kind` model whose rule is `rule`:
/// every stage uses `rule`, except that a GSDM may stop partitioning after its first stage
/// (`partition_stages`) and use the global map (`none`) from there on, never domains again.
fn stage_rule_mismatch(kind: &str, rule: &str, names: &[&str]) -> Option<String> {
    let partitioned = names.iter().take_while(|&&n| n == rule).count();
    let global_tail_allowed = rule != "none" && partitioned > 0;
    let k = if global_tail_allowed {
        partitioned + names[partitioned..].iter().position(|&n| n != "none")?
    } else if partitioned < names.len() {
        partitioned
    } else {
        return None;
    };
    Some(format!(
        "stage {k} uses the `{}` rule, a `{kind}` model uses `{rule}` (or the global map `none` after its first partitioned stages)",
        names[k]
    ))
}

/// Checks a decoded `model` against its `file`; returns it when valid, else an error naming the
/// file. Both model readers end with this call.
pub fn validated<M: ModelContent>(file: &ModelFile, model: M) -> Result<M> {
    check(file, &model).map_err(|msg| Error::ModelFile {
        path: file.path().to_path_buf(),
        msg,
    })?;
    Ok(model)
}

fn check(file: &ModelFile, model: &dyn ModelContent) -> std::result::Result<(), String> {
    let param = |what: &str, e: Error| format!("{what}: {e}");
    model.scheme().check().map_err(|e| param("landmark scheme", e))?;
    model.hog().check().map_err(|e| param("hog", e))?;
    model.crop().check().map_err(|e| param("crop", e))?;
    if let Some(why) = model.kind_mismatch(file.kind()) {
        return Err(format!(
            "kind `{}` disagrees with the content: {why}",
            file.kind()
        ));
    }
    let expected: BTreeMap<String, Vec<usize>> = model.expected_arrays().into_iter().collect();
    for name in file.names() {
        let Some(shape) = expected.get(name) else {
            return Err(format!(
                "array `{name}` is not part of the layout in the metadata (a stage or domain the \
                 layout does not list?)"
            ));
        };
        let (_, dims) = file
            .info(name)
            .ok_or_else(|| format!("array `{name}` vanished"))?;
        if dims != shape.as_slice() {
            return Err(format!(
                "array `{name}` has shape {dims:?}, the layout implies {shape:?}"
            ));
        }
        if let Some(i) = file.first_non_finite(name) {
            return Err(format!("array `{name}` element {i} is not a finite number"));
        }
    }
    if let Some(missing) = expected.keys().find(|n| file.info(n).is_none()) {
        return Err(format!("array `{missing}` that the layout implies is missing"));
    }
    Ok(())
}

impl ModelContent for CascadeModel {
    fn scheme(&self) -> &LandmarkScheme {
        &self.scheme
    }

    fn hog(&self) -> &HogParams {
        &self.hog
    }

    fn crop(&self) -> &FaceCrop {
        &self.crop
    }

    fn expected_arrays(&self) -> Vec<(String, Vec<usize>)> {
        let (_, arrays) = self.to_parts();
        arrays.into_iter().map(|a| (a.name, a.shape)).collect()
    }

    fn kind_mismatch(&self, kind: &str) -> Option<String> {
        let rule = match kind {
            "sdm" => "none",
            "gsdm-pca" => "pca",
            "gsdm-sc" => "sign-correlation",
            other => return Some(format!("`{other}` is not a landmark cascade")),
        };
        let names: Vec<&str> = self
            .cascade
            .stages
            .iter()
            .map(|st| st.rule.kind().name())
            .collect();
        if let Some(why) = stage_rule_mismatch(kind, rule, &names) {
            return Some(why);
        }
        for (k, st) in self.cascade.stages.iter().enumerate() {
            // The bound of the config's `components` (CcaParams::check): 2^r domains.
            if let DomainRule::SignCorrelation { r, .. } = &st.rule {
                if !(1..=8).contains(r) {
                    return Some(format!("stage {k} has {r} components (1..=8)"));
                }
            }
        }
        if self.cascade.stages.is_empty() {
            return Some("no stages".into());
        }
        None
    }
}

impl ModelContent for ScdmModel {
    fn scheme(&self) -> &LandmarkScheme {
        &self.scheme
    }

    fn hog(&self) -> &HogParams {
        &self.hog
    }

    fn crop(&self) -> &FaceCrop {
        &self.crop
    }

    fn expected_arrays(&self) -> Vec<(String, Vec<usize>)> {
        let c = &self.geometry.landmarks.core;
        let transposed = |m: &nalgebra::DMatrix<f32>| vec![m.ncols(), m.nrows()];
        let mut out = vec![
            ("core".to_string(), c.core().dims().to_vec()),
            ("u_id".to_string(), transposed(c.u_id())),
            ("u_exp".to_string(), transposed(c.u_exp())),
            ("sigma_id".to_string(), vec![c.sigma_id().len()]),
            ("sigma_exp".to_string(), vec![c.sigma_exp().len()]),
            ("mean".to_string(), vec![self.mean.to_flat().len()]),
            ("phi_star".to_string(), vec![self.phi_star.len()]),
        ];
        for (k, st) in self.stages.iter().enumerate() {
            let p = &st.projection;
            out.push((format!("stage{k}.basis"), vec![p.rows, p.d_in]));
            for (d, maps) in st.domains.iter().enumerate() {
                for (b, m) in Block::ALL.iter().zip(maps) {
                    let pre = format!("stage{k}.d{d}.{}", b.name());
                    out.push((format!("{pre}.w"), vec![m.d_out, m.d_in]));
                    out.push((format!("{pre}.b"), vec![m.d_out]));
                }
            }
        }
        out
    }

    fn kind_mismatch(&self, kind: &str) -> Option<String> {
        if kind != SCDM_KIND {
            return Some(format!("an SCDM model is of kind `{SCDM_KIND}`"));
        }
        if !self.hog.stage_scales.is_empty() {
            return Some("an SCDM model samples every stage at the same scales (no stage_scales)".into());
        }
        if self.stages.is_empty() {
            return Some("no stages".into());
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::stage_rule_mismatch;

    #[test]
    fn a_gsdm_may_end_on_global_stages_but_not_start_on_them_or_partition_again() {
        let sc = "sign-correlation";
        let ok = |names: &[&str]| stage_rule_mismatch("gsdm-sc", sc, names);
        assert_eq!(ok(&[sc, sc, sc]), None);
        assert_eq!(ok(&[sc, "none", "none"]), None);
        let first = ok(&["none", sc]).unwrap();
        assert!(first.starts_with("stage 0 uses the `none` rule"), "{first}");
        let again = ok(&[sc, "none", sc]).unwrap();
        assert!(
            again.starts_with("stage 2 uses the `sign-correlation` rule"),
            "{again}"
        );
        let other = ok(&[sc, "pca"]).unwrap();
        assert!(other.starts_with("stage 1 uses the `pca` rule"), "{other}");
        // SDM has no partitioned stages to end.
        assert_eq!(stage_rule_mismatch("sdm", "none", &["none", "none"]), None);
        let sdm = stage_rule_mismatch("sdm", "none", &["none", sc]).unwrap();
        assert!(
            sdm.starts_with("stage 1 uses the `sign-correlation` rule"),
            "{sdm}"
        );
    }
}
