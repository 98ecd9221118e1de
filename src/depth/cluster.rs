//! Expression clusters (Sec. 5.3): frames whose tracked expression coefficients lie close
//! enough that the face is rigid across them, so one static reconstruction serves the cluster.
//!
//! Clusters grow online, in video order: a frame joins the nearest cluster (by centroid) if the
//! cluster's standard deviation stays under the threshold with it, and starts a new cluster
//! otherwise, so the number of clusters follows the expressions observed so far.

/// One cluster: frame indices (into the caller's list) and running moments.
#[derive(Clone, Debug, PartialEq)]
pub struct Cluster {
    pub frames: Vec<usize>,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl Cluster {
    fn new(dim: usize) -> Cluster {
        Cluster {
            frames: Vec::new(),
            sum: vec![0.0; dim],
            sum_sq: vec![0.0; dim],
        }
    }

    pub fn centroid(&self) -> Vec<f64> {
        let n = self.frames.len().max(1) as f64;
        self.sum.iter().map(|s| s / n).collect()
    }

    /// Root mean square over coefficients of the per-coefficient standard deviation, with
    /// `extra` added when given.
    fn std_with(&self, extra: Option<&[f64]>) -> f64 {
        let n = (self.frames.len() + extra.is_some() as usize) as f64;
        if n < 1.0 {
            return 0.0;
        }
        let dim = self.sum.len().max(1);
        let mut acc = 0.0;
        for k in 0..self.sum.len() {
            let (s, q) = match extra {
                Some(e) => (self.sum[k] + e[k], self.sum_sq[k] + e[k] * e[k]),
                None => (self.sum[k], self.sum_sq[k]),
            };
            let mean = s / n;
            acc += (q / n - mean * mean).max(0.0);
        }
        (acc / dim as f64).sqrt()
    }

    pub fn std(&self) -> f64 {
        self.std_with(None)
    }

    fn push(&mut self, frame: usize, e: &[f64]) {
        self.frames.push(frame);
        for ((s, q), &v) in self.sum.iter_mut().zip(&mut self.sum_sq).zip(e) {
            *s += v;
            *q += v * v;
        }
    }
}

/// The online clustering.
#[derive(Clone, Debug)]
pub struct ExpressionClusters {
    pub max_std: f64,
    pub clusters: Vec<Cluster>,
    dim: Option<usize>,
}

impl ExpressionClusters {
    pub fn new(max_std: f64) -> ExpressionClusters {
        ExpressionClusters {
            max_std,
            clusters: Vec::new(),
            dim: None,
        }
    }

    /// Assigns frame `frame` with expression `e`; returns its cluster's index. Panics on an
    /// expression of a different length than the first (the caller checks the track).
    pub fn push(&mut self, frame: usize, e: &[f64]) -> usize {
        let dim = *self.dim.get_or_insert(e.len());
        assert_eq!(dim, e.len(), "expression length changed within a video");
        let mut order: Vec<(f64, usize)> = self
            .clusters
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let d2: f64 = c.centroid().iter().zip(e).map(|(a, b)| (a - b).powi(2)).sum();
                (d2, i)
            })
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, i) in order {
            if self.clusters[i].std_with(Some(e)) < self.max_std {
                self.clusters[i].push(frame, e);
                return i;
            }
        }
        let mut c = Cluster::new(dim);
        c.push(frame, e);
        self.clusters.push(c);
        self.clusters.len() - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cluster_stays_under_the_threshold_and_separates_expressions() {
        let mut c = ExpressionClusters::new(0.1);
        // Two expressions, each with small jitter.
        for f in 0..40 {
            let base = if (f / 5) % 2 == 0 { 0.0 } else { 0.8 };
            let jitter = ((f * 37 % 11) as f64 / 11.0 - 0.5) * 0.1;
            c.push(f, &[base + jitter, base - jitter, 0.2]);
        }
        assert_eq!(c.clusters.len(), 2);
        for cl in &c.clusters {
            assert!(cl.std() < 0.1);
            assert_eq!(cl.frames.len(), 20);
        }
    }

    #[test]
    fn std_is_the_rms_of_per_coefficient_stds() {
        let mut c = ExpressionClusters::new(10.0);
        c.push(0, &[0.0, 0.0]);
        c.push(1, &[2.0, 0.0]);
        // Per-coefficient std 1 and 0: RMS = sqrt(1/2).
        assert!((c.clusters[0].std() - 0.5f64.sqrt()).abs() < 1e-12);
    }
}
