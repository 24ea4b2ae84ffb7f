//! The preference a stage flies, and the learner's prediction as a `preference` message
//! carries it.

use mpl_flocking::HumanPreference;

/// The preference flown for a normalised Ĥ: Ĥ itself, or `fallback` (the launch file's
/// fixed preference, or the last one flown) when there is none or it is unusable.
pub fn flown(h_hat: Option<[f64; 4]>, fallback: HumanPreference) -> HumanPreference {
    h_hat
        .and_then(HumanPreference::from_normalised)
        .unwrap_or(fallback)
}

/// The normalised (clamped to 0..1) and the physical Ĥ of a model prediction.
pub fn of_prediction(h: &[f64]) -> ([f64; 4], [f64; 4]) {
    let n = [h[0], h[1], h[2], h[3]].map(|v| v.clamp(0.0, 1.0));
    let p = HumanPreference::from_normalised(n).unwrap_or_default();
    (n, [p.inner, p.height, p.speed, p.safety])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prediction_is_clamped_and_flown() {
        let (n, phys) = of_prediction(&[-1.0, 0.5, 2.0, 0.0]);
        assert_eq!(n, [0.0, 0.5, 1.0, 0.0]);
        let p = flown(Some(n), HumanPreference::default());
        assert_eq!([p.inner, p.height, p.speed, p.safety], phys);
        let fixed = HumanPreference::physical([3.0, 10.0, 5.0, 1.0]).unwrap();
        assert_eq!(flown(None, fixed), fixed);
        assert_eq!(flown(Some([f64::NAN; 4]), fixed), fixed);
    }
}
