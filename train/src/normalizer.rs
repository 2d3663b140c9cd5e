//! Running observation statistics (Chan et al.'s parallel mean/variance) and their application.
//!
//! What each normaliser is fitted on is fixed by [`crate::agent`]: a shared
//! network's normaliser sees guider inputs `[s, o, 1]` and learner inputs
//! `[0, o, 0]` together (as the authors' code), so the learner's constant
//! columns are normalised too and `freeze` folds exactly that. Statistics are
//! updated *after* each iteration's policy update, so the stored behaviour
//! log-probabilities and the update see the same normalisation.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use gpo_export::checkpoint::Normalizer;

/// Per-feature running mean and variance; the statistics and how they are
/// applied are the export's [`Normalizer`], so training and `freeze` use one
/// definition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    /// Mean, population variance, count, eps and clip.
    #[serde(flatten)]
    pub stats: Normalizer,
    /// Whether normalisation is applied at all (off: identity, stats unused).
    pub enabled: bool,
}

impl RunningNorm {
    /// Mean 0, variance 1 until data arrives.
    pub fn new(dim: usize, eps: f64, clip: Option<f64>, enabled: bool) -> Self {
        RunningNorm {
            stats: Normalizer {
                mean: vec![0.0; dim],
                var: vec![1.0; dim],
                count: 0.0,
                eps,
                clip,
            },
            enabled,
        }
    }

    /// Merges a batch `[dim, N]` into the statistics (Chan et al.).
    pub fn update(&mut self, x: &DMatrix<f64>) {
        let n = x.ncols() as f64;
        if !self.enabled || n == 0.0 {
            return;
        }
        let st = &mut self.stats;
        for (j, row) in x.row_iter().enumerate() {
            let bm = row.sum() / n;
            let bv = row.iter().map(|v| (v - bm).powi(2)).sum::<f64>() / n;
            if st.count == 0.0 {
                st.mean[j] = bm;
                st.var[j] = bv;
            } else {
                let total = st.count + n;
                let delta = bm - st.mean[j];
                let m2 = st.var[j] * st.count + bv * n + delta * delta * st.count * n / total;
                st.mean[j] += delta * n / total;
                st.var[j] = m2 / total;
            }
        }
        st.count += n;
    }

    /// `clip((x − mean)/√(var + eps))` per feature ([`Normalizer::apply`]); identity when disabled.
    pub fn apply(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        if !self.enabled {
            return x.clone();
        }
        let inv = self.stats.inv_std();
        DMatrix::from_fn(x.nrows(), x.ncols(), |r, c| {
            self.stats.apply(r, x[(r, c)], &inv)
        })
    }

    /// The export form (`None` when disabled).
    pub fn to_export(&self) -> Option<Normalizer> {
        self.enabled.then(|| self.stats.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_equal_one_pass() {
        let data: Vec<f64> = (0..30).map(|k| ((k * 7) % 11) as f64 * 0.3 - 1.0).collect();
        let all = DMatrix::from_row_slice(1, 30, &data);
        let mut one = RunningNorm::new(1, 1e-8, None, true);
        one.update(&all);
        let mut parts = RunningNorm::new(1, 1e-8, None, true);
        for chunk in data.chunks(7) {
            parts.update(&DMatrix::from_row_slice(1, chunk.len(), chunk));
        }
        let mean = data.iter().sum::<f64>() / 30.0;
        let var = data.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 30.0;
        for n in [&one, &parts] {
            assert!((n.stats.mean[0] - mean).abs() < 1e-12 && (n.stats.var[0] - var).abs() < 1e-12);
        }
    }

    #[test]
    fn apply_matches_export_reference() {
        let mut n = RunningNorm::new(2, 1e-6, Some(3.0), true);
        n.update(&DMatrix::from_row_slice(
            2,
            3,
            &[1.0, 2.0, 3.0, -5.0, 0.0, 5.0],
        ));
        let x = DMatrix::from_row_slice(2, 1, &[2.5, 40.0]);
        let y = n.apply(&x);
        let e = n.to_export().unwrap();
        let inv = e.inv_std();
        assert!((y[0] - e.apply(0, 2.5, &inv)).abs() < 1e-15);
        assert_eq!(y[1], 3.0); // clipped
    }
}
