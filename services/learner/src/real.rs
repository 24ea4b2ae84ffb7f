//! The floating-point types the network computes in: f64 (training, the golden vectors) and
//! f32 (online adaptation, where speed matters more than the last digits).

use core::fmt::Debug;
use core::iter::Sum;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// f32 or f64.
pub trait Real:
    Copy
    + Default
    + PartialEq
    + PartialOrd
    + Debug
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Sum
{
    /// The value nearest to `v`.
    fn from_f64(v: f64) -> Self;
    /// As f64 (exact).
    fn to_f64(self) -> f64;
    /// Hyperbolic tangent.
    fn tanh(self) -> Self;
    /// e^self.
    fn exp(self) -> Self;
    /// self · a + b with one rounding.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// tanh of a whole layer in place (f32: the vectorised [`crate::activation`] tanh).
    fn tanh_in_place(xs: &mut [Self]);
}

macro_rules! real {
    ($t:ty, $tanh_in_place:expr) => {
        impl Real for $t {
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                f64::from(self)
            }
            #[inline(always)]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                <$t>::mul_add(self, a, b)
            }
            #[inline(always)]
            fn tanh_in_place(xs: &mut [Self]) {
                $tanh_in_place(xs)
            }
        }
    };
}
real!(f32, crate::activation::tanh_in_place_f32);
real!(f64, |xs: &mut [f64]| xs
    .iter_mut()
    .for_each(|x| *x = x.tanh()));
