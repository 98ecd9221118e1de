//! Scoring methods on a dataset: every method's per-image landmark errors, and statistics,
//! CED and per-landmark errors per subset.

use super::ced::Ced;
use super::metrics::{LandmarkError, LandmarkNme, Normalisation};
use super::stats::ErrorStats;
use crate::io::Dataset;
use crate::{Error, Result, Shape};
use serde::{Deserialize, Serialize};

/// One method's output on a dataset: a prediction per sample, in dataset order (`None` where the
/// method produced none; it counts as a failure).
#[derive(Clone, Debug, PartialEq)]
pub struct MethodPredictions {
    pub name: String,
    pub preds: Vec<Option<Shape>>,
}

/// Evaluation settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalOptions {
    pub norm: Normalisation,
    /// Failure threshold on the normalised error (and the AUC's upper limit).
    pub threshold: f64,
    /// Right end of the plotted CED (default 1.25 x threshold).
    pub ced_max: Option<f64>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            norm: Normalisation::InterPupil,
            threshold: 0.08,
            ced_max: None,
        }
    }
}

/// Validated [`EvalOptions`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSpec {
    pub norm: Normalisation,
    pub threshold: f64,
    pub ced_max: f64,
}

impl EvalOptions {
    pub fn new() -> Self {
        Self::default()
    }

    /// The normalising distance.
    pub fn norm(mut self, norm: Normalisation) -> Self {
        self.norm = norm;
        self
    }

    /// Failure threshold on the normalised error.
    pub fn threshold(mut self, t: f64) -> Self {
        self.threshold = t;
        self
    }

    /// Right end of the plotted CED.
    pub fn ced_max(mut self, max: f64) -> Self {
        self.ced_max = Some(max);
        self
    }

    /// Threshold in (0, 1]; the plotted range defaults to 1.25 x threshold and must reach it.
    pub fn check(&self) -> Result<EvalSpec> {
        let t = self.threshold;
        if !(t.is_finite() && t > 0.0 && t <= 1.0) {
            return Err(Error::invalid("threshold", t, "must be in (0, 1]"));
        }
        let ced_max = self.ced_max.unwrap_or(1.25 * t);
        if !(ced_max.is_finite() && ced_max >= t) {
            return Err(Error::invalid(
                "ced_max",
                ced_max,
                format!("must be finite and >= threshold {t}"),
            ));
        }
        Ok(EvalSpec {
            norm: self.norm,
            threshold: t,
            ced_max,
        })
    }
}

/// A named set of sample indices.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Subset {
    pub name: String,
    pub indices: Vec<usize>,
}

/// One method's errors on every sample.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodEval {
    pub name: String,
    pub errors: Vec<Option<LandmarkError>>,
}

impl MethodEval {
    /// Normalised errors of the given samples (`None` = missing).
    pub fn nmes(&self, indices: &[usize]) -> Vec<Option<f64>> {
        indices
            .iter()
            .map(|&i| self.errors[i].as_ref().map(|e| e.nme))
            .collect()
    }

    pub fn stats(&self, indices: &[usize], threshold: f64) -> ErrorStats {
        ErrorStats::new(&self.nmes(indices), threshold)
    }

    /// The CED over the given samples, missing ones at `+inf`.
    pub fn ced(&self, indices: &[usize]) -> Ced {
        let e: Vec<f64> = self
            .nmes(indices)
            .into_iter()
            .map(|e| e.unwrap_or(f64::INFINITY))
            .collect();
        Ced::new(&e)
    }

    /// Samples without a prediction, among `indices`.
    pub fn missing(&self, indices: &[usize]) -> Vec<usize> {
        indices
            .iter()
            .copied()
            .filter(|&i| self.errors[i].is_none())
            .collect()
    }

    /// Mean normalised error of each landmark over the predicted samples among `indices`
    /// (empty when none was predicted).
    pub fn per_landmark_mean(&self, indices: &[usize]) -> Vec<f64> {
        let mut sum: Vec<f64> = Vec::new();
        let mut count = 0usize;
        for e in indices.iter().filter_map(|&i| self.errors[i].as_ref()) {
            if sum.is_empty() {
                sum = vec![0.0; e.per_point.len()];
            }
            for (s, p) in sum.iter_mut().zip(&e.per_point) {
                *s += p;
            }
            count += 1;
        }
        sum.iter().map(|s| s / count.max(1) as f64).collect()
    }
}

/// Every method scored on one dataset.
#[derive(Clone, Debug)]
pub struct Evaluation {
    pub spec: EvalSpec,
    /// Sample keys in dataset order.
    pub keys: Vec<String>,
    pub methods: Vec<MethodEval>,
    /// The dataset's subsets; `all` first when no subset covers every sample.
    pub subsets: Vec<Subset>,
    pub scheme_name: String,
}

impl Evaluation {
    pub fn subset(&self, name: &str) -> Option<&Subset> {
        self.subsets.iter().find(|s| s.name == name)
    }

    /// The subset plotted and summarised first: `full`, else `all`, else the first.
    pub fn main_subset(&self) -> &Subset {
        self.subset("full")
            .or_else(|| self.subset("all"))
            .unwrap_or(&self.subsets[0])
    }
}

/// The subsets evaluated on `dataset`: its tags, with `all` first when no tag covers every sample.
pub fn dataset_subsets(dataset: &Dataset) -> Vec<Subset> {
    let mut subsets: Vec<Subset> = dataset
        .subset_names()
        .into_iter()
        .map(|name| Subset {
            indices: dataset.subset(&name),
            name,
        })
        .collect();
    if !subsets.iter().any(|s| s.indices.len() == dataset.len()) {
        subsets.insert(
            0,
            Subset {
                name: "all".into(),
                indices: (0..dataset.len()).collect(),
            },
        );
    }
    subsets
}

/// Scores every method on every sample of `dataset`.
pub fn evaluate(dataset: &Dataset, methods: &[MethodPredictions], spec: &EvalSpec) -> Result<Evaluation> {
    let metric = LandmarkNme::new(dataset.scheme.clone(), spec.norm)?;
    let mut names = std::collections::BTreeSet::new();
    let mut evals = Vec::with_capacity(methods.len());
    for m in methods {
        if !names.insert(m.name.as_str()) {
            return Err(Error::invalid(
                "method name",
                &m.name,
                "two methods share this name",
            ));
        }
        if m.preds.len() != dataset.len() {
            return Err(Error::Dimension {
                context: format!("predictions of method `{}`", m.name),
                expected: dataset.len(),
                got: m.preds.len(),
            });
        }
        let mut errors = Vec::with_capacity(dataset.len());
        for (sample, pred) in dataset.samples.iter().zip(&m.preds) {
            let e = match pred {
                None => None,
                Some(p) => {
                    if p.len() != dataset.n_points() {
                        return Err(Error::Dimension {
                            context: format!("method `{}`, image {}", m.name, sample.key),
                            expected: dataset.n_points(),
                            got: p.len(),
                        });
                    }
                    if !p.is_finite() {
                        // A prediction that diverged is a failure, as if it were missing.
                        None
                    } else {
                        Some(
                            metric
                                .landmark_error(&sample.shape, p)
                                .map_err(|e| Error::Dataset {
                                    path: sample.pts_path.clone(),
                                    msg: e.to_string(),
                                })?,
                        )
                    }
                }
            };
            errors.push(e);
        }
        evals.push(MethodEval {
            name: m.name.clone(),
            errors,
        });
    }
    Ok(Evaluation {
        spec: spec.clone(),
        keys: dataset.samples.iter().map(|s| s.key.clone()).collect(),
        methods: evals,
        subsets: dataset_subsets(dataset),
        scheme_name: dataset.scheme.name.clone(),
    })
}
