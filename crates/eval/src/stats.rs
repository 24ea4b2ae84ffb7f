//! Statistics over users: mean, sample standard deviation and the 95 % confidence interval
//! of the mean (Student's t).

use serde::Serialize;

/// Mean, sample sd and 95 % confidence interval of a set of numbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// How many numbers.
    pub n: usize,
    /// Their mean (None when there are none).
    pub mean: Option<f64>,
    /// Sample standard deviation, n − 1 in the denominator (None below two numbers).
    pub sd: Option<f64>,
    /// 95 % confidence interval of the mean, mean ± t(0.975, n − 1) sd / √n (None below
    /// two numbers).
    pub ci95: Option<[f64; 2]>,
}

/// The mean (None for no numbers).
pub fn mean(x: &[f64]) -> Option<f64> {
    (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
}

/// The sample standard deviation, n − 1 in the denominator (None below two numbers).
pub fn sd(x: &[f64]) -> Option<f64> {
    let m = mean(x)?;
    (x.len() >= 2)
        .then(|| (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt())
}

/// Two-sided 97.5 % quantiles of Student's t for 1..=30 degrees of freedom.
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// The 0.975 quantile of Student's t with `df` degrees of freedom (table up to 30, then the
/// Cornish-Fisher expansion around the normal quantile, within 1e-4 of the exact value).
pub fn t975(df: usize) -> f64 {
    if df == 0 {
        return f64::INFINITY;
    }
    if let Some(t) = T975.get(df - 1) {
        return *t;
    }
    let z: f64 = 1.959_964;
    let n = df as f64;
    z + (z.powi(3) + z) / (4.0 * n)
        + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
}

/// Mean, sd and 95 % confidence interval of `x`.
pub fn summary(x: &[f64]) -> Summary {
    let (m, s) = (mean(x), sd(x));
    let ci95 = match (m, s) {
        (Some(m), Some(s)) => {
            let h = t975(x.len() - 1) * s / (x.len() as f64).sqrt();
            Some([m - h, m + h])
        }
        _ => None,
    };
    Summary {
        n: x.len(),
        mean: m,
        sd: s,
        ci95,
    }
}

/// The paired differences a_i − b_i of the pairs whose both values are known: their mean,
/// sd and 95 % confidence interval (Student's t over the pairs).
pub fn paired(pairs: &[(f64, f64)]) -> Summary {
    summary(&pairs.iter().map(|(a, b)| a - b).collect::<Vec<f64>>())
}

/// `a / b` when both are known and b is not zero.
pub fn ratio(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) if b != 0.0 => Some(a / b),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn mean_and_sample_sd_of_hand_made_numbers() {
        let x = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean(&x), Some(5.0));
        // Sum of squares 32 over n - 1 = 7.
        assert!(close(sd(&x).unwrap(), (32.0f64 / 7.0).sqrt(), 1e-12));
        assert_eq!(mean(&[]), None);
        assert_eq!(sd(&[3.0]), None);
        assert_eq!(sd(&[3.0, 3.0]), Some(0.0));
    }

    #[test]
    fn the_confidence_interval_uses_students_t() {
        let x = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let s = summary(&x);
        let half = 2.365 * (32.0f64 / 7.0).sqrt() / 8f64.sqrt();
        let [lo, hi] = s.ci95.unwrap();
        assert!(close(lo, 5.0 - half, 1e-12) && close(hi, 5.0 + half, 1e-12));
        assert!(close(hi - lo, 2.0 * 1.7879, 1e-3), "{lo} {hi}");
        // Two numbers: df 1, t = 12.706; 1 and 3 have sd sqrt(2), mean 2.
        let [lo, hi] = summary(&[1.0, 3.0]).ci95.unwrap();
        assert!(
            close(hi - 2.0, 12.706 * 2f64.sqrt() / 2f64.sqrt(), 1e-12),
            "{lo} {hi}"
        );
        assert_eq!(summary(&[1.0]).ci95, None);
        assert_eq!(summary(&[]).n, 0);
    }

    #[test]
    fn t_quantiles_join_the_normal_smoothly() {
        assert_eq!(t975(10), 2.228);
        assert!(close(t975(31), 2.0395, 2e-4), "{}", t975(31));
        assert!(close(t975(60), 2.0003, 2e-4), "{}", t975(60));
        assert!(close(t975(1000), 1.9623, 2e-4), "{}", t975(1000));
        assert!(t975(0).is_infinite());
    }

    /// Pairing removes what the pairs share: a constant offset over noisy users has a zero-width
    /// interval, which the unpaired intervals of the two means cannot show.
    #[test]
    fn paired_differences_remove_what_the_pairs_share() {
        let users = [3.0, 9.0, 1.0, 14.0, 6.0];
        let pairs: Vec<(f64, f64)> = users.iter().map(|u| (u - 2.0, *u)).collect();
        let d = paired(&pairs);
        assert_eq!((d.n, d.mean), (5, Some(-2.0)));
        assert_eq!(d.ci95, Some([-2.0, -2.0]));
        let [lo, hi] = summary(&users).ci95.unwrap();
        assert!(hi - lo > 5.0);
        // (1 − 0, 2 − 0, 3 − 0): mean 2, sd 1, df 2.
        let [lo, hi] = paired(&[(1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]).ci95.unwrap();
        let half = 4.303 / 3f64.sqrt();
        assert!(close(lo, 2.0 - half, 1e-12) && close(hi, 2.0 + half, 1e-12));
    }

    #[test]
    fn ratios_need_both_numbers() {
        assert_eq!(ratio(Some(3.0), Some(4.0)), Some(0.75));
        assert_eq!(ratio(Some(3.0), Some(0.0)), None);
        assert_eq!(ratio(None, Some(1.0)), None);
    }
}
