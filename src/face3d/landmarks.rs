//! Which mesh vertex each 2D landmark sits on: fixed vertices for the inner landmarks, and
//! pose-dependent vertices for the contour (Section 4.1.1).

use super::contour::{sample_contour, ContourRows};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LandmarkMap {
    /// `(landmark index, vertex)` for the landmarks with a fixed vertex.
    pub inner: Vec<(usize, usize)>,
    /// Landmark indices that are sampled from the contour, in contour order (0..17 for iBUG).
    pub contour_landmarks: Vec<usize>,
    pub contour_rows: ContourRows,
    pub n_landmarks: usize,
}

impl LandmarkMap {
    /// Every index in range and every landmark assigned exactly once.
    pub fn check(&self, n_vertices: usize) -> Result<()> {
        let assigned = self.inner.len() + self.contour_landmarks.len();
        if assigned != self.n_landmarks {
            return Err(Error::invalid(
                "n_landmarks",
                self.n_landmarks,
                format!("{assigned} landmarks have vertices"),
            ));
        }
        let mut seen = vec![false; self.n_landmarks];
        let landmarks = self
            .inner
            .iter()
            .map(|&(l, _)| l)
            .chain(self.contour_landmarks.iter().copied());
        for l in landmarks {
            if l >= self.n_landmarks {
                return Err(Error::invalid(
                    "landmark index",
                    l,
                    format!("must be below {}", self.n_landmarks),
                ));
            }
            if std::mem::replace(&mut seen[l], true) {
                return Err(Error::invalid("landmark index", l, "assigned twice"));
            }
        }
        if let Some(l) = seen.iter().position(|s| !s) {
            return Err(Error::invalid("landmark index", l, "has no vertex"));
        }
        let vertices = self
            .inner
            .iter()
            .map(|&(_, v)| v)
            .chain(self.contour_rows.vertices());
        for v in vertices {
            if v >= n_vertices {
                return Err(Error::invalid(
                    "landmark vertex",
                    v,
                    format!("mesh has {n_vertices} vertices"),
                ));
            }
        }
        if !self.contour_landmarks.is_empty() && self.contour_rows.is_empty() {
            return Err(Error::invalid(
                "contour_rows",
                0,
                "contour landmarks need candidate vertices",
            ));
        }
        Ok(())
    }

    /// Landmark -> vertex for the current projection of the model (`project(v)` gives vertex
    /// `v`'s pixel position; only inner and contour-candidate vertices are asked for).
    pub fn vertices_for(&self, project: impl Fn(usize) -> [f32; 2]) -> Vec<usize> {
        let mut out = vec![0usize; self.n_landmarks];
        for &(l, v) in &self.inner {
            out[l] = v;
        }
        let contour = sample_contour(&self.contour_rows, project, self.contour_landmarks.len());
        for (&l, v) in self.contour_landmarks.iter().zip(contour) {
            out[l] = v;
        }
        out
    }

    /// Every vertex `vertices_for` can return (inner first, then contour candidates), for
    /// restricting a core to what landmark fitting needs.
    pub fn candidate_vertices(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.inner.iter().map(|&(_, v)| v).collect();
        v.extend(self.contour_rows.vertices());
        v
    }
}
