//! Per-pixel-row loops of the memory-bound ops (GroupNorm, residual join), written plainly and
//! compiled twice: once with AVX-512 enabled (chosen at run time) and once portable, so LLVM
//! vectorizes them 16 lanes wide without a global target-cpu flag.

/// Defines `pub fn $name(args)` that runs `$body` compiled with AVX-512 when the CPU has it.
macro_rules! multiversion {
    ($(#[$m:meta])* fn $name:ident($($arg:ident: $ty:ty),*) $body:block) => {
        $(#[$m])*
        #[allow(clippy::too_many_arguments)]
        pub fn $name($($arg: $ty),*) {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                #[allow(clippy::too_many_arguments)]
                unsafe fn wide($($arg: $ty),*) { body($($arg),*) }
                if crate::microkernel::has_avx512() {
                    // SAFETY: the CPU supports AVX-512F (checked at run time).
                    return unsafe { wide($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}
pub(crate) use multiversion;

multiversion! {
    /// Over consecutive pixel rows of `x` (each `k.len()` channels): `s1 += x − k`,
    /// `s2 += (x − k)²` per channel (shifted sums for a stable variance).
    fn acc_shifted(x: &[f32], k: &[f32], s1: &mut [f32], s2: &mut [f32]) {
        let c = k.len();
        let (s1, s2) = (&mut s1[..c], &mut s2[..c]);
        for row in x.chunks_exact(c) {
            for j in 0..c {
                let t = row[j] - k[j];
                s1[j] += t;
                s2[j] += t * t;
            }
        }
    }
}

multiversion! {
    /// Over consecutive pixel rows (each `scale.len()` channels): `out = x·scale + shift`, then
    /// ReLU when `relu`.
    fn affine(x: &[f32], scale: &[f32], shift: &[f32], out: &mut [f32], relu: bool) {
        let c = scale.len();
        let shift = &shift[..c];
        for (o, xr) in out.chunks_exact_mut(c).zip(x.chunks_exact(c)) {
            if relu {
                for j in 0..c {
                    o[j] = (xr[j] * scale[j] + shift[j]).max(0.0);
                }
            } else {
                for j in 0..c {
                    o[j] = xr[j] * scale[j] + shift[j];
                }
            }
        }
    }
}

multiversion! {
    /// Over consecutive pixel rows (each `scale.len()` channels):
    /// `out = max(x·scale + shift + res, 0)`.
    fn affine_add_relu(x: &[f32], scale: &[f32], shift: &[f32], res: &[f32], out: &mut [f32]) {
        let c = scale.len();
        let shift = &shift[..c];
        for ((o, xr), rr) in out.chunks_exact_mut(c).zip(x.chunks_exact(c)).zip(res.chunks_exact(c)) {
            for j in 0..c {
                o[j] = (xr[j] * scale[j] + shift[j] + rr[j]).max(0.0);
            }
        }
    }
}

multiversion! {
    /// GroupNorm backward sums over consecutive pixel rows (each `mean.len()` channels): with
    /// `g = dy` (zeroed where `relu` and `y ≤ 0`) and `x̂ = (x − mean)·rstd`: `sa += g`,
    /// `sb += g·x̂`.
    fn gn_bwd_sums(x: &[f32], y: &[f32], dy: &[f32], mean: &[f32], rstd: &[f32], relu: bool, sa: &mut [f32], sb: &mut [f32]) {
        let c = mean.len();
        let (rstd, sa, sb) = (&rstd[..c], &mut sa[..c], &mut sb[..c]);
        for ((xr, yr), gr) in x.chunks_exact(c).zip(y.chunks_exact(c)).zip(dy.chunks_exact(c)) {
            for j in 0..c {
                let g = if relu && yr[j] <= 0.0 { 0.0 } else { gr[j] };
                sa[j] += g;
                sb[j] += g * (xr[j] - mean[j]) * rstd[j];
            }
        }
    }
}

multiversion! {
    /// GroupNorm input gradient over consecutive pixel rows (each `mean.len()` channels):
    /// `dx = rstd·(gamma·g − ca − x̂·cb)` (g and x̂ as in `gn_bwd_sums`).
    fn gn_bwd_dx(x: &[f32], y: &[f32], dy: &[f32], mean: &[f32], rstd: &[f32], gamma: &[f32], ca: &[f32], cb: &[f32], relu: bool, out: &mut [f32]) {
        let c = mean.len();
        let (rstd, gamma, ca, cb) = (&rstd[..c], &gamma[..c], &ca[..c], &cb[..c]);
        for (((o, xr), yr), gr) in out
            .chunks_exact_mut(c)
            .zip(x.chunks_exact(c))
            .zip(y.chunks_exact(c))
            .zip(dy.chunks_exact(c))
        {
            for j in 0..c {
                let g = if relu && yr[j] <= 0.0 { 0.0 } else { gr[j] };
                let xhat = (xr[j] - mean[j]) * rstd[j];
                o[j] = rstd[j] * (gamma[j] * g - ca[j] - xhat * cb[j]);
            }
        }
    }
}

multiversion! {
    /// `out = max(a + b, 0)`.
    fn add_relu(a: &[f32], b: &[f32], out: &mut [f32]) {
        let n = out.len();
        let (a, b) = (&a[..n], &b[..n]);
        for j in 0..n {
            out[j] = (a[j] + b[j]).max(0.0);
        }
    }
}

multiversion! {
    /// `out = g` where `y > 0`, else 0 (ReLU backward from the output).
    fn relu_grad(g: &[f32], y: &[f32], out: &mut [f32]) {
        let n = out.len();
        let (g, y) = (&g[..n], &y[..n]);
        for j in 0..n {
            out[j] = if y[j] > 0.0 { g[j] } else { 0.0 };
        }
    }
}

multiversion! {
    /// `acc += x`.
    fn add_assign(acc: &mut [f32], x: &[f32]) {
        let n = acc.len();
        let x = &x[..n];
        for j in 0..n {
            acc[j] += x[j];
        }
    }
}
