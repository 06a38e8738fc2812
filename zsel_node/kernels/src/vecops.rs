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

multiversion! {
    /// `s1 += x − k`, `s2 += (x − k)²` element-wise (shifted sums for a stable variance).
    fn acc_shifted(x: &[f32], k: &[f32], s1: &mut [f32], s2: &mut [f32]) {
        let n = x.len();
        let (k, s1, s2) = (&k[..n], &mut s1[..n], &mut s2[..n]);
        for j in 0..n {
            let t = x[j] - k[j];
            s1[j] += t;
            s2[j] += t * t;
        }
    }
}

multiversion! {
    /// `out = x·scale + shift`, then ReLU when `relu`.
    fn affine(x: &[f32], scale: &[f32], shift: &[f32], out: &mut [f32], relu: bool) {
        let n = out.len();
        let (x, scale, shift) = (&x[..n], &scale[..n], &shift[..n]);
        if relu {
            for j in 0..n {
                out[j] = (x[j] * scale[j] + shift[j]).max(0.0);
            }
        } else {
            for j in 0..n {
                out[j] = x[j] * scale[j] + shift[j];
            }
        }
    }
}

multiversion! {
    /// GroupNorm backward sums: with `g = dy` (zeroed where `relu` and `y ≤ 0`) and
    /// `x̂ = (x − mean)·rstd`: `sa += g`, `sb += g·x̂`.
    fn gn_bwd_sums(x: &[f32], y: &[f32], dy: &[f32], mean: &[f32], rstd: &[f32], relu: bool, sa: &mut [f32], sb: &mut [f32]) {
        let n = x.len();
        let (y, dy, mean, rstd, sa, sb) = (&y[..n], &dy[..n], &mean[..n], &rstd[..n], &mut sa[..n], &mut sb[..n]);
        for j in 0..n {
            let g = if relu && y[j] <= 0.0 { 0.0 } else { dy[j] };
            sa[j] += g;
            sb[j] += g * (x[j] - mean[j]) * rstd[j];
        }
    }
}

multiversion! {
    /// GroupNorm input gradient: `dx = rstd·(gamma·g − ca − x̂·cb)` (g and x̂ as in `gn_bwd_sums`).
    fn gn_bwd_dx(x: &[f32], y: &[f32], dy: &[f32], mean: &[f32], rstd: &[f32], gamma: &[f32], ca: &[f32], cb: &[f32], relu: bool, out: &mut [f32]) {
        let n = out.len();
        let (x, y, dy, mean, rstd) = (&x[..n], &y[..n], &dy[..n], &mean[..n], &rstd[..n]);
        let (gamma, ca, cb) = (&gamma[..n], &ca[..n], &cb[..n]);
        for j in 0..n {
            let g = if relu && y[j] <= 0.0 { 0.0 } else { dy[j] };
            let xhat = (x[j] - mean[j]) * rstd[j];
            out[j] = rstd[j] * (gamma[j] * g - ca[j] - xhat * cb[j]);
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
