//! Categorical distribution over logits (one column per sample).

use nalgebra::DMatrix;
use rand::Rng;

/// `log softmax` of column `b`.
pub fn log_softmax(p: &DMatrix<f64>, b: usize) -> Vec<f64> {
    let col = p.column(b);
    let m = col.max();
    let lse = m + col.iter().map(|z| (z - m).exp()).sum::<f64>().ln();
    col.iter().map(|z| z - lse).collect()
}

fn index(x: &DMatrix<f64>, b: usize) -> usize {
    x[(0, b)] as usize
}

/// `log p(x_b)`.
pub fn log_prob(p: &DMatrix<f64>, x: &DMatrix<f64>) -> Vec<f64> {
    (0..p.ncols())
        .map(|b| log_softmax(p, b)[index(x, b)])
        .collect()
}

/// `∂ log p(a)/∂z_j = 1[j = a] − p_j`.
pub fn log_prob_grad(p: &DMatrix<f64>, x: &DMatrix<f64>, w: &[f64]) -> DMatrix<f64> {
    let mut g = DMatrix::zeros(p.nrows(), p.ncols());
    for b in 0..p.ncols() {
        let lp = log_softmax(p, b);
        let a = index(x, b);
        for (j, l) in lp.iter().enumerate() {
            g[(j, b)] = w[b] * (f64::from(u8::from(j == a)) - l.exp());
        }
    }
    g
}

/// `KL(p ‖ q) = Σ_i p_i (log p_i − log q_i)`.
pub fn kl(p: &DMatrix<f64>, q: &DMatrix<f64>) -> Vec<f64> {
    (0..p.ncols())
        .map(|b| {
            let (lp, lq) = (log_softmax(p, b), log_softmax(q, b));
            lp.iter().zip(&lq).map(|(a, c)| a.exp() * (a - c)).sum()
        })
        .collect()
}

/// `∂KL/∂zp_j = p_j((log p_j − log q_j) − KL)`, `∂KL/∂zq_j = q_j − p_j`.
pub fn kl_grad(p: &DMatrix<f64>, q: &DMatrix<f64>, w: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut gp = DMatrix::zeros(p.nrows(), p.ncols());
    let mut gq = DMatrix::zeros(q.nrows(), q.ncols());
    for b in 0..p.ncols() {
        let (lp, lq) = (log_softmax(p, b), log_softmax(q, b));
        let k: f64 = lp.iter().zip(&lq).map(|(a, c)| a.exp() * (a - c)).sum();
        for j in 0..lp.len() {
            let (pj, qj) = (lp[j].exp(), lq[j].exp());
            gp[(j, b)] = w[b] * pj * ((lp[j] - lq[j]) - k);
            gq[(j, b)] = w[b] * (qj - pj);
        }
    }
    (gp, gq)
}

/// `H = −Σ p_i log p_i`.
pub fn entropy(p: &DMatrix<f64>) -> Vec<f64> {
    (0..p.ncols())
        .map(|b| -log_softmax(p, b).iter().map(|l| l.exp() * l).sum::<f64>())
        .collect()
}

/// `∂H/∂z_j = −p_j (log p_j + H)`.
pub fn entropy_grad(p: &DMatrix<f64>, w: &[f64]) -> DMatrix<f64> {
    let mut g = DMatrix::zeros(p.nrows(), p.ncols());
    for b in 0..p.ncols() {
        let lp = log_softmax(p, b);
        let h: f64 = -lp.iter().map(|l| l.exp() * l).sum::<f64>();
        for (j, l) in lp.iter().enumerate() {
            g[(j, b)] = -w[b] * l.exp() * (l + h);
        }
    }
    g
}

/// Inverse-CDF draw from column `b`.
pub fn sample<R: Rng + ?Sized>(p: &DMatrix<f64>, b: usize, rng: &mut R) -> Vec<f64> {
    let lp = log_softmax(p, b);
    let u: f64 = rng.gen();
    let mut acc = 0.0;
    for (j, l) in lp.iter().enumerate() {
        acc += l.exp();
        if u < acc {
            return vec![j as f64];
        }
    }
    vec![(lp.len() - 1) as f64]
}

/// Argmax of column `b`, lowest index on ties (as the runtime's head).
pub fn mode(p: &DMatrix<f64>, b: usize) -> Vec<f64> {
    let mut best = 0;
    for j in 1..p.nrows() {
        if p[(j, b)] > p[(best, b)] {
            best = j;
        }
    }
    vec![best as f64]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::testing::{close, fd, wsum};

    fn logits() -> DMatrix<f64> {
        DMatrix::from_row_slice(3, 2, &[0.5, -1.0, 1.5, 0.0, -0.3, 2.0])
    }

    #[test]
    fn closed_forms() {
        // Uniform logits: log p = −ln 3, H = ln 3; KL to itself 0.
        let u = DMatrix::zeros(3, 1);
        let x = DMatrix::from_element(1, 1, 2.0);
        assert!((log_prob(&u, &x)[0] + 3f64.ln()).abs() < 1e-12);
        assert!((entropy(&u)[0] - 3f64.ln()).abs() < 1e-12);
        assert!(kl(&u, &u)[0].abs() < 1e-15);
        // KL((1/2,1/2) ‖ (1/4,3/4)) = ½ln2 + ½ln(2/3).
        let p = DMatrix::from_row_slice(2, 1, &[0.0, 0.0]);
        let q = DMatrix::from_row_slice(2, 1, &[0.0, 3f64.ln()]);
        let want = 0.5 * 2f64.ln() + 0.5 * (2.0f64 / 3.0).ln();
        assert!((kl(&p, &q)[0] - want).abs() < 1e-12);
    }

    #[test]
    fn gradients_match_finite_differences() {
        let p = logits();
        let q = DMatrix::from_row_slice(3, 2, &[-0.2, 0.4, 0.9, -1.1, 0.3, 0.7]);
        let x = DMatrix::from_row_slice(1, 2, &[2.0, 0.0]);
        let w = [0.7, -1.3];
        close(
            &log_prob_grad(&p, &x, &w),
            &fd(&p, |p| wsum(&log_prob(p, &x), &w)),
            "log_prob",
        );
        let (gp, gq) = kl_grad(&p, &q, &w);
        close(&gp, &fd(&p, |p| wsum(&kl(p, &q), &w)), "kl wrt p");
        close(&gq, &fd(&q, |q| wsum(&kl(&p, q), &w)), "kl wrt q");
        close(
            &entropy_grad(&p, &w),
            &fd(&p, |p| wsum(&entropy(p), &w)),
            "entropy",
        );
    }

    #[test]
    fn mode_takes_the_lowest_index_on_ties() {
        let p = DMatrix::from_row_slice(3, 1, &[1.0, 2.0, 2.0]);
        assert_eq!(mode(&p, 0), vec![1.0]);
    }
}
