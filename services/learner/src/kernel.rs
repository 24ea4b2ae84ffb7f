//! The three dense kernels of the network's passes (z = aW + b, gW += aᵀd, out = dWᵀ),
//! register-blocked over a few rows and a vector-wide block of columns.
//!
//! Blocking only reorders the loops *between* output elements: every element still sums
//! its terms one by one in the same order as the plain triple loop, so blocked and plain
//! results are bit-identical (tested below) and so are the AVX2 and baseline builds of a
//! kernel up to the fused multiply-adds of the AVX2+FMA build (see `dispatch!`).

use crate::real::Real;

/// Rows per register block.
const ROWS: usize = 4;

/// s + a·b, fused into one rounding when `FUSED` (the AVX2+FMA build).
#[inline(always)]
fn mac<R: Real, const FUSED: bool>(s: R, a: R, b: R) -> R {
    if FUSED {
        a.mul_add(b, s)
    } else {
        s + a * b
    }
}

/// z = a W + b for `n` rows (`a`: n × din, `w`: din × dout, `z`: n × dout).
#[inline(always)]
fn affine_kernel<R: Real, const COLS: usize, const FUSED: bool>(
    a: &[R],
    w: &[R],
    b: Option<&[R]>,
    n: usize,
    din: usize,
    dout: usize,
    z: &mut [R],
) {
    let (wide, quad) = column_split::<COLS>(dout);
    let m = Dims { n, din, dout };
    affine_cols::<R, COLS, FUSED>(a, w, b, m, 0..wide, z);
    affine_cols::<R, 4, FUSED>(a, w, b, m, wide..quad, z);
    affine_cols::<R, 1, FUSED>(a, w, b, m, quad..dout, z);
}

/// Where the blocks of `COLS`, then 4, then 1 columns of a `dout`-wide output end.
#[inline(always)]
fn column_split<const COLS: usize>(dout: usize) -> (usize, usize) {
    let wide = dout - dout % COLS;
    (wide, wide + (dout - wide) / 4 * 4)
}

/// The shape of one product: rows, inner and output widths.
#[derive(Clone, Copy)]
struct Dims {
    n: usize,
    din: usize,
    dout: usize,
}

/// Columns `cols` of [`affine_kernel`] in tiles of `ROWS` (then 1) rows × `W` columns.
#[inline(always)]
fn affine_cols<R: Real, const W: usize, const FUSED: bool>(
    a: &[R],
    w: &[R],
    b: Option<&[R]>,
    m: Dims,
    cols: std::ops::Range<usize>,
    z: &mut [R],
) {
    for j0 in cols.step_by(W) {
        let mut i = 0;
        while i + ROWS <= m.n {
            affine_tile::<R, ROWS, W, FUSED>(a, w, b, m, i, j0, z);
            i += ROWS;
        }
        while i < m.n {
            affine_tile::<R, 1, W, FUSED>(a, w, b, m, i, j0, z);
            i += 1;
        }
    }
}

/// Rows `i0..i0 + RB`, columns `j0..j0 + W` of [`affine_kernel`], held in registers.
#[inline(always)]
fn affine_tile<R: Real, const RB: usize, const W: usize, const FUSED: bool>(
    a: &[R],
    w: &[R],
    b: Option<&[R]>,
    m: Dims,
    i0: usize,
    j0: usize,
    z: &mut [R],
) {
    let mut acc = [[R::default(); W]; RB];
    if let Some(b) = b {
        for row in &mut acc {
            row.copy_from_slice(&b[j0..j0 + W]);
        }
    }
    for k in 0..m.din {
        let wk = &w[k * m.dout + j0..k * m.dout + j0 + W];
        for (r, row) in acc.iter_mut().enumerate() {
            let aik = a[(i0 + r) * m.din + k];
            for (s, wkj) in row.iter_mut().zip(wk) {
                *s = mac::<R, FUSED>(*s, aik, *wkj);
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        let at = (i0 + r) * m.dout + j0;
        z[at..at + W].copy_from_slice(row);
    }
}

/// gW += aᵀ d and gb += Σ_i d (`a`: n × din, `d`: n × dout).
#[inline(always)]
fn accumulate_grad_kernel<R: Real, const COLS: usize, const FUSED: bool>(
    a: &[R],
    d: &[R],
    n: usize,
    din: usize,
    dout: usize,
    gw: &mut [R],
    gb: &mut [R],
) {
    let (wide, quad) = column_split::<COLS>(dout);
    let m = Dims { n, din, dout };
    grad_cols::<R, COLS, FUSED>(a, d, m, 0..wide, gw);
    grad_cols::<R, 4, FUSED>(a, d, m, wide..quad, gw);
    grad_cols::<R, 1, FUSED>(a, d, m, quad..dout, gw);
    for i in 0..n {
        for (g, dij) in gb.iter_mut().zip(&d[i * dout..(i + 1) * dout]) {
            *g += *dij;
        }
    }
}

/// Columns `cols` of gW in tiles of `ROWS` (then 1) rows × `W` columns.
#[inline(always)]
fn grad_cols<R: Real, const W: usize, const FUSED: bool>(
    a: &[R],
    d: &[R],
    m: Dims,
    cols: std::ops::Range<usize>,
    gw: &mut [R],
) {
    for j0 in cols.step_by(W) {
        let mut k = 0;
        while k + ROWS <= m.din {
            grad_tile::<R, ROWS, W, FUSED>(a, d, m, k, j0, gw);
            k += ROWS;
        }
        while k < m.din {
            grad_tile::<R, 1, W, FUSED>(a, d, m, k, j0, gw);
            k += 1;
        }
    }
}

/// Rows `k0..k0 + RB`, columns `j0..j0 + W` of gW += aᵀ d, held in registers.
#[inline(always)]
fn grad_tile<R: Real, const RB: usize, const W: usize, const FUSED: bool>(
    a: &[R],
    d: &[R],
    m: Dims,
    k0: usize,
    j0: usize,
    gw: &mut [R],
) {
    let mut acc = [[R::default(); W]; RB];
    for (r, row) in acc.iter_mut().enumerate() {
        let at = (k0 + r) * m.dout + j0;
        row.copy_from_slice(&gw[at..at + W]);
    }
    for i in 0..m.n {
        let di = &d[i * m.dout + j0..i * m.dout + j0 + W];
        for (r, row) in acc.iter_mut().enumerate() {
            let aik = a[i * m.din + k0 + r];
            for (s, dij) in row.iter_mut().zip(di) {
                *s = mac::<R, FUSED>(*s, aik, *dij);
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        let at = (k0 + r) * m.dout + j0;
        gw[at..at + W].copy_from_slice(row);
    }
}

/// out = d Wᵀ given Wᵀ (`d`: n × dout, `wt`: dout × din, `out`: n × din).
#[inline(always)]
fn back_kernel<R: Real, const COLS: usize, const FUSED: bool>(
    d: &[R],
    wt: &[R],
    n: usize,
    din: usize,
    dout: usize,
    out: &mut [R],
) {
    // The same product as affine with (a, w) = (d, Wᵀ), no bias: sums over j in order.
    affine_kernel::<R, COLS, FUSED>(d, wt, None, n, dout, din, out);
}

/// Runs `$kernel` compiled for AVX-512 or AVX2, with fused multiply-adds, when the CPU has
/// them (detected at run time), else for the baseline target with separate multiplies and
/// adds. The register width only changes how many output elements are computed side by
/// side, never the order of a sum, so results are the same on every machine with FMA.
/// Column blocks are two registers wide.
macro_rules! dispatch {
    ($(#[$doc:meta])* $vis:vis fn $name:ident => $kernel:ident ( $($arg:ident : $ty:ty),* )) => {
        $(#[$doc])*
        $vis fn $name<R: Real>($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2,fma")]
                unsafe fn widest<R: Real>($($arg: $ty),*) {
                    if std::mem::size_of::<R>() == 4 {
                        $kernel::<R, 32, true>($($arg),*)
                    } else {
                        $kernel::<R, 16, true>($($arg),*)
                    }
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn wide<R: Real>($($arg: $ty),*) {
                    if std::mem::size_of::<R>() == 4 {
                        $kernel::<R, 16, true>($($arg),*)
                    } else {
                        $kernel::<R, 8, true>($($arg),*)
                    }
                }
                if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU supports the features `widest` was compiled for.
                    return unsafe { widest::<R>($($arg),*) };
                }
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU supports the features `wide` was compiled for.
                    return unsafe { wide::<R>($($arg),*) };
                }
            }
            $kernel::<R, 8, false>($($arg),*)
        }
    };
}

dispatch!(
    /// z = a W + b for `n` rows (`a`: n × din, `w`: din × dout).
    pub fn affine => affine_kernel(a: &[R], w: &[R], b: Option<&[R]>, n: usize, din: usize, dout: usize, z: &mut [R])
);
dispatch!(
    /// gW += aᵀ d and gb += Σ_i d (`a`: n × din, `d`: n × dout).
    pub fn accumulate_grad => accumulate_grad_kernel(a: &[R], d: &[R], n: usize, din: usize, dout: usize, gw: &mut [R], gb: &mut [R])
);
dispatch!(
    /// out = d Wᵀ from the transposed weights `wt` (dout × din).
    pub fn back_transposed => back_kernel(d: &[R], wt: &[R], n: usize, din: usize, dout: usize, out: &mut [R])
);

/// Wᵀ (dout × din) of a row-major din × dout matrix, through 8 × 8 tiles in registers
/// (in f32 with AVX: the shuffle network of [`crate::transpose`]).
pub fn transpose<R: Real>(w: &[R], din: usize, dout: usize) -> Vec<R> {
    let mut wt = vec![R::default(); din * dout];
    #[cfg(target_arch = "x86_64")]
    if std::any::TypeId::of::<R>() == std::any::TypeId::of::<f32>()
        && std::is_x86_feature_detected!("avx")
    {
        // SAFETY: R is f32 itself, so both slices are f32 slices of the same length.
        let (w32, wt32) = unsafe {
            (
                std::slice::from_raw_parts(w.as_ptr() as *const f32, w.len()),
                std::slice::from_raw_parts_mut(wt.as_mut_ptr() as *mut f32, wt.len()),
            )
        };
        // SAFETY: the CPU has AVX.
        unsafe { crate::transpose::transpose_f32_avx(w32, din, dout, wt32) };
        return wt;
    }
    transpose_into(w, din, dout, &mut wt);
    wt
}

dispatch!(
    /// Writes Wᵀ (dout × din) of a row-major din × dout matrix into `wt`.
    fn transpose_into => transpose_kernel(w: &[R], din: usize, dout: usize, wt: &mut [R])
);

#[inline(always)]
fn transpose_kernel<R: Real, const COLS: usize, const FUSED: bool>(
    w: &[R],
    din: usize,
    dout: usize,
    wt: &mut [R],
) {
    const T: usize = 8;
    let (kt, jt) = (din - din % T, dout - dout % T);
    for k0 in (0..kt).step_by(T) {
        for j0 in (0..jt).step_by(T) {
            let mut tile = [[R::default(); T]; T];
            for (r, row) in tile.iter_mut().enumerate() {
                row.copy_from_slice(&w[(k0 + r) * dout + j0..(k0 + r) * dout + j0 + T]);
            }
            for c in 0..T {
                let out = &mut wt[(j0 + c) * din + k0..(j0 + c) * din + k0 + T];
                for (o, row) in out.iter_mut().zip(&tile) {
                    *o = row[c];
                }
            }
        }
    }
    // The ragged edges, element by element.
    for k in 0..din {
        let js = if k < kt { jt } else { 0 };
        for j in js..dout {
            wt[j * din + k] = w[k * dout + j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn matrix(rows: usize, cols: usize, salt: f64) -> Vec<f64> {
        (0..rows * cols)
            .map(|i| (salt + 0.37 * i as f64).sin())
            .collect()
    }

    /// s + a·b as the dispatched kernels compute it on this CPU.
    fn mac(s: f64, a: f64, b: f64) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            return a.mul_add(b, s);
        }
        s + a * b
    }

    #[test]
    fn transpose_moves_every_element_in_f32_too() {
        for (din, dout) in [(64, 64), (20, 64), (64, 4), (13, 9), (17, 24)] {
            let w: Vec<f32> = matrix(din, dout, 0.9).iter().map(|v| *v as f32).collect();
            let wt = transpose(&w, din, dout);
            for k in 0..din {
                for j in 0..dout {
                    assert_eq!(wt[j * din + k], w[k * dout + j], "{din}x{dout} ({k},{j})");
                }
            }
        }
    }

    #[test]
    fn transpose_moves_every_element() {
        for (din, dout) in [(64, 64), (20, 64), (64, 4), (13, 9), (1, 1)] {
            let w = matrix(din, dout, 0.7);
            let wt = transpose(&w, din, dout);
            for k in 0..din {
                for j in 0..dout {
                    assert_eq!(wt[j * din + k], w[k * dout + j], "{din}x{dout} ({k},{j})");
                }
            }
        }
    }

    /// The blocked kernels against the plain triple loops, bit for bit, on shapes with and
    /// without remainders in both blocked dimensions.
    #[test]
    fn blocked_kernels_equal_the_plain_loops_exactly() {
        for (n, din, dout) in [
            (10, 20, 64),
            (7, 13, 9),
            (1, 3, 4),
            (5, 64, 4),
            (9, 8, 16),
            (6, 40, 36),
        ] {
            let (a, w, b) = (
                matrix(n, din, 0.1),
                matrix(din, dout, 0.2),
                matrix(1, dout, 0.3),
            );
            let mut z = vec![0.0; n * dout];
            affine(&a, &w, Some(&b), n, din, dout, &mut z);
            for i in 0..n {
                for j in 0..dout {
                    let mut s = b[j];
                    for k in 0..din {
                        s = mac(s, a[i * din + k], w[k * dout + j]);
                    }
                    assert_eq!(z[i * dout + j], s, "affine {n}x{din}x{dout} at ({i},{j})");
                }
            }
            let d = matrix(n, dout, 0.4);
            let (mut gw, mut gb) = (matrix(din, dout, 0.5), matrix(1, dout, 0.6));
            let (gw0, gb0) = (gw.clone(), gb.clone());
            accumulate_grad(&a, &d, n, din, dout, &mut gw, &mut gb);
            for k in 0..din {
                for j in 0..dout {
                    let mut s = gw0[k * dout + j];
                    for i in 0..n {
                        s = mac(s, a[i * din + k], d[i * dout + j]);
                    }
                    assert_eq!(gw[k * dout + j], s, "grad {n}x{din}x{dout} at ({k},{j})");
                }
            }
            for j in 0..dout {
                let mut s = gb0[j];
                for i in 0..n {
                    s += d[i * dout + j];
                }
                assert_eq!(gb[j], s);
            }
            let mut out = vec![0.0; n * din];
            back_transposed(&d, &transpose(&w, din, dout), n, din, dout, &mut out);
            for i in 0..n {
                for k in 0..din {
                    let mut s = 0.0;
                    for j in 0..dout {
                        s = mac(s, d[i * dout + j], w[k * dout + j]);
                    }
                    assert_eq!(out[i * din + k], s, "back {n}x{din}x{dout} at ({i},{k})");
                }
            }
        }
    }
}
