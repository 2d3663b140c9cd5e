//! Summary statistics of repeated runs: mean, sample standard deviation (n − 1) and the 95 % Student-t interval of the mean.

/// Two-sided 95 % Student-t quantiles `t_{0.975, ν}` for ν = 1..=30 degrees
/// of freedom; above 30 the normal 1.96 (at most 2 % short of `t`).
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// The summary of `n` values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Mean (NaN when `n = 0`).
    pub mean: f64,
    /// Sample standard deviation, `√(Σ (x − mean)² / (n − 1))`; 0 when `n < 2`.
    pub sd: f64,
    /// Half-width of the 95 % confidence interval of the mean,
    /// `t_{0.975, n−1}·sd/√n`; `None` when `n < 2`.
    pub ci95: Option<f64>,
}

impl Summary {
    /// The summary of `v`.
    pub fn of(v: &[f64]) -> Summary {
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        if n < 2 {
            return Summary {
                n,
                mean,
                sd: 0.0,
                ci95: None,
            };
        }
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        let t = T975.get(n - 2).copied().unwrap_or(1.96);
        Summary {
            n,
            mean,
            sd,
            ci95: Some(t * sd / (n as f64).sqrt()),
        }
    }

    /// `[mean − h, mean + h]`, the 95 % interval (`None` when `n < 2`).
    pub fn interval(&self) -> Option<[f64; 2]> {
        self.ci95.map(|h| [self.mean - h, self.mean + h])
    }
}

/// `"m ± sd"` of `v` with `digits` decimals (sample sd, n − 1), or `"—"`
/// when `v` is empty: a table cell.
pub fn mean_sd_cell(v: &[f64], digits: usize) -> String {
    if v.is_empty() {
        return "—".to_owned();
    }
    let s = Summary::of(v);
    format!("{:.digits$} ± {:.digits$}", s.mean, s.sd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_worked_three_values() {
        // 1, 2, 3: mean 2, Σ(x − 2)² = 2, sd = √(2/2) = 1, h = 4.303·1/√3 = 2.4843.
        let s = Summary::of(&[1.0, 2.0, 3.0]);
        assert_eq!((s.n, s.mean, s.sd), (3, 2.0, 1.0));
        let h = s.ci95.unwrap_or(f64::NAN);
        assert!((h - 4.303 / 3f64.sqrt()).abs() < 1e-12, "{h}");
        assert_eq!(mean_sd_cell(&[1.0, 2.0, 3.0], 2), "2.00 ± 1.00");
    }

    #[test]
    fn one_value_has_no_interval_and_none_is_a_dash() {
        let s = Summary::of(&[5.0]);
        assert_eq!((s.mean, s.sd, s.ci95), (5.0, 0.0, None));
        assert_eq!(s.interval(), None);
        assert_eq!(mean_sd_cell(&[], 1), "—");
    }

    #[test]
    fn five_seeds_use_four_degrees_of_freedom() {
        let s = Summary::of(&[10.0, 12.0, 11.0, 13.0, 9.0]);
        // sd = √(10/4) = 1.5811, h = 2.776·1.5811/√5 = 1.9630.
        assert!((s.sd - 2.5f64.sqrt()).abs() < 1e-12);
        assert!((s.ci95.unwrap_or(f64::NAN) - 2.776 * 2.5f64.sqrt() / 5f64.sqrt()).abs() < 1e-12);
    }
}
