//! Hyperparameters of the depth reconstruction, validated once into a [`DepthSpec`].
//! `configs/depth.toml` documents every key; a test holds it equal to the defaults.

pub use super::align::AlignParams;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// The face-prior method of Sec. 5.3 or the generic DTAM baseline it is measured against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SearchMode {
    /// Search ranges from the rendered face (rules 1-3, Eq. 5.14-5.16).
    FacePrior,
    /// Newcombe et al. 2011: the full cost volume everywhere, no rules.
    Dtam,
}

/// Rules 1-3 of the face prior (Sec. 5.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PriorParams {
    /// Rule 1: the search radius in front of the face model is `radius_min_mm +
    /// radius_gain_mm * e`, `e` the photometric error at the model's depth (mean absolute
    /// intensity difference, intensities in [0, 1]). The gain was chosen on depth-video-1
    /// with both the oracle and the landmark track (300 -> 100: scale-aligned RMSE 12.02 ->
    /// 11.40 and 19.88 -> 17.91 mm there) and checked on videos 2 and 3 (README).
    pub radius_min_mm: f32,
    pub radius_gain_mm: f32,
    /// Rule 3 allows only points in front of the model (`d < r`); this much behind it is
    /// still searched, for the tracking error of the model itself.
    pub behind_mm: f32,
    /// Rule 2: keep the model's depth where the best cost is within this of the cost there.
    pub skip_eps: f32,
}

impl Default for PriorParams {
    fn default() -> Self {
        PriorParams {
            radius_min_mm: 4.0,
            radius_gain_mm: 100.0,
            behind_mm: 4.0,
            skip_eps: 0.002,
        }
    }
}

/// Expression clusters (Sec. 5.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterParams {
    /// A frame joins a cluster only if the cluster's standard deviation (root mean square of
    /// the per-coefficient standard deviations) stays below this.
    pub max_std: f64,
    /// A cluster needs this many frames (the reference plus measurements) to be reconstructed.
    pub min_frames: usize,
    /// ... and its measurement frames must turn the head by at least this much (degrees)
    /// relative to the reference, in the best frame: without parallax depth is unobservable.
    pub min_parallax_deg: f64,
    /// Measurement frames turned further than this from the reference are left out: past it,
    /// self-occlusion and shading changes break the photometric consistency of Eq. 5.10.
    pub max_parallax_deg: f64,
    /// At most this many measurement frames per cluster (the ones with the most parallax).
    pub max_measurements: usize,
}

impl Default for ClusterParams {
    fn default() -> Self {
        ClusterParams {
            max_std: 0.1,
            min_frames: 4,
            min_parallax_deg: 2.0,
            max_parallax_deg: 15.0,
            max_measurements: 24,
        }
    }
}

/// User-facing options; [`DepthParams::check`] validates them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthParams {
    pub mode: SearchMode,
    /// Inverse-depth samples of the cost volume (Eq. 5.10).
    pub levels: usize,
    /// The volume spans the face model's depths extended by these margins, mm.
    pub near_margin_mm: f32,
    pub far_margin_mm: f32,
    /// Alternations of Eq. 5.20 and Eq. 5.21.
    pub iterations: usize,
    /// Primal step `tau` and dual step `sigma` of Eq. 5.20. Defaults satisfy Chambolle and
    /// Pock's `sigma tau L^2 <= 1` with `L^2 = 8`, the squared norm bound of the forward-difference
    /// gradient. The thesis prints `tau = 0.01, sigma = tau / L^2, L = 8, theta = 1`; measured on
    /// the noisy-surface test those move D by a few percent in 100 iterations (RMSE 0.058 against
    /// 0.059 noise), the defaults here reach 0.016.
    pub tau: f32,
    pub sigma: f32,
    /// Coupling `theta` of Eq. 5.12 at the first iteration, its floor, and the factor it is
    /// multiplied by after each iteration (DTAM's annealing; 1 keeps it fixed). Annealing lets
    /// alpha and D agree at the end (Eq. 5.15-5.16 then shrink the search to a few levels).
    pub theta_start: f32,
    pub theta_end: f32,
    pub theta_decay: f32,
    /// Weight `lambda` of the data term.
    pub lambda: f32,
    /// Huber `eps` in cost-volume levels ("set based on the search grid").
    pub huber_levels: f32,
    /// Edge weights `G = exp(-edge_alpha |grad F|^edge_beta)`.
    pub edge_alpha: f32,
    pub edge_beta: f32,
    /// Eq. 5.15-5.16: narrow each pixel's search as theta falls.
    pub shrink: bool,
    /// The reconstructed region: the face model's silhouette grown by this many pixels.
    pub domain_margin_px: usize,
    /// A reconstructed pixel whose cost at its depth exceeds this is written as unknown.
    pub max_cost: f32,
    pub prior: PriorParams,
    pub cluster: ClusterParams,
    /// Photometric refinement of the tracked relative poses ([`super::align`]).
    pub align: AlignParams,
}

impl Default for DepthParams {
    fn default() -> Self {
        DepthParams {
            mode: SearchMode::FacePrior,
            levels: 64,
            near_margin_mm: 40.0,
            far_margin_mm: 40.0,
            iterations: 100,
            tau: 0.25,
            sigma: 0.5,
            theta_start: 0.2,
            theta_end: 0.001,
            theta_decay: 0.95,
            lambda: 1.0,
            huber_levels: 1.0,
            edge_alpha: 10.0,
            edge_beta: 1.0,
            shrink: true,
            domain_margin_px: 60,
            max_cost: 0.12,
            prior: PriorParams::default(),
            cluster: ClusterParams::default(),
            align: AlignParams::default(),
        }
    }
}

/// Validated options.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthSpec {
    pub params: DepthParams,
}

fn positive(key: &'static str, v: f32) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be a positive number"))
    }
}

fn non_negative(key: &'static str, v: f32) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(key, v, "must be finite and >= 0"))
    }
}

impl DepthParams {
    /// Reads the options from TOML text; `origin` names the file in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<DepthParams> {
        toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map_or(0, |r| text[..r.start.min(text.len())].matches('\n').count() + 1);
            Error::parse(origin, line, e.message().to_string())
        })
    }

    /// The generic DTAM baseline with otherwise the same settings.
    pub fn dtam(&self) -> DepthParams {
        DepthParams {
            mode: SearchMode::Dtam,
            ..self.clone()
        }
    }

    pub fn check(&self) -> Result<DepthSpec> {
        if self.levels < 3 || self.levels > 1024 {
            return Err(Error::invalid("levels", self.levels, "must be in 3..=1024"));
        }
        non_negative("near_margin_mm", self.near_margin_mm)?;
        non_negative("far_margin_mm", self.far_margin_mm)?;
        positive("tau", self.tau)?;
        positive("sigma", self.sigma)?;
        positive("theta_start", self.theta_start)?;
        positive("theta_end", self.theta_end)?;
        if self.theta_end > self.theta_start {
            return Err(Error::invalid(
                "theta_end",
                self.theta_end,
                "must not exceed theta_start",
            ));
        }
        if !(self.theta_decay > 0.0 && self.theta_decay <= 1.0) {
            return Err(Error::invalid(
                "theta_decay",
                self.theta_decay,
                "must be in (0, 1]",
            ));
        }
        positive("lambda", self.lambda)?;
        positive("huber_levels", self.huber_levels)?;
        non_negative("edge_alpha", self.edge_alpha)?;
        positive("edge_beta", self.edge_beta)?;
        positive("max_cost", self.max_cost)?;
        let p = &self.prior;
        non_negative("prior.radius_min_mm", p.radius_min_mm)?;
        non_negative("prior.radius_gain_mm", p.radius_gain_mm)?;
        non_negative("prior.behind_mm", p.behind_mm)?;
        non_negative("prior.skip_eps", p.skip_eps)?;
        let c = &self.cluster;
        if !(c.max_std.is_finite() && c.max_std > 0.0) {
            return Err(Error::invalid("cluster.max_std", c.max_std, "must be positive"));
        }
        if c.min_frames < 2 {
            return Err(Error::invalid(
                "cluster.min_frames",
                c.min_frames,
                "must be at least 2 (a reference and a measurement)",
            ));
        }
        if !(c.min_parallax_deg.is_finite() && c.min_parallax_deg >= 0.0) {
            return Err(Error::invalid(
                "cluster.min_parallax_deg",
                c.min_parallax_deg,
                "must be finite and >= 0",
            ));
        }
        if !(c.max_parallax_deg.is_finite() && c.max_parallax_deg > c.min_parallax_deg) {
            return Err(Error::invalid(
                "cluster.max_parallax_deg",
                c.max_parallax_deg,
                "must exceed cluster.min_parallax_deg",
            ));
        }
        if c.max_measurements == 0 {
            return Err(Error::invalid(
                "cluster.max_measurements",
                0,
                "must be at least 1",
            ));
        }
        let a = &self.align;
        if !(1..=6).contains(&a.pyramid_levels) {
            return Err(Error::invalid(
                "align.pyramid_levels",
                a.pyramid_levels,
                "must be in 1..=6",
            ));
        }
        if a.iterations == 0 {
            return Err(Error::invalid("align.iterations", 0, "must be at least 1"));
        }
        positive("align.huber", a.huber)?;
        non_negative("align.min_decrease", a.min_decrease)?;
        if !(1..=16).contains(&a.stride) {
            return Err(Error::invalid("align.stride", a.stride, "must be in 1..=16"));
        }
        Ok(DepthSpec { params: self.clone() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_config_is_the_default() {
        let text = include_str!("../../configs/depth.toml");
        assert_eq!(
            DepthParams::from_toml(text, "configs/depth.toml").unwrap(),
            DepthParams::default()
        );
    }

    #[test]
    fn defaults_check_and_bad_values_name_their_key() {
        assert!(DepthParams::default().check().is_ok());
        let bad = DepthParams {
            tau: 0.0,
            ..DepthParams::default()
        };
        assert!(bad.check().unwrap_err().to_string().contains("tau"));
        let mut bad = DepthParams::default();
        bad.cluster.min_frames = 1;
        assert!(bad
            .check()
            .unwrap_err()
            .to_string()
            .contains("cluster.min_frames"));
        let err = DepthParams::from_toml("levls = 3", "d.toml").unwrap_err();
        assert!(
            err.to_string().contains("levls") && err.to_string().contains("d.toml"),
            "{err}"
        );
        let mut bad = DepthParams::default();
        bad.align.stride = 0;
        assert!(bad.check().unwrap_err().to_string().contains("align.stride"));
        bad.align.stride = 2;
        bad.align.min_decrease = -1.0;
        assert!(bad
            .check()
            .unwrap_err()
            .to_string()
            .contains("align.min_decrease"));
        let err = DepthParams::from_toml("[align]\nhubr = 0.1", "d.toml").unwrap_err();
        assert!(
            err.to_string().contains("hubr") && err.to_string().contains("d.toml:2"),
            "{err}"
        );
        let p = DepthParams::from_toml("mode = \"dtam\"\n[prior]\nbehind_mm = 1.0", "d.toml").unwrap();
        assert_eq!(p.mode, SearchMode::Dtam);
        assert_eq!(p.prior.behind_mm, 1.0);
    }
}
