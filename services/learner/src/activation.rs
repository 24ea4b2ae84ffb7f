//! tanh over a whole layer in f32 without a libm call per element, so the compiler can
//! vectorise it: a short odd Taylor series near zero and (1 − e^{−2|x|}) / (1 + e^{−2|x|})
//! elsewhere, with e^y by Cody–Waite range reduction and a degree-7 polynomial. Within a few
//! f32 ulps of the correctly rounded tanh (tested); f64 keeps the exact libm tanh, which the
//! golden vectors are compared with.

/// Below this |x| the Taylor series is used (its first omitted term is < 1e-8 relative).
const SERIES_BELOW: f32 = 0.25;
/// Above this |x|, tanh(x) rounds to ±1 in f32.
const SATURATES_AT: f32 = 9.0;

/// e^y for y in [−2·SATURATES_AT, 0].
#[inline(always)]
fn exp_nonpositive(y: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split so that k · LN2_HI is exact for the |k| ≤ 26 that occur here.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let k = (y * LOG2E).round();
    let r = (y - k * LN2_HI) - k * LN2_LO;
    // e^r, |r| ≤ ln2 / 2: Taylor to r^7 (truncation < 1e-8 relative).
    let mut p = 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    // 2^k from its exponent bits (k ≥ −26 keeps it a normal number). Adding 2^23 puts the
    // integer k + 127 in the mantissa bits, which avoids a float-to-int conversion that
    // would not vectorise.
    let biased = (k + (127.0 + 8_388_608.0)).to_bits() & 0x7F_FFFF;
    let two_k = f32::from_bits(biased << 23);
    p * two_k
}

/// tanh(x) in f32, branch-free.
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let ax = x.abs().min(SATURATES_AT);
    let t = exp_nonpositive(-2.0 * ax);
    let far = (1.0 - t) / (1.0 + t);
    // x − x³/3 + 2x⁵/15 − 17x⁷/315 + 62x⁹/2835.
    let x2 = ax * ax;
    let mut s = 62.0 / 2835.0;
    s = s * x2 - 17.0 / 315.0;
    s = s * x2 + 2.0 / 15.0;
    s = s * x2 - 1.0 / 3.0;
    let near = ax + ax * x2 * s;
    let magnitude = if ax < SERIES_BELOW { near } else { far };
    magnitude.copysign(x)
}

#[inline(always)]
fn tanh_kernel(xs: &mut [f32]) {
    for x in xs {
        *x = tanh_f32(*x);
    }
}

/// tanh of every element, in place (AVX-512 or AVX2 when the CPU has them; the same
/// arithmetic either way).
pub fn tanh_in_place_f32(xs: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx2,fma")]
        unsafe fn widest(xs: &mut [f32]) {
            tanh_kernel(xs)
        }
        if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports the features `widest` was compiled for.
            return unsafe { widest(xs) };
        }
        #[target_feature(enable = "avx2,fma")]
        unsafe fn wide(xs: &mut [f32]) {
            tanh_kernel(xs)
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports the features `wide` was compiled for.
            return unsafe { wide(xs) };
        }
    }
    tanh_kernel(xs)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against f64's libm tanh rounded to f32, over a dense sweep of [−12, 12] and the
    /// neighbourhoods of the branch points.
    #[test]
    fn within_a_few_ulps_of_tanh() {
        let mut worst = 0.0f64;
        let mut xs: Vec<f32> = (-120_000..=120_000).map(|i| i as f32 * 1e-4).collect();
        let edge = SERIES_BELOW;
        xs.extend([
            1e-30,
            1e-8,
            edge.next_down(),
            edge,
            edge.next_up(),
            8.999,
            9.0,
            9.5,
            1e6,
        ]);
        xs.extend(xs.clone().iter().map(|x| -x));
        let mut ys = xs.clone();
        tanh_in_place_f32(&mut ys);
        for (x, y) in xs.iter().zip(&ys) {
            let exact = f64::from(*x).tanh();
            let ulp = f64::from(f32::EPSILON) * exact.abs().max(f64::from(f32::MIN_POSITIVE));
            worst = worst.max((f64::from(*y) - exact).abs() / ulp);
        }
        assert!(worst <= 4.0, "worst error {worst} ulp");
        assert_eq!(tanh_f32(0.0), 0.0);
        assert!(tanh_f32(-0.0).is_sign_negative());
        assert_eq!(tanh_f32(50.0), 1.0);
    }
}
