//! DAgger (Ross et al. 2011) with dataset aggregation: the learner clones the frozen teacher on every state visited so far.
//!
//! Iteration `i` collects a rollout with the mixture policy `β_i·μ + (1 −
//! β_i)·π`, here `β_1 = 1` (the teacher acts) and `β_i = 0` after (the
//! learner acts, the schedule of the paper's baseline); the teacher labels
//! every visited state, the labelled states join the dataset `D = ∪ D_j`,
//! and the learner is trained on `D` by `KL(μ ‖ π)`. To keep the cost of
//! an iteration constant, each epoch draws one rollout's worth of samples
//! from `D` uniformly without replacement (all of `D` while it is smaller)
//! and splits them into `minibatches`.
//!
//! `D` holds the learner's raw (unnormalised) input, so that the current
//! normaliser applies, and the teacher's distribution parameters (the
//! teacher is frozen, so its labels never change). Memory: `(I + P)·8`
//! bytes per visited step, e.g. 9.6 MB for 3·10⁵ steps of a 2-input,
//! 2-parameter cart-pole learner; it is checkpointed, so resuming stays
//! bit-exact. Only a feed-forward learner aggregates per-step samples
//! (`TrainConfig::validate` refuses a recurrent one).

use nalgebra::DMatrix;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::update::UpdateStats;
use crate::agent::Agent;
use crate::config::TrainConfig;
use crate::nets::Param;
use crate::optim::Adam;
use crate::rollout::Rollout;

/// The aggregated dataset: `inputs` `[I, N]` and `targets` `[P, N]`, column `n` one visited step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// Learner-network inputs before normalisation, column-major `[I, N]`.
    #[serde(serialize_with = "as_blob", deserialize_with = "from_blob")]
    pub inputs: Vec<f64>,
    /// The teacher's distribution parameters, column-major `[P, N]`.
    #[serde(serialize_with = "as_blob", deserialize_with = "from_blob")]
    pub targets: Vec<f64>,
    /// `I` (set by the first [`Aggregate::extend`]).
    pub input_dim: usize,
    /// `P` (likewise).
    pub target_dim: usize,
}

/// A long f64 vector as postcard bytes in base64 (a checkpoint would
/// otherwise carry millions of JSON numbers).
fn as_blob<S: serde::Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
    use base64::Engine as _;
    use serde::ser::Error as _;
    let bytes = postcard::to_stdvec(v).map_err(S::Error::custom)?;
    s.serialize_str(&base64::engine::general_purpose::STANDARD.encode(bytes))
}

fn from_blob<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    use base64::Engine as _;
    use serde::de::Error as _;
    let text = String::deserialize(d)?;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(D::Error::custom)?;
    postcard::from_bytes(&bytes).map_err(D::Error::custom)
}

impl Aggregate {
    /// Visited steps held.
    pub fn len(&self) -> usize {
        self.inputs.len() / self.input_dim.max(1)
    }

    /// Whether no step is held.
    pub fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }

    /// Appends the columns of `inputs` `[I, B]` and `targets` `[P, B]`
    /// (the first call fixes `I` and `P`).
    pub fn extend(&mut self, inputs: &DMatrix<f64>, targets: &DMatrix<f64>) {
        if self.is_empty() {
            self.input_dim = inputs.nrows();
            self.target_dim = targets.nrows();
        }
        self.inputs.extend_from_slice(inputs.as_slice());
        self.targets.extend_from_slice(targets.as_slice());
    }

    /// Columns `idx` as `([I, m], [P, m])`.
    fn select(&self, idx: &[usize]) -> (DMatrix<f64>, DMatrix<f64>) {
        let (i, p) = (self.input_dim, self.target_dim);
        let x = DMatrix::from_fn(i, idx.len(), |r, c| self.inputs[idx[c] * i + r]);
        let y = DMatrix::from_fn(p, idx.len(), |r, c| self.targets[idx[c] * p + r]);
        (x, y)
    }
}

/// One DAgger update: labels the rollout's states with the teacher, adds
/// them to `data`, then `cfg.epochs` passes of `KL(μ ‖ π)` on draws from
/// the whole dataset (see the module docs), stepped by the run's Adam
/// (only the learner has gradients). Returns the last epoch's means.
pub fn update<R: Rng + ?Sized>(
    agent: &mut Agent,
    adam: &mut Adam,
    cfg: &TrainConfig,
    data: &mut Aggregate,
    r: &Rollout,
    rng: &mut R,
) -> UpdateStats {
    let Some(teacher) = agent.teacher.as_ref() else {
        return UpdateStats::default();
    };
    data.extend(
        &agent.learner_input(&r.obs),
        &teacher.params(&r.obs, &r.state),
    );
    let dist = agent.dist;
    // One rollout's worth a epoch (the dataset holds at least this rollout).
    let n = r.obs.ncols();
    let mb = (n / cfg.minibatches).max(1);
    let mut stats = UpdateStats::default();
    for _ in 0..cfg.epochs {
        let draw = rand::seq::index::sample(rng, data.len(), n).into_vec();
        let mut epoch = UpdateStats::default();
        let mut batches = 0.0;
        for idx in draw.chunks(mb) {
            let (x, p_mu) = data.select(idx);
            let inv_m = 1.0 / idx.len() as f64;
            agent.params_mut().into_iter().for_each(Param::zero_grad);
            let (p, cache) = agent.learner.forward(&agent.learner_norm.apply(&x), None);
            epoch.kl += dist.kl(&p_mu, &p).iter().sum::<f64>() * inv_m;
            epoch.entropy += dist.entropy(&p).iter().sum::<f64>() * inv_m;
            let (_, g) = dist.kl_grad(&p_mu, &p, &vec![inv_m; idx.len()]);
            agent.learner.backward(&cache, &g);
            let mut params = agent.params_mut();
            epoch.grad_norm += Adam::clip_grad_norm(&mut params, cfg.max_grad_norm);
            adam.step(&mut params);
            batches += 1.0;
        }
        epoch.kl /= batches;
        epoch.entropy /= batches;
        epoch.grad_norm /= batches;
        stats = epoch;
    }
    stats
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn the_dataset_keeps_every_column_in_order_and_round_trips() {
        let mut d = Aggregate::default();
        d.extend(
            &DMatrix::from_column_slice(2, 2, &[1.0, 2.0, 3.0, 4.0]),
            &DMatrix::from_column_slice(1, 2, &[0.5, 0.25]),
        );
        d.extend(
            &DMatrix::from_column_slice(2, 1, &[5.0, 6.0]),
            &DMatrix::from_column_slice(1, 1, &[-1.0]),
        );
        assert_eq!(d.len(), 3);
        let (x, y) = d.select(&[2, 0]);
        assert_eq!(x.as_slice(), &[5.0, 6.0, 1.0, 2.0]);
        assert_eq!(y.as_slice(), &[-1.0, 0.5]);
        let json = serde_json::to_string(&d).unwrap();
        let back: Aggregate = serde_json::from_str(&json).unwrap();
        assert_eq!(back, d);
        assert!(json.len() < 200, "{json}");
    }
}
