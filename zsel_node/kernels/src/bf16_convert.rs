//! f32 → bf16 rounding (to nearest even) of activations and weights for the bf16 inference path.
//! bf16 values are kept as their `u16` bit patterns (the upper half of the f32).

/// bf16 bits of `v`, rounded to nearest even (NaN stays NaN); subnormals flush to a signed zero,
/// as the AVX512-BF16 conversion instructions do.
#[inline]
pub fn to_bf16(v: f32) -> u16 {
    let b = v.to_bits();
    if v.is_nan() {
        return ((b >> 16) | 0x40) as u16;
    }
    if b & 0x7f80_0000 == 0 {
        return ((b >> 16) & 0x8000) as u16;
    }
    ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

/// The f32 value of bf16 bits.
#[inline]
pub fn from_bf16(b: u16) -> f32 {
    f32::from_bits((b as u32) << 16)
}

/// A raw `u16` output pointer shared by threads writing disjoint parts of one buffer.
#[derive(Clone, Copy)]
pub struct SharedMutU16(pub *mut u16);
impl SharedMutU16 {
    /// The pointer (a method, so closures capture the Send wrapper, not the raw field).
    pub fn get(&self) -> *mut u16 {
        self.0
    }
}
// SAFETY: users only write disjoint regions from different threads.
unsafe impl Send for SharedMutU16 {}
// SAFETY: as above.
unsafe impl Sync for SharedMutU16 {}

/// A buffer of `n` integers (`u16`, `u32`) whose contents the caller overwrites completely
/// before reading (skips zeroing large buffers). Zeroed in debug builds.
pub fn uninit<T: Copy + Default>(n: usize) -> Vec<T> {
    if cfg!(debug_assertions) {
        return vec![T::default(); n];
    }
    let mut v = Vec::with_capacity(n);
    // SAFETY: only used for plain integers (every bit pattern valid); callers write every
    // element before reading it.
    #[allow(clippy::uninit_vec)]
    unsafe {
        v.set_len(n)
    };
    v
}

/// Rows of `c` f32 channels (channels-last activations) → rows of `c2 ≥ c` bf16 channels, the
/// extra channels zero (so bf16 pairs never straddle two pixels).
pub fn rows_to_bf16(x: &[f32], c: usize, c2: usize) -> Vec<u16> {
    if c == 0 || x.is_empty() {
        return Vec::new();
    }
    debug_assert!(c2 >= c && x.len().is_multiple_of(c));
    let rows = x.len() / c;
    // Every value is written below (pad channels included).
    let mut out = uninit(rows * c2);
    let dst = SharedMutU16(out.as_mut_ptr());
    // Items of about 16 K values.
    let per = (16_384 / c2).max(1);
    crate::par::for_each_sized(rows.div_ceil(per), rows * c2, |i| {
        let (r0, r1) = (i * per, ((i + 1) * per).min(rows));
        // SAFETY: rows r0..r1 of the output belong to this item only.
        let o = unsafe { std::slice::from_raw_parts_mut(dst.get().add(r0 * c2), (r1 - r0) * c2) };
        let src = &x[r0 * c..r1 * c];
        if c == c2 {
            convert(src, o);
        } else {
            for (s, d) in src.chunks_exact(c).zip(o.chunks_exact_mut(c2)) {
                convert(s, &mut d[..c]);
                d[c..].fill(0);
            }
        }
    });
    out
}

/// `dst[i] = to_bf16(src[i])`, 32 values per instruction with AVX512-BF16.
fn convert(src: &[f32], dst: &mut [u16]) {
    #[cfg(target_arch = "x86_64")]
    if crate::precision::has_bf16() {
        // SAFETY: the CPU supports AVX-512F and AVX512-BF16 (checked above).
        return unsafe { convert_avx512(src, dst) };
    }
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = to_bf16(s);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn convert_avx512(src: &[f32], dst: &mut [u16]) {
    use std::arch::x86_64::*;
    let n = src.len().min(dst.len());
    let mut i = 0;
    while i + 32 <= n {
        // SAFETY: 32 values at i are inside both slices.
        unsafe {
            let lo = _mm512_loadu_ps(src.as_ptr().add(i));
            let hi = _mm512_loadu_ps(src.as_ptr().add(i + 16));
            // Low half of the result from the second operand.
            let v: __m512i = std::mem::transmute(_mm512_cvtne2ps_pbh(hi, lo));
            _mm512_storeu_si512(dst.as_mut_ptr().add(i) as *mut _, v);
        }
        i += 32;
    }
    for j in i..n {
        dst[j] = to_bf16(src[j]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_to_nearest_even() {
        // 1 + 2^-8 lies halfway between bf16 1.0 and 1 + 2^-7: ties go to the even 1.0.
        assert_eq!(from_bf16(to_bf16(1.0 + 1.0 / 256.0)), 1.0);
        assert_eq!(
            from_bf16(to_bf16(1.0 + 3.0 / 256.0)),
            1.0 + 4.0 / 256.0,
            "tie rounds to even mantissa"
        );
        assert_eq!(from_bf16(to_bf16(1.0 + 1.1 / 256.0)), 1.0 + 2.0 / 256.0);
        assert_eq!(from_bf16(to_bf16(-2.5)), -2.5);
        assert!(from_bf16(to_bf16(f32::NAN)).is_nan());
        assert_eq!(to_bf16(-1e-40), 0x8000);
    }

    /// The vector conversion (when the CPU has it) equals the scalar rounding, and odd channel
    /// counts get a zero pad channel per row.
    #[test]
    fn rows_convert_like_the_scalar_rounding() {
        let mut x: Vec<f32> = (0..7 * 45)
            .map(|i| ((i as f32) * 0.731).sin() * 10f32.powi(i % 7 - 3))
            .collect();
        x[3] = 1e-39;
        x[4] = -3e-40;
        let even = rows_to_bf16(&x, 45, 45);
        assert!(even.iter().zip(&x).all(|(&b, &v)| b == to_bf16(v)));
        let padded = rows_to_bf16(&x, 45, 46);
        for (r, row) in padded.chunks_exact(46).enumerate() {
            assert_eq!(row[45], 0);
            assert!((0..45).all(|j| row[j] == to_bf16(x[r * 45 + j])));
        }
    }
}
