//! The floating-point types the network computes in: f64 (training, the golden vectors) and
//! f32 (online adaptation, where speed matters more than the last digits).

use core::fmt::Debug;
use core::iter::Sum;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use crate::kernel::Operand;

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
    /// c = a b, or c += a b when `add`, for the row-major `shape.0 × shape.1` matrix `c`
    /// (faer's matrix multiply, one thread).
    fn gemm(c: &mut [Self], shape: (usize, usize), a: Operand<Self>, b: Operand<Self>, add: bool);
}

/// Clears the upper halves of the AVX registers after faer's kernels, which leave them set:
/// otherwise every SSE instruction after them (libm's tanh and exp among them) waits on the
/// dirty state, and the f64 adaptation step ran 6x slower.
#[inline(always)]
fn clear_upper_halves() {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        #[target_feature(enable = "avx")]
        unsafe fn zero_upper() {
            std::arch::x86_64::_mm256_zeroupper();
        }
        // SAFETY: the CPU has AVX (checked above).
        unsafe { zero_upper() }
    }
}

/// The faer view of an operand.
fn view<T>(o: Operand<'_, T>) -> faer::MatRef<'_, T> {
    let m = faer::MatRef::from_row_major_slice(&o.data[..o.rows * o.cols], o.rows, o.cols);
    if o.transposed {
        m.transpose()
    } else {
        m
    }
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
            fn gemm(
                c: &mut [Self],
                shape: (usize, usize),
                a: Operand<Self>,
                b: Operand<Self>,
                add: bool,
            ) {
                let c = faer::MatMut::from_row_major_slice_mut(
                    &mut c[..shape.0 * shape.1],
                    shape.0,
                    shape.1,
                );
                let accum = if add {
                    faer::Accum::Add
                } else {
                    faer::Accum::Replace
                };
                faer::linalg::matmul::matmul(c, accum, view(a), view(b), 1.0, faer::Par::Seq);
                clear_upper_halves();
            }
        }
    };
}
real!(f32, crate::activation::tanh_in_place_f32);
real!(f64, |xs: &mut [f64]| xs
    .iter_mut()
    .for_each(|x| *x = x.tanh()));
