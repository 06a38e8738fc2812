//! Lane-wise span kernels: the per-pixel loops of room walls, floors, plain ceilings and
//! panel faces written once ([`span_kernels`]) over a small set of vector operations and
//! instantiated for SSE2 (4 lanes, part of x86-64) and AVX2 (8 lanes, for the AVX2 build of
//! the frame loop). Each kernel does the float operations of its scalar loop in the frame
//! loop lane by lane, in the same order (no FMA; `min`/`max` with the bound second, which
//! SSE returns for NaN, as `f32::min`/`max` do; comparisons as selects), so every build gives
//! the same bytes. A kernel starts at pixel `from` and returns where it stopped: at the
//! span's end when the span holds at least one vector (the last vector may overlap the one
//! before; each pixel depends on its own inputs only, so those pixels are rewritten with the
//! same values), else at `from`, and the scalar loop finishes the span. Faces are shaded in
//! the kernel that picks their colours (no per-row texel buffer between the two), which
//! measured faster than buffering.

/// Added before truncating to an integer, so truncation is the floor for coordinates above
/// −2^20 (see `texture::floor_bounded`).
const OFF: f32 = 1_048_576.0;

#[cfg(target_arch = "x86_64")]
use super::SemanticPixel;

/// Rows per chunk of the face kernels' texel buffers.
pub(super) const FACE_CHUNK: usize = 64;

/// A floor texture as the floor kernel reads it: texel (i, j) of a tiling power-of-two grid
/// is `texels[(j << log2_w) | i]`.
#[derive(Clone, Copy)]
pub(super) struct TileLookup<'a> {
    pub per_m_u: f32,
    pub per_m_v: f32,
    pub mask_u: i32,
    pub mask_v: i32,
    pub log2_w: u32,
    pub texels: &'a [u32],
}

/// The kernels, given the vector type `F` (f32 lanes), `I` (i32 lanes), lane count `N` and
/// the operations in scope; `$attr` are the attributes each kernel needs (inlining, or the
/// target feature its operations need).
macro_rules! span_kernels {
    ($(#[$attr:meta])*) => {
        /// Room-wall pixels: texel `clamp(floor(j0 + v·dj))` of a baked wall column, shaded
        /// by `kf / 256`, with depth `t` and semantic word `sem_word` (the pixel's bytes).
        ///
        /// # Safety
        /// The CPU must have the instructions of this module; `texels` must be non-empty.
        $(#[$attr])*
        #[allow(clippy::too_many_arguments)]
        pub unsafe fn wall(
            out: &mut [u32],
            depth: &mut [f32],
            sem: &mut [SemanticPixel],
            v: &[f32],
            texels: &[u32],
            (j0, dj, kf): (f32, f32, u32),
            (t, sem_word): (f32, u32),
            from: usize,
        ) -> usize {
            let n = out.len().min(depth.len()).min(sem.len()).min(v.len());
            let hi = OFF + (texels.len() - 1) as f32;
            let (vj0, vdj, voff, vhi) = (splat(j0), splat(dj), splat(OFF), splat(hi));
            let ioff = splat_i(OFF as i32);
            let vkf = splat_i(kf as i32);
            let (vt, vsem) = (splat(t), splat_i(sem_word as i32));
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let y = add(add(vj0, mul(load(v.as_ptr().add(i)), vdj)), voff);
                let j = sub_i(cvtt(min(max(y, voff), vhi)), ioff);
                store(out.as_mut_ptr().add(i), shade(gather_down(texels, j), vkf));
                store_f(depth.as_mut_ptr().add(i), vt);
                store(sem.as_mut_ptr().add(i) as *mut u32, vsem);
                i += N;
            }
            i
        }

        /// Floor pixels at distances `t` with row brightness `k`: texel at `o + d·t` of a
        /// tiling floor texture, darkened by `ao = min(0.6 + (ct − t)·1.2, 1)` in front of
        /// the contact distance `ct`, shaded by `(k·ao)·256`.
        ///
        /// # Safety
        /// As [`wall`]; `tex` must index inside its texels for every (i, j).
        $(#[$attr])*
        #[allow(clippy::too_many_arguments)]
        pub unsafe fn floor(
            out: &mut [u32],
            t: &[f32],
            k: &[f32],
            o: Vec2,
            d: Vec2,
            ct: f32,
            tex: &TileLookup<'_>,
            from: usize,
        ) -> usize {
            let n = out.len().min(t.len()).min(k.len());
            let (vox, voy, vdx, vdy) = (splat(o.x), splat(o.y), splat(d.x), splat(d.y));
            let (vtu, vtv, voff) = (splat(tex.per_m_u), splat(tex.per_m_v), splat(OFF));
            let (ioff, mu, mv) = (splat_i(OFF as i32), splat_i(tex.mask_u), splat_i(tex.mask_v));
            let (vct, one, zero) = (splat(ct), splat(1.0), splat(0.0));
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let vt = load(t.as_ptr().add(i));
                let ao = min(add(splat(0.6), mul(sub(vct, vt), splat(1.2))), one);
                let qx = add(vox, mul(vdx, vt));
                let qy = add(voy, mul(vdy, vt));
                let ti = and_i(sub_i(cvtt(add(mul(qx, vtu), voff)), ioff), mu);
                let tj = and_i(sub_i(cvtt(add(mul(qy, vtv), voff)), ioff), mv);
                let texel = gather(tex.texels, or_i(shl_i(tj, tex.log2_w), ti));
                let kf = cvtt(max(mul(mul(load(k.as_ptr().add(i)), ao), splat(256.0)), zero));
                store(out.as_mut_ptr().add(i), shade(texel, kf));
                i += N;
            }
            i
        }

        /// Rows of a one-colour horizontal face `dz` from the eye: depth `t = dz·inv_v`
        /// and `colour` shaded by `k_face·falloff(t)`, each channel `(c·k) as u8`.
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        pub unsafe fn flat_top(
            rgb: &mut [u32],
            depth: &mut [f32],
            inv_v: &[f32],
            dz: f32,
            k_face: f32,
            colour: [f32; 3],
            from: usize,
        ) -> usize {
            let n = rgb.len().min(depth.len()).min(inv_v.len());
            let (vdz, vk, one, zero, top) =
                (splat(dz), splat(k_face), splat(1.0), splat(0.0), splat(255.0));
            let c = [splat(colour[0]), splat(colour[1]), splat(colour[2])];
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let t = mul(vdz, load(inv_v.as_ptr().add(i)));
                let falloff = div(one, add(one, mul(mul(splat(0.012), t), t)));
                let k = mul(vk, falloff);
                let ch = |x: F| cvtt(min(max(mul(x, k), zero), top));
                let px = or_i(or_i(ch(c[0]), shl_i(ch(c[1]), 8)), shl_i(ch(c[2]), 16));
                store(rgb.as_mut_ptr().add(i), px);
                store_f(depth.as_mut_ptr().add(i), t);
                i += N;
            }
            i
        }

        /// Face pixels of unlit colour `ch` at heights `z` lit by `k0`: each channel
        /// `(c·(k0·ao(z))) as u8` with `FaceRun::ao`'s darkening near the floor (and, for
        /// `wall`s, the ceiling at `ceil`), packed 0x00BBGGRR.
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        unsafe fn lit_face(z: F, k0: F, (wall, ceil): (bool, f32), ch: [F; 3]) -> I {
            let one = splat(1.0);
            let ao = if wall {
                let a = min(add(splat(0.72), mul(z, splat(1.1))), one);
                let b = min(add(splat(0.8), mul(sub(splat(ceil), z), one)), one);
                mul(a, b)
            } else {
                min(add(splat(0.78), mul(z, splat(0.9))), one)
            };
            let k = mul(k0, ao);
            let c = |x: F| cvtt(min(max(mul(x, k), splat(0.0)), splat(255.0)));
            or_i(or_i(c(ch[0]), shl_i(c(ch[1]), 8)), shl_i(c(ch[2]), 16))
        }

        /// Object-face and material-wall pixels from their unlit texels (`ch[c][i]`:
        /// channel c of row i), heights `z` and light `k0`: each channel
        /// `(c·(k0·ao(z))) as u8` with `FaceRun::ao`'s darkening near the floor (and, for
        /// `wall`s, the ceiling at `ceil`), as `pack_rgb` does per pixel.
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        pub unsafe fn face(
            out: &mut [u32],
            z: &[f32],
            ch: &[[f32; FACE_CHUNK]; 3],
            k0: f32,
            (wall, ceil): (bool, f32),
            from: usize,
        ) -> usize {
            let n = out.len().min(z.len()).min(FACE_CHUNK);
            let vk0 = splat(k0);
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let vz = load(z.as_ptr().add(i));
                let texel = std::array::from_fn(|c| load(ch[c].as_ptr().add(i)));
                store(out.as_mut_ptr().add(i), lit_face(vz, vk0, (wall, ceil), texel));
                i += N;
            }
            i
        }

        /// Rows of a patterned horizontal face `dz` from the eye from their unlit texels
        /// (`ch[c][i]`): depth `t = dz·inv_v` and each channel `(c·(k_face·falloff(t))) as
        /// u8`, as `top_span`'s per-pixel loop.
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        pub unsafe fn patterned_top(
            rgb: &mut [u32],
            depth: &mut [f32],
            inv_v: &[f32],
            ch: &[[f32; FACE_CHUNK]; 3],
            dz: f32,
            k_face: f32,
            from: usize,
        ) -> usize {
            let n = rgb.len().min(depth.len()).min(inv_v.len()).min(FACE_CHUNK);
            let (vdz, vk, one, zero, top) =
                (splat(dz), splat(k_face), splat(1.0), splat(0.0), splat(255.0));
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let t = mul(vdz, load(inv_v.as_ptr().add(i)));
                let falloff = div(one, add(one, mul(mul(splat(0.012), t), t)));
                let k = mul(vk, falloff);
                let c = |x: &[f32; FACE_CHUNK]| {
                    cvtt(min(max(mul(load(x.as_ptr().add(i)), k), zero), top))
                };
                let px = or_i(or_i(c(&ch[0]), shl_i(c(&ch[1]), 8)), shl_i(c(&ch[2]), 16));
                store(rgb.as_mut_ptr().add(i), px);
                store_f(depth.as_mut_ptr().add(i), t);
                i += N;
            }
            i
        }

        /// One-colour face pixels (rows at image heights `v`, height `z = eye + v·t_in`):
        /// `colour` lit as [`lit_face`].
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        pub unsafe fn plain_face(
            out: &mut [u32],
            v: &[f32],
            (eye, t_in, k0): (f32, f32, f32),
            (wall, ceil): (bool, f32),
            colour: [f32; 3],
            from: usize,
        ) -> usize {
            let n = out.len().min(v.len());
            let (veye, vt, vk0) = (splat(eye), splat(t_in), splat(k0));
            let ch = colour.map(|c| splat(c));
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let z = add(veye, mul(load(v.as_ptr().add(i)), vt));
                store(out.as_mut_ptr().add(i), lit_face(z, vk0, (wall, ceil), ch));
                i += N;
            }
            i
        }

        /// Panel-face pixels (rows at image heights `v`, height `z = eye + v·t_in`): the
        /// colour `FaceColumn::panels`' rule picks from `palette` (seam, handle or base),
        /// each channel `(c·(k0·ao(z))) as u8` as the `face` kernel shades.
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        #[allow(clippy::too_many_arguments)]
        pub unsafe fn panels(
            out: &mut [u32],
            v: &[f32],
            (eye, t_in, k0): (f32, f32, f32),
            (wall, ceil): (bool, f32),
            (flags, heights): ([bool; 2], [f32; 3]),
            palette: &[[f32; 3]; 3],
            from: usize,
        ) -> usize {
            let n = out.len().min(v.len());
            let (veye, vt, vk0) = (splat(eye), splat(t_in), splat(k0));
            let (vmid, vmin, vmax) = (splat(heights[0]), splat(heights[1]), splat(heights[2]));
            let seam_u = splat_mask(flags[0]);
            let handle_u = splat_mask(flags[1]);
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let z = add(veye, mul(load(v.as_ptr().add(i)), vt));
                let seam_rows = or_f(
                    seam_u,
                    or_f(lt(sub(z, vmin), splat(0.04)), lt(sub(vmax, z), splat(0.03))),
                );
                let handle = and_f(handle_u, lt(abs(sub(z, vmid)), splat(0.06)));
                let pick = |c: usize| {
                    let (base, seam, knob) = (palette[0][c], palette[1][c], palette[2][c]);
                    select(seam_rows, splat(seam), select(handle, splat(knob), splat(base)))
                };
                let px = lit_face(z, vk0, (wall, ceil), [pick(0), pick(1), pick(2)]);
                store(out.as_mut_ptr().add(i), px);
                i += N;
            }
            i
        }

        /// Bookshelf-face pixels (rows at image heights `v`, height `z = eye + v·t_in`):
        /// the colour `FaceColumn::books`' rule picks from `palette` (board, gap or the
        /// spine of the row's shelf, `shelf(row)` giving a shelf's top and spine entry),
        /// lit as [`lit_face`]. Stops early (for the scalar loop) at a vector whose rows
        /// span more than three shelves.
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        #[allow(clippy::too_many_arguments)]
        pub unsafe fn books(
            out: &mut [u32],
            v: &[f32],
            (eye, t_in, k0): (f32, f32, f32),
            (wall, ceil): (bool, f32),
            (board_u, [inv, v_min, v_max]): (bool, [f32; 3]),
            palette: &[[f32; 3]; 8],
            shelf: &mut impl FnMut(i32) -> (f32, usize),
            from: usize,
        ) -> usize {
            let n = out.len().min(v.len());
            let (veye, vt, vk0) = (splat(eye), splat(t_in), splat(k0));
            let (vinv, vmin, vtop) = (splat(inv), splat(v_min), splat(v_max - 0.04));
            let board_u = splat_mask(board_u);
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let z = add(veye, mul(load(v.as_ptr().add(i)), vt));
                let x = mul(sub(z, vmin), vinv);
                // floor(x): the truncation, one less where it rounded up.
                let tr = cvtt(x);
                let row = add_i(tr, mask_bits(lt(x, cvt_f(tr))));
                let fv = sub(x, cvt_f(row));
                let board = or_f(board_u, or_f(lt(fv, splat(0.08)), lt(vtop, z)));
                // The shelves of this vector's rows: the first lane's and up to two below.
                let r0 = first_i(row);
                let (is0, is1) = (eq_i(row, splat_i(r0)), eq_i(row, splat_i(r0.wrapping_sub(1))));
                if !all(or_f(or_f(is0, is1), eq_i(row, splat_i(r0.wrapping_sub(2))))) {
                    return i;
                }
                let s = [shelf(r0), shelf(r0.wrapping_sub(1)), shelf(r0.wrapping_sub(2))];
                let by_shelf = |x: [f32; 3]| select(is0, splat(x[0]), select(is1, splat(x[1]), splat(x[2])));
                let gap = lt(by_shelf([s[0].0, s[1].0, s[2].0]), fv);
                let pick = |c: usize| {
                    let spine = by_shelf([palette[s[0].1][c], palette[s[1].1][c], palette[s[2].1][c]]);
                    select(board, splat(palette[6][c]), select(gap, splat(palette[7][c]), spine))
                };
                let px = lit_face(z, vk0, (wall, ceil), [pick(0), pick(1), pick(2)]);
                store(out.as_mut_ptr().add(i), px);
                i += N;
            }
            i
        }

        /// Window or screen face pixels (rows at image heights `v`, height
        /// `z = eye + v·t_in`) of one vertical line, as `Shader::texel` colours them: the
        /// frame colour `rim` where `rim_u` (the line lies on the frame) or `z` is within
        /// `margin` of `v_min`/`v_max`; inside, with `t = (z − v_min)/span`, a window's
        /// `base·(0.85 + 0.25·t)`, or a screen's `(accent + (base − accent)·t)·glare` with
        /// glare 1.35 where `|across + t·0.6 − 0.55| < 0.06`. Lit as [`lit_face`].
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        #[allow(clippy::too_many_arguments)]
        pub unsafe fn glass(
            out: &mut [u32],
            v: &[f32],
            (eye, t_in, k0): (f32, f32, f32),
            (wall, ceil): (bool, f32),
            (screen, rim_u, across): (bool, bool, f32),
            [margin, v_min, v_max, span]: [f32; 4],
            [base, accent, rim]: [[f32; 3]; 3],
            from: usize,
        ) -> usize {
            let n = out.len().min(v.len());
            let (veye, vt, vk0) = (splat(eye), splat(t_in), splat(k0));
            let (lo, hi) = (splat(v_min + margin), splat(v_max - margin));
            let (vmin, vspan) = (splat(v_min), splat(span));
            let rim_u = splat_mask(rim_u);
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let z = add(veye, mul(load(v.as_ptr().add(i)), vt));
                let on_rim = or_f(rim_u, or_f(lt(z, lo), lt(hi, z)));
                let t = div(sub(z, vmin), vspan);
                let lit = if screen {
                    let g = abs(sub(add(splat(across), mul(t, splat(0.6))), splat(0.55)));
                    let glare = select(lt(g, splat(0.06)), splat(1.35), splat(1.0));
                    [0, 1, 2].map(|c| {
                        let (b, a) = (splat(base[c]), splat(accent[c]));
                        mul(add(a, mul(sub(b, a), t)), glare)
                    })
                } else {
                    let k = add(splat(0.85), mul(splat(0.25), t));
                    [0, 1, 2].map(|c| mul(splat(base[c]), k))
                };
                let ch = [0, 1, 2].map(|c| select(on_rim, splat(rim[c]), lit[c]));
                store(out.as_mut_ptr().add(i), lit_face(z, vk0, (wall, ceil), ch));
                i += N;
            }
            i
        }

        /// What hits `from..b.n` of a block cover (see [`HitBatch`]), eight (or four) hits a
        /// vector, with [`HitBatch::scalar`]'s float operations. Row roundings are exact
        /// while a row lies within ±2^30: a vector with a used row beyond that (or NaN)
        /// stops the kernel there, for the scalar code.
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        pub unsafe fn hit_rows(b: &mut HitBatch, cam: RowCamera, from: usize) -> usize {
            let n = b.n.min(HIT_CAP);
            let (eye, tan_v, half_h) = (splat(cam.eye), splat(cam.tan_v), splat(cam.half_h));
            let (zero_i, h, last) = (splat_i(0), splat_i(cam.h), splat_i(cam.h - 1));
            let (one, zero, lim) = (splat(1.0), splat(0.0), splat(1_073_741_824.0));
            let row = |v: F| sub(mul(sub(one, div(v, tan_v)), half_h), splat(0.5));
            // ceil and floor of rows within ±2^30: the truncation, one up (down) where it
            // lies below (above) the value.
            let ceil = |x: F, lo: I, hi: I| {
                let i = cvtt(x);
                min_i(max_i(sub_i(i, mask_bits(lt(cvt_f(i), x))), lo), hi)
            };
            let floor = |x: F, lo: I, hi: I| {
                let i = cvtt(x);
                min_i(max_i(add_i(i, mask_bits(lt(x, cvt_f(i)))), lo), hi)
            };
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its hits are recomputed to
                // the same values.
                i = i.min(n - N);
                let ld = |a: &[f32; HIT_CAP]| load(a.as_ptr().add(i));
                let (t_in, t_out, z0, z1) = (ld(&b.t_in), ld(&b.t_out), ld(&b.z0), ld(&b.z1));
                let inside = le(t_in, splat(1e-4));
                let dot = add(mul(ld(&b.nx), splat(LIGHT[0])), mul(ld(&b.ny), splat(LIGHT[1])));
                let light = add(splat(0.72), mul(splat(0.28), dot));
                let falloff = div(one, add(one, mul(mul(splat(0.012), t_in), t_in)));
                let inv_t = div(one, t_in);
                // Rows not used (the face from inside, the top of a prism spanning the eye)
                // are set to 0 so that they pass the range check.
                let below = lt(z1, eye);
                let above = lt(eye, z0);
                let flat = or_f(below, above);
                let fa = select(inside, zero, row(mul(sub(z1, eye), inv_t)));
                let fb = select(inside, zero, row(mul(sub(z0, eye), inv_t)));
                let num = sub(select(below, z1, z0), eye);
                let r_out = select(flat, row(div(num, t_out)), zero);
                let r_in = select(flat, select(inside, zero, row(div(num, t_in))), zero);
                let small = |x: F| lt(abs(x), lim);
                let ok = and_f(and_f(small(fa), small(fb)), and_f(small(r_out), small(r_in)));
                if !all(ok) {
                    return i;
                }
                store_f(b.k0.as_mut_ptr().add(i), mul(light, falloff));
                let st = |a: &mut [i32; HIT_CAP], x: I| store(a.as_mut_ptr().add(i) as *mut u32, x);
                st(&mut b.face_ra, ceil(fa, zero_i, h));
                st(&mut b.face_rb, add_i(floor(fb, splat_i(-1), last), splat_i(1)));
                let (c_out, f_out) = (ceil(r_out, zero_i, h), floor(r_out, splat_i(-1), last));
                let (c_in, f_in) = (ceil(r_in, zero_i, h), floor(r_in, splat_i(-1), last));
                let ra_above = select_i(inside, zero_i, c_in);
                let rb_below = select_i(inside, last, f_in);
                let ra = select_i(below, c_out, select_i(above, ra_above, zero_i));
                let rb = select_i(below, rb_below, select_i(above, f_out, splat_i(-1)));
                st(&mut b.top_ra, ra);
                st(&mut b.top_rb, rb);
                let z_face = select(below, z1, select(above, z0, zero));
                let k_face = select(below, splat(0.97), select(above, splat(0.5), zero));
                store_f(b.z_face.as_mut_ptr().add(i), z_face);
                store_f(b.k_face.as_mut_ptr().add(i), k_face);
                i += N;
            }
            i
        }

        /// Sets the `n` words at `dst` to `word` (depths or semantic pixels of a span).
        ///
        /// # Safety
        /// As [`wall`]; `dst` must be writable for `n` words (no alignment needed).
        $(#[$attr])*
        pub unsafe fn fill_words(dst: *mut u32, n: usize, word: u32, from: usize) -> usize {
            let v = splat_i(word as i32);
            let mut i = from;
            while i < n && n >= N {
                i = i.min(n - N);
                store(dst.add(i), v);
                i += N;
            }
            i
        }

        /// Copies `n` words from `src` to `dst` (which do not overlap), bits unchanged.
        ///
        /// # Safety
        /// As [`wall`]; `src` readable and `dst` writable for `n` words.
        $(#[$attr])*
        pub unsafe fn copy_words(dst: *mut u32, src: *const u32, n: usize, from: usize) -> usize {
            let mut i = from;
            while i < n && n >= N {
                i = i.min(n - N);
                store(dst.add(i), load_i(src.add(i)));
                i += N;
            }
            i
        }

        /// Plain-ceiling pixels: `packed` shaded by `(k·ao)·256` with
        /// `ao = min(0.72 + (t_term − t)·0.9, 1)` (darker toward the wall ahead).
        ///
        /// # Safety
        /// As [`wall`].
        $(#[$attr])*
        pub unsafe fn ceiling(
            out: &mut [u32],
            t: &[f32],
            k: &[f32],
            t_term: f32,
            packed: u32,
            from: usize,
        ) -> usize {
            let n = out.len().min(t.len()).min(k.len());
            let (vtt, one, zero) = (splat(t_term), splat(1.0), splat(0.0));
            let colour = splat_i(packed as i32);
            let mut i = from;
            while i < n && n >= N {
                // The last vector may overlap the one before it: its pixels are recomputed
                // to the same values, so spans take no partial vector and no scalar tail.
                i = i.min(n - N);
                let vt = load(t.as_ptr().add(i));
                let ao = min(add(splat(0.72), mul(sub(vtt, vt), splat(0.9))), one);
                let kf = cvtt(max(mul(mul(load(k.as_ptr().add(i)), ao), splat(256.0)), zero));
                store(out.as_mut_ptr().add(i), shade(colour, kf));
                i += N;
            }
            i
        }
    };
}

/// Four lanes (SSE2).
#[cfg(target_arch = "x86_64")]
pub(super) mod sse2 {
    use super::super::hit_rows::{HitBatch, RowCamera, HIT_CAP, LIGHT};
    use super::{SemanticPixel, TileLookup, FACE_CHUNK, OFF};
    use glam::Vec2;
    use std::arch::x86_64::*;

    type F = __m128;
    type I = __m128i;
    const N: usize = 4;

    #[inline(always)]
    unsafe fn splat(x: f32) -> F {
        _mm_set1_ps(x)
    }
    #[inline(always)]
    unsafe fn splat_i(x: i32) -> I {
        _mm_set1_epi32(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> F {
        _mm_loadu_ps(p)
    }
    #[inline(always)]
    unsafe fn store(p: *mut u32, x: I) {
        _mm_storeu_si128(p as *mut I, x)
    }
    #[inline(always)]
    unsafe fn load_i(p: *const u32) -> I {
        _mm_loadu_si128(p as *const I)
    }
    #[inline(always)]
    unsafe fn add(a: F, b: F) -> F {
        _mm_add_ps(a, b)
    }
    #[inline(always)]
    unsafe fn sub(a: F, b: F) -> F {
        _mm_sub_ps(a, b)
    }
    #[inline(always)]
    unsafe fn mul(a: F, b: F) -> F {
        _mm_mul_ps(a, b)
    }
    #[inline(always)]
    unsafe fn div(a: F, b: F) -> F {
        _mm_div_ps(a, b)
    }
    #[inline(always)]
    unsafe fn store_f(p: *mut f32, x: F) {
        _mm_storeu_ps(p, x)
    }
    #[inline(always)]
    unsafe fn min(a: F, b: F) -> F {
        _mm_min_ps(a, b)
    }
    #[inline(always)]
    unsafe fn max(a: F, b: F) -> F {
        _mm_max_ps(a, b)
    }
    #[inline(always)]
    unsafe fn cvtt(a: F) -> I {
        _mm_cvttps_epi32(a)
    }
    #[inline(always)]
    unsafe fn sub_i(a: I, b: I) -> I {
        _mm_sub_epi32(a, b)
    }
    #[inline(always)]
    unsafe fn and_i(a: I, b: I) -> I {
        _mm_and_si128(a, b)
    }
    #[inline(always)]
    unsafe fn or_i(a: I, b: I) -> I {
        _mm_or_si128(a, b)
    }
    #[inline(always)]
    unsafe fn shl_i(a: I, count: u32) -> I {
        _mm_sll_epi32(a, _mm_cvtsi32_si128(count as i32))
    }
    /// `texels[idx]` per lane (indices must be in bounds).
    #[inline(always)]
    unsafe fn gather(texels: &[u32], idx: I) -> I {
        let mut j = [0u32; N];
        _mm_storeu_si128(j.as_mut_ptr() as *mut I, idx);
        let t = |k: usize| *texels.get_unchecked(j[k] as usize) as i32;
        _mm_setr_epi32(t(0), t(1), t(2), t(3))
    }
    /// `texels[idx]` per lane for indices that do not grow across the lanes (SSE2 has no
    /// lane permute, so: [`gather`]).
    #[inline(always)]
    unsafe fn gather_down(texels: &[u32], idx: I) -> I {
        gather(texels, idx)
    }
    /// All-ones lanes where `a < b` (false for NaN, as `<`).
    #[inline(always)]
    unsafe fn lt(a: F, b: F) -> F {
        _mm_cmplt_ps(a, b)
    }
    /// All-ones lanes where `a <= b` (false for NaN, as `<=`).
    #[inline(always)]
    unsafe fn le(a: F, b: F) -> F {
        _mm_cmple_ps(a, b)
    }
    /// `if m { a } else { b }` per integer lane.
    #[inline(always)]
    unsafe fn select_i(m: F, a: I, b: I) -> I {
        let m = _mm_castps_si128(m);
        _mm_or_si128(_mm_and_si128(m, a), _mm_andnot_si128(m, b))
    }
    /// Lane-wise larger of two integers (SSE2 has no `pmaxsd`).
    #[inline(always)]
    unsafe fn max_i(a: I, b: I) -> I {
        select_i(_mm_castsi128_ps(_mm_cmpgt_epi32(a, b)), a, b)
    }
    /// Lane-wise smaller of two integers.
    #[inline(always)]
    unsafe fn min_i(a: I, b: I) -> I {
        select_i(_mm_castsi128_ps(_mm_cmplt_epi32(a, b)), a, b)
    }
    #[inline(always)]
    unsafe fn or_f(a: F, b: F) -> F {
        _mm_or_ps(a, b)
    }
    #[inline(always)]
    unsafe fn and_f(a: F, b: F) -> F {
        _mm_and_ps(a, b)
    }
    /// `if m { a } else { b }` per lane (`m` all ones or all zeros).
    #[inline(always)]
    unsafe fn select(m: F, a: F, b: F) -> F {
        _mm_or_ps(_mm_and_ps(m, a), _mm_andnot_ps(m, b))
    }
    /// |a| (sign bit cleared, as `f32::abs`).
    #[inline(always)]
    unsafe fn abs(a: F) -> F {
        _mm_and_ps(a, _mm_castsi128_ps(_mm_set1_epi32(0x7FFF_FFFF)))
    }
    /// All lanes set if `b`.
    #[inline(always)]
    unsafe fn splat_mask(b: bool) -> F {
        _mm_castsi128_ps(_mm_set1_epi32(-(b as i32)))
    }
    /// Whether every lane of the mask is set.
    #[inline(always)]
    unsafe fn all(m: F) -> bool {
        _mm_movemask_ps(m) == 0xF
    }
    /// A mask as integer lanes (-1 where set).
    #[inline(always)]
    unsafe fn mask_bits(m: F) -> I {
        _mm_castps_si128(m)
    }
    /// All-ones lanes where `a == b`.
    #[inline(always)]
    unsafe fn eq_i(a: I, b: I) -> F {
        _mm_castsi128_ps(_mm_cmpeq_epi32(a, b))
    }
    #[inline(always)]
    unsafe fn add_i(a: I, b: I) -> I {
        _mm_add_epi32(a, b)
    }
    /// Integer lanes as floats (exact for |x| < 2^24).
    #[inline(always)]
    unsafe fn cvt_f(a: I) -> F {
        _mm_cvtepi32_ps(a)
    }
    /// The first lane.
    #[inline(always)]
    unsafe fn first_i(a: I) -> i32 {
        _mm_cvtsi128_si32(a)
    }
    /// Each channel of each packed texel times its lane's `kf` (≤ 256), shifted right by 8:
    /// channel·kf fits 16 bits, so 16-bit lane multiplies give `shade_packed`'s bytes.
    #[inline(always)]
    unsafe fn shade(texel: I, kf: I) -> I {
        let zero = _mm_setzero_si128();
        let k16 = _mm_or_si128(kf, _mm_slli_epi32(kf, 16));
        let lo = _mm_mullo_epi16(_mm_unpacklo_epi8(texel, zero), _mm_unpacklo_epi32(k16, k16));
        let hi = _mm_mullo_epi16(_mm_unpackhi_epi8(texel, zero), _mm_unpackhi_epi32(k16, k16));
        let px = _mm_packus_epi16(_mm_srli_epi16(lo, 8), _mm_srli_epi16(hi, 8));
        _mm_and_si128(px, _mm_set1_epi32(0x00FF_FFFF))
    }

    span_kernels!(#[inline(always)]);
}

/// Eight lanes (AVX2; 128-bit halves unpack and pack in place, so pixel order is kept).
#[cfg(target_arch = "x86_64")]
pub(super) mod avx2 {
    use super::super::hit_rows::{HitBatch, RowCamera, HIT_CAP, LIGHT};
    use super::{SemanticPixel, TileLookup, FACE_CHUNK, OFF};
    use glam::Vec2;
    use std::arch::x86_64::*;

    type F = __m256;
    type I = __m256i;
    const N: usize = 8;

    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn splat(x: f32) -> F {
        _mm256_set1_ps(x)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn splat_i(x: i32) -> I {
        _mm256_set1_epi32(x)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load(p: *const f32) -> F {
        _mm256_loadu_ps(p)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn store(p: *mut u32, x: I) {
        _mm256_storeu_si256(p as *mut I, x)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load_i(p: *const u32) -> I {
        _mm256_loadu_si256(p as *const I)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn add(a: F, b: F) -> F {
        _mm256_add_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn sub(a: F, b: F) -> F {
        _mm256_sub_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn mul(a: F, b: F) -> F {
        _mm256_mul_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn div(a: F, b: F) -> F {
        _mm256_div_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn store_f(p: *mut f32, x: F) {
        _mm256_storeu_ps(p, x)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn min(a: F, b: F) -> F {
        _mm256_min_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn max(a: F, b: F) -> F {
        _mm256_max_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn cvtt(a: F) -> I {
        _mm256_cvttps_epi32(a)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn sub_i(a: I, b: I) -> I {
        _mm256_sub_epi32(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn and_i(a: I, b: I) -> I {
        _mm256_and_si256(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn or_i(a: I, b: I) -> I {
        _mm256_or_si256(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn shl_i(a: I, count: u32) -> I {
        _mm256_sll_epi32(a, _mm_cvtsi32_si128(count as i32))
    }
    /// `texels[idx]` per lane (indices must be in bounds), by eight scalar loads: on the
    /// CPUs measured (AMD Zen) they beat `vpgatherdd`, which serialises the span loop.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn gather(texels: &[u32], idx: I) -> I {
        let mut j = [0u32; N];
        _mm256_storeu_si256(j.as_mut_ptr() as *mut I, idx);
        let t = |k: usize| *texels.get_unchecked(j[k] as usize) as i32;
        _mm256_setr_epi32(t(0), t(1), t(2), t(3), t(4), t(5), t(6), t(7))
    }
    /// `texels[idx]` per lane for indices that do not grow across the lanes (a room-wall
    /// column read down the rows). Where the eight indices lie within 8 or 16 texels of
    /// the last (smallest) one, those texels are loaded as one or two vectors and picked
    /// by lane permutes, which is fewer instructions than eight scalar loads; wider
    /// spreads (far walls) take [`gather`]. The same texels either way.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn gather_down(texels: &[u32], idx: I) -> I {
        let len = texels.len();
        let first = _mm256_cvtsi256_si32(idx);
        let last = _mm256_extract_epi32::<7>(idx);
        // Unsigned, so indices growing across the lanes (never asked for) take `gather`.
        let spread = first.wrapping_sub(last) as u32;
        if spread < 16 && len >= 16 {
            // The window starts at the smallest index, moved down to stay inside `texels`
            // (then every index is still within 16 of its start: all are < len).
            let base = (last as usize).min(len - 16);
            let d = _mm256_sub_epi32(idx, _mm256_set1_epi32(base as i32));
            let p = texels.as_ptr().add(base);
            let lo = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(p as *const I), d);
            if (first as usize) < base + 8 {
                // All within the first eight texels of the window.
                return lo;
            }
            let hi = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(p.add(8) as *const I), d);
            let upper = _mm256_cmpgt_epi32(d, _mm256_set1_epi32(7));
            return _mm256_blendv_epi8(lo, hi, upper);
        }
        gather(texels, idx)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn lt(a: F, b: F) -> F {
        _mm256_cmp_ps::<_CMP_LT_OQ>(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn le(a: F, b: F) -> F {
        _mm256_cmp_ps::<_CMP_LE_OQ>(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn select_i(m: F, a: I, b: I) -> I {
        _mm256_castps_si256(_mm256_blendv_ps(
            _mm256_castsi256_ps(b),
            _mm256_castsi256_ps(a),
            m,
        ))
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn max_i(a: I, b: I) -> I {
        _mm256_max_epi32(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn min_i(a: I, b: I) -> I {
        _mm256_min_epi32(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn or_f(a: F, b: F) -> F {
        _mm256_or_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn and_f(a: F, b: F) -> F {
        _mm256_and_ps(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn select(m: F, a: F, b: F) -> F {
        _mm256_blendv_ps(b, a, m)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn abs(a: F) -> F {
        _mm256_and_ps(a, _mm256_castsi256_ps(_mm256_set1_epi32(0x7FFF_FFFF)))
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn splat_mask(b: bool) -> F {
        _mm256_castsi256_ps(_mm256_set1_epi32(-(b as i32)))
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn all(m: F) -> bool {
        _mm256_movemask_ps(m) == 0xFF
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn mask_bits(m: F) -> I {
        _mm256_castps_si256(m)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn eq_i(a: I, b: I) -> F {
        _mm256_castsi256_ps(_mm256_cmpeq_epi32(a, b))
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn add_i(a: I, b: I) -> I {
        _mm256_add_epi32(a, b)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn cvt_f(a: I) -> F {
        _mm256_cvtepi32_ps(a)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn first_i(a: I) -> i32 {
        _mm256_cvtsi256_si32(a)
    }
    /// As `sse2::shade`, per 128-bit half.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn shade(texel: I, kf: I) -> I {
        let zero = _mm256_setzero_si256();
        let k16 = _mm256_or_si256(kf, _mm256_slli_epi32(kf, 16));
        let lo = _mm256_mullo_epi16(
            _mm256_unpacklo_epi8(texel, zero),
            _mm256_unpacklo_epi32(k16, k16),
        );
        let hi = _mm256_mullo_epi16(
            _mm256_unpackhi_epi8(texel, zero),
            _mm256_unpackhi_epi32(k16, k16),
        );
        let px = _mm256_packus_epi16(_mm256_srli_epi16(lo, 8), _mm256_srli_epi16(hi, 8));
        _mm256_and_si256(px, _mm256_set1_epi32(0x00FF_FFFF))
    }

    span_kernels!(#[target_feature(enable = "avx2")] #[inline]);
}

/// Runs `$kernel` from `lanes::avx2` (when `$avx2`) then `lanes::sse2` over a span from
/// pixel 0 and evaluates to the first pixel left for the scalar loop (0 off x86-64).
macro_rules! run_lanes {
    ($avx2:expr, $kernel:ident($($arg:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86-64; AVX2 is only asked for by the AVX2 build of the
        // frame loop; the caller upholds the kernel's argument contract.
        let done = unsafe {
            let from = if $avx2 {
                super::lanes::avx2::$kernel($($arg,)* 0)
            } else {
                0
            };
            super::lanes::sse2::$kernel($($arg,)* from)
        };
        #[cfg(not(target_arch = "x86_64"))]
        let done = 0usize;
        done
    }};
}
pub(super) use run_lanes;
