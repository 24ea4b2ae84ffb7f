//! The 8 × 8 f32 transpose as an AVX shuffle network (unpack, shuffle, lane permute): the
//! compiler does not find it on its own, and back-propagation transposes every weight matrix.

/// Writes Wᵀ (dout × din) of the row-major din × dout `w` into `wt`.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub unsafe fn transpose_f32_avx(w: &[f32], din: usize, dout: usize, wt: &mut [f32]) {
    use std::arch::x86_64::*;
    const T: usize = 8;
    let (kt, jt) = (din - din % T, dout - dout % T);
    assert!(w.len() >= din * dout && wt.len() >= din * dout);
    for k0 in (0..kt).step_by(T) {
        for j0 in (0..jt).step_by(T) {
            // SAFETY: rows k0..k0 + 8, columns j0..j0 + 8 lie inside w (asserted sizes).
            let r: [__m256; T] = std::array::from_fn(|i| unsafe {
                _mm256_loadu_ps(w[(k0 + i) * dout + j0..][..T].as_ptr())
            });
            let t0 = _mm256_unpacklo_ps(r[0], r[1]);
            let t1 = _mm256_unpackhi_ps(r[0], r[1]);
            let t2 = _mm256_unpacklo_ps(r[2], r[3]);
            let t3 = _mm256_unpackhi_ps(r[2], r[3]);
            let t4 = _mm256_unpacklo_ps(r[4], r[5]);
            let t5 = _mm256_unpackhi_ps(r[4], r[5]);
            let t6 = _mm256_unpacklo_ps(r[6], r[7]);
            let t7 = _mm256_unpackhi_ps(r[6], r[7]);
            // Columns c | c + 4 of rows 0..4 (s0..s3) and rows 4..8 (s4..s7).
            let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let s1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let s3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let s5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let s7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            let cols = [
                _mm256_permute2f128_ps::<0x20>(s0, s4),
                _mm256_permute2f128_ps::<0x20>(s1, s5),
                _mm256_permute2f128_ps::<0x20>(s2, s6),
                _mm256_permute2f128_ps::<0x20>(s3, s7),
                _mm256_permute2f128_ps::<0x31>(s0, s4),
                _mm256_permute2f128_ps::<0x31>(s1, s5),
                _mm256_permute2f128_ps::<0x31>(s2, s6),
                _mm256_permute2f128_ps::<0x31>(s3, s7),
            ];
            for (c, v) in cols.iter().enumerate() {
                let out = &mut wt[(j0 + c) * din + k0..][..T];
                // SAFETY: `out` holds 8 floats.
                unsafe { _mm256_storeu_ps(out.as_mut_ptr(), *v) };
            }
        }
    }
    // The ragged edges (and matrices smaller than a tile), element by element.
    if kt < din || jt < dout {
        for k in 0..din {
            let js = if k < kt { jt } else { 0 };
            for j in js..dout {
                wt[j * din + k] = w[k * dout + j];
            }
        }
    }
}
