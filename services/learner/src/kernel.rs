//! The three dense products of the network's passes (z = aW + b, gW += aᵀd, out = dWᵀ) on
//! row-major slices, computed by faer's matrix multiply on one thread. A transposed operand is
//! a transposed view, never a copy.

use crate::real::Real;

/// An m × k operand of a product: a row-major slice, used as stored or transposed.
#[derive(Debug, Clone, Copy)]
pub struct Operand<'a, R> {
    /// The values, row-major as stored.
    pub data: &'a [R],
    /// Rows as stored.
    pub rows: usize,
    /// Columns as stored.
    pub cols: usize,
    /// Use the transpose of the stored matrix.
    pub transposed: bool,
}

impl<'a, R> Operand<'a, R> {
    /// The stored `rows × cols` matrix as it is.
    pub fn plain(data: &'a [R], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            transposed: false,
        }
    }

    /// The transpose of the stored `rows × cols` matrix.
    pub fn transposed(data: &'a [R], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            transposed: true,
        }
    }
}

/// z = a W + b for `n` rows (`a`: n × din, `w`: din × dout, `z`: n × dout).
pub fn affine<R: Real>(
    a: &[R],
    w: &[R],
    b: Option<&[R]>,
    n: usize,
    din: usize,
    dout: usize,
    z: &mut [R],
) {
    let z = &mut z[..n * dout];
    if let Some(b) = b {
        for row in z.chunks_exact_mut(dout) {
            row.copy_from_slice(&b[..dout]);
        }
    }
    R::gemm(
        z,
        (n, dout),
        Operand::plain(a, n, din),
        Operand::plain(w, din, dout),
        b.is_some(),
    );
}

/// z += a W for `n` rows (`a`: n × din, `w`: din × dout, `z`: n × dout).
pub fn affine_add<R: Real>(a: &[R], w: &[R], n: usize, din: usize, dout: usize, z: &mut [R]) {
    R::gemm(
        &mut z[..n * dout],
        (n, dout),
        Operand::plain(a, n, din),
        Operand::plain(w, din, dout),
        true,
    );
}

/// gW += aᵀ d and gb += Σ_i d (`a`: n × din, `d`: n × dout).
pub fn accumulate_grad<R: Real>(
    a: &[R],
    d: &[R],
    n: usize,
    din: usize,
    dout: usize,
    gw: &mut [R],
    gb: &mut [R],
) {
    accumulate_weights(a, d, n, din, dout, gw);
    for row in d[..n * dout].chunks_exact(dout) {
        for (g, dij) in gb.iter_mut().zip(row) {
            *g += *dij;
        }
    }
}

/// gW += aᵀ d alone (a term of a weight gradient whose bias part comes elsewhere).
pub fn accumulate_weights<R: Real>(
    a: &[R],
    d: &[R],
    n: usize,
    din: usize,
    dout: usize,
    gw: &mut [R],
) {
    R::gemm(
        &mut gw[..din * dout],
        (din, dout),
        Operand::transposed(a, n, din),
        Operand::plain(d, n, dout),
        true,
    );
}

/// out = d Wᵀ (`d`: n × dout, `w`: din × dout, `out`: n × din), the step of δ back through a
/// layer.
pub fn back<R: Real>(d: &[R], w: &[R], n: usize, din: usize, dout: usize, out: &mut [R]) {
    back_into(d, w, n, din, dout, out, false);
}

/// out += d Wᵀ, as [`back`].
pub fn back_add<R: Real>(d: &[R], w: &[R], n: usize, din: usize, dout: usize, out: &mut [R]) {
    back_into(d, w, n, din, dout, out, true);
}

fn back_into<R: Real>(
    d: &[R],
    w: &[R],
    n: usize,
    din: usize,
    dout: usize,
    out: &mut [R],
    add: bool,
) {
    R::gemm(
        &mut out[..n * din],
        (n, din),
        Operand::plain(d, n, dout),
        Operand::transposed(w, din, dout),
        add,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn matrix(rows: usize, cols: usize, salt: f64) -> Vec<f64> {
        (0..rows * cols)
            .map(|i| (salt + 0.37 * i as f64).sin())
            .collect()
    }

    fn close(got: &[f64], want: &[f64]) {
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() <= 1e-12 * (1.0 + w.abs()),
                "entry {i}: {g} vs {w}"
            );
        }
    }

    /// Every product against the plain triple loops, over shapes with odd sizes and no rows.
    #[test]
    fn products_equal_the_plain_loops() {
        for &(n, din, dout) in &[
            (0, 3, 4),
            (1, 1, 1),
            (3, 5, 7),
            (10, 20, 64),
            (13, 64, 4),
            (50, 64, 64),
        ] {
            let (a, w, b) = (
                matrix(n, din, 0.1),
                matrix(din, dout, 0.2),
                matrix(1, dout, 0.3),
            );
            let d = matrix(n, dout, 0.4);
            let mut z = vec![f64::NAN; n * dout];
            affine(&a, &w, Some(&b), n, din, dout, &mut z);
            let want: Vec<f64> = (0..n * dout)
                .map(|ij| {
                    let (i, j) = (ij / dout, ij % dout);
                    b[j] + (0..din)
                        .map(|k| a[i * din + k] * w[k * dout + j])
                        .sum::<f64>()
                })
                .collect();
            close(&z, &want);
            let mut z0 = vec![f64::NAN; n * dout];
            affine(&a, &w, None, n, din, dout, &mut z0);
            let no_bias: Vec<f64> = want
                .iter()
                .enumerate()
                .map(|(ij, v)| v - b[ij % dout])
                .collect();
            close(&z0, &no_bias);

            let (mut gw, mut gb) = (matrix(din, dout, 0.5), matrix(1, dout, 0.6));
            let (gw0, gb0) = (gw.clone(), gb.clone());
            accumulate_grad(&a, &d, n, din, dout, &mut gw, &mut gb);
            let want_gw: Vec<f64> = (0..din * dout)
                .map(|kj| {
                    let (k, j) = (kj / dout, kj % dout);
                    gw0[kj]
                        + (0..n)
                            .map(|i| a[i * din + k] * d[i * dout + j])
                            .sum::<f64>()
                })
                .collect();
            let want_gb: Vec<f64> = (0..dout)
                .map(|j| gb0[j] + (0..n).map(|i| d[i * dout + j]).sum::<f64>())
                .collect();
            close(&gw, &want_gw);
            close(&gb, &want_gb);

            let mut out = vec![f64::NAN; n * din];
            back(&d, &w, n, din, dout, &mut out);
            let want_out: Vec<f64> = (0..n * din)
                .map(|ik| {
                    let (i, k) = (ik / din, ik % din);
                    (0..dout)
                        .map(|j| d[i * dout + j] * w[k * dout + j])
                        .sum::<f64>()
                })
                .collect();
            close(&out, &want_out);
            let mut twice = out.clone();
            back_add(&d, &w, n, din, dout, &mut twice);
            close(
                &twice,
                &want_out.iter().map(|v| 2.0 * v).collect::<Vec<_>>(),
            );
            let mut z2 = z0.clone();
            affine_add(&a, &w, n, din, dout, &mut z2);
            close(&z2, &no_bias.iter().map(|v| 2.0 * v).collect::<Vec<_>>());
        }
    }

    /// f32 products follow the f64 ones to single-precision rounding.
    #[test]
    fn f32_products_follow_f64() {
        let (n, din, dout) = (10, 64, 64);
        let (a, w) = (matrix(n, din, 0.7), matrix(din, dout, 0.8));
        let mut z = vec![0.0; n * dout];
        affine(&a, &w, None, n, din, dout, &mut z);
        let (a32, w32): (Vec<f32>, Vec<f32>) = (
            a.iter().map(|v| *v as f32).collect(),
            w.iter().map(|v| *v as f32).collect(),
        );
        let mut z32 = vec![0.0f32; n * dout];
        affine(&a32, &w32, None, n, din, dout, &mut z32);
        for (x, y) in z.iter().zip(&z32) {
            assert!(
                (x - f64::from(*y)).abs() < 1e-4 * (1.0 + x.abs()),
                "{x} vs {y}"
            );
        }
    }
}
