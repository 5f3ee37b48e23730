//! The inner loop of equation (9) over a pixel window, branch-light and written on fixed-width
//! lane arrays so that the compiler vectorises it; compiled once for the portable baseline and
//! once per SIMD extension (`#[target_feature]`), chosen at run time. Whatever the lane count,
//! every variant executes the same IEEE operations in the same order: no fused multiply-add,
//! and one accumulator per column of a tile ([`ROW_ALIGN`] columns, tiles start on multiples of
//! it), into which each pixel goes in scan order, reduced over the columns in one fixed order. So
//! all variants give the same bits on every CPU — and a window gives bit-for-bit the result of
//! the whole image (see `tests/windowing.rs`).

use crate::ROW_ALIGN;
use crate::image::TILE_ROWS;

/// The control point in one camera's frame, and the search radius.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Query {
    pub xc: f32,
    pub yc: f32,
    pub dc: f32,
    /// `(ρ + radius)²`: pixels nearer than this are in the danger zone.
    pub reach2: f32,
}

/// Per-column and per-row ray slopes of a camera: `kx = (u − cx)/fx`, `ky = (v − cy)/fy` at
/// the pixel centre (`*_c`) and at its edges (`*_lo`, `*_hi`: `u ∓ ½`, for the frustum
/// correction). Column tables have the image stride (padding columns are never read as
/// obstacles: their depth is +∞).
#[derive(Debug, Clone)]
pub(crate) struct Tables {
    pub kx_c: Vec<f32>,
    pub kx_lo: Vec<f32>,
    pub kx_hi: Vec<f32>,
    pub ky_c: Vec<f32>,
    pub ky_lo: Vec<f32>,
    pub ky_hi: Vec<f32>,
}

/// Pixel window: rows `v0..=v1`, columns `u0..u1` with both column bounds multiples of the
/// widest lane count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Window {
    pub u0: usize,
    pub u1: usize,
    pub v0: usize,
    pub v1: usize,
}

/// What a scan found: the nearest pixel (`min_d2 = D²`, its index in the buffer), the number
/// `h` of pixels in the danger zone and the sum of their unit vectors (10) (camera frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Scan {
    pub min_d2: f32,
    pub min_idx: u32,
    pub count: u32,
    pub sum: [f32; 3],
}

/// Offset `a = o − c` (camera frame) of equation (9) from the control point to the obstacle
/// stand-in of one pixel: its reading if behind the point, else (grey region) the point of its
/// ray at the control point's depth; with `FRUSTUM`, the nearest point of the pixel's footprint
/// (the square `[u ± ½] × [v ± ½]`) at that depth.
#[inline(always)]
pub(crate) fn offset<const FRUSTUM: bool>(
    d: f32,
    kx: (f32, f32, f32),
    ky: (f32, f32, f32),
    q: &Query,
) -> (f32, f32, f32) {
    let de = if d > q.dc { d } else { q.dc };
    let clamp =
        |lo: f32, hi: f32| (if lo > 0.0 { lo } else { 0.0 }) + (if hi < 0.0 { hi } else { 0.0 });
    let (ax, ay) = if FRUSTUM {
        (clamp(kx.1 * de - q.xc, kx.2 * de - q.xc), clamp(ky.1 * de - q.yc, ky.2 * de - q.yc))
    } else {
        (kx.0 * de - q.xc, ky.0 * de - q.yc)
    };
    (ax, ay, de - q.dc)
}

/// Accumulators of a scan, one per column of a tile (the column's index modulo
/// [`ROW_ALIGN`]), whatever the lane count: a pixel's partial sums land in the same accumulator
/// in the same order for 8 lanes as for 16, so the float sums (11) round alike.
struct Acc {
    min_d2: [f32; ROW_ALIGN],
    min_idx: [u32; ROW_ALIGN],
    count: [u32; ROW_ALIGN],
    sum: [[f32; ROW_ALIGN]; 3],
}

/// One chunk of `L` pixels starting at buffer index `base`, in tile columns `col..col + L`:
/// (9)–(12), (14) per lane, the square root and division only when a lane is in the danger zone.
#[inline(always)]
fn chunk<const L: usize, const FRUSTUM: bool>(
    d: &[f32],
    k: (&[f32], &[f32], &[f32]),
    ky: (f32, f32, f32),
    base: u32,
    col: usize,
    q: &Query,
    acc: &mut Acc,
) {
    let (mut ax, mut ay, mut az, mut d2) = ([0f32; L], [0f32; L], [0f32; L], [0f32; L]);
    let mut any = false;
    for l in 0..L {
        let (x, y, z) = offset::<FRUSTUM>(d[l], (k.0[l], k.1[l], k.2[l]), ky, q);
        (ax[l], ay[l], az[l]) = (x, y, z);
        d2[l] = x * x + y * y + z * z;
        any |= d2[l] < q.reach2;
    }
    if !any {
        return;
    }
    for l in 0..L {
        let c = col + l;
        let inside = d2[l] < q.reach2;
        acc.count[c] += inside as u32;
        let better = d2[l] < acc.min_d2[c];
        acc.min_d2[c] = if better { d2[l] } else { acc.min_d2[c] };
        acc.min_idx[c] = if better { base + l as u32 } else { acc.min_idx[c] };
        // (10): u = a / D, summed for (11); D = 0 has no direction and adds nothing.
        let inv = 1.0 / d2[l].sqrt();
        let add = inside & (d2[l] > 0.0);
        acc.sum[0][c] += if add { ax[l] * inv } else { 0.0 };
        acc.sum[1][c] += if add { ay[l] * inv } else { 0.0 };
        acc.sum[2][c] += if add { az[l] * inv } else { 0.0 };
    }
}

/// Equations (9)–(12), (14) over `win` of a depth buffer with row stride `stride`, `L` lanes.
/// With `tiles` (the image's per-tile depth lower bounds), tiles whose every reading is more
/// than the search radius behind the point (`a_z > r`, so `D > r`) are skipped; they hold no
/// danger-zone pixel, so the result is the same bits as without.
#[inline(always)]
pub(crate) fn scan<const L: usize, const FRUSTUM: bool>(
    depth: &[f32],
    stride: usize,
    t: &Tables,
    win: Window,
    q: &Query,
    tiles: Option<&[f32]>,
) -> Scan {
    const { assert!(ROW_ALIGN.is_multiple_of(L), "a tile row is a whole number of chunks") };
    let mut acc = Acc {
        min_d2: [q.reach2; ROW_ALIGN],
        min_idx: [u32::MAX; ROW_ALIGN],
        count: [0; ROW_ALIGN],
        sum: [[0.0; ROW_ALIGN]; 3],
    };
    // `a_z ≥ skip` ⇒ `a_z² > reach2` with margin for rounding.
    let skip = q.reach2.sqrt() * 1.001 + 1e-6;
    let tiles_x = stride / ROW_ALIGN;
    // Tile by tile (each tile's bound is tested once), the rows of a tile, then its lanes.
    for tv in win.v0 / TILE_ROWS..=win.v1 / TILE_ROWS {
        let rows = (tv * TILE_ROWS).max(win.v0)..=(tv * TILE_ROWS + TILE_ROWS - 1).min(win.v1);
        let tile_row = tiles.map(|m| &m[tv * tiles_x..][..tiles_x]);
        let mut u0 = win.u0;
        while u0 < win.u1 {
            let tile = u0;
            u0 += ROW_ALIGN;
            if tile_row.is_some_and(|m| m[tile / ROW_ALIGN] - q.dc > skip) {
                continue;
            }
            for v in rows.clone() {
                let ky = (t.ky_c[v], t.ky_lo[v], t.ky_hi[v]);
                let row = &depth[v * stride + tile..][..ROW_ALIGN];
                let base = v * stride + tile;
                for (c, px) in row.chunks_exact(L).enumerate() {
                    let r = tile + c * L..tile + (c + 1) * L;
                    let k = (&t.kx_c[r.clone()], &t.kx_lo[r.clone()], &t.kx_hi[r]);
                    chunk::<L, FRUSTUM>(px, k, ky, (base + c * L) as u32, c * L, q, &mut acc);
                }
            }
        }
    }
    let Acc { min_d2, min_idx, count, sum: [sx, sy, sz] } = acc;
    let mut out = Scan { min_d2: q.reach2, min_idx: u32::MAX, count: 0, sum: [0.0; 3] };
    for c in 0..ROW_ALIGN {
        if min_d2[c] < out.min_d2 || (min_d2[c] == out.min_d2 && min_idx[c] < out.min_idx) {
            out.min_d2 = min_d2[c];
            out.min_idx = min_idx[c];
        }
        out.count += count[c];
        out.sum[0] += sx[c];
        out.sum[1] += sy[c];
        out.sum[2] += sz[c];
    }
    out
}

/// Which compiled variant of the inner loop runs. [`Kernel::detect`] picks the widest the CPU
/// has; all variants give the same bits (the portable ones run anywhere), so a result does not
/// depend on the CPU it was computed on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Portable code, 8 lanes.
    Portable8,
    /// x86-64 AVX2 + FMA, 8 lanes.
    Avx2,
    /// Portable code, 16 lanes.
    Portable16,
    /// x86-64 AVX-512F, 16 lanes.
    Avx512,
}

impl Kernel {
    /// The fastest variant this CPU runs.
    pub fn detect() -> Kernel {
        [Kernel::Avx512, Kernel::Avx2]
            .into_iter()
            .find(|k| k.is_supported())
            .unwrap_or(Kernel::Portable8)
    }

    /// Whether this CPU runs the variant.
    pub fn is_supported(self) -> bool {
        match self {
            Kernel::Portable8 | Kernel::Portable16 => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Avx2 | Kernel::Avx512 => false,
        }
    }

    /// Runs the variant. The caller checked [`Kernel::is_supported`] (the engine does when it
    /// is built); an unsupported SIMD variant falls back to the portable one of equal lanes.
    pub(crate) fn scan<const FRUSTUM: bool>(
        self,
        depth: &[f32],
        stride: usize,
        t: &Tables,
        win: Window,
        q: &Query,
        tiles: Option<&[f32]>,
    ) -> Scan {
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 if self.is_supported() => {
                // SAFETY: the CPU has AVX2 and FMA (checked just above).
                unsafe { scan_avx2::<FRUSTUM>(depth, stride, t, win, q, tiles) }
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 if self.is_supported() => {
                // SAFETY: the CPU has AVX-512F (checked just above).
                unsafe { scan_avx512::<FRUSTUM>(depth, stride, t, win, q, tiles) }
            }
            Kernel::Portable8 | Kernel::Avx2 => scan::<8, FRUSTUM>(depth, stride, t, win, q, tiles),
            Kernel::Portable16 | Kernel::Avx512 => {
                scan::<16, FRUSTUM>(depth, stride, t, win, q, tiles)
            }
        }
    }

    /// Lanes of the variant.
    pub fn lanes(self) -> usize {
        match self {
            Kernel::Portable8 | Kernel::Avx2 => 8,
            Kernel::Portable16 | Kernel::Avx512 => 16,
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn scan_avx2<const FRUSTUM: bool>(
    d: &[f32],
    s: usize,
    t: &Tables,
    w: Window,
    q: &Query,
    m: Option<&[f32]>,
) -> Scan {
    scan::<8, FRUSTUM>(d, s, t, w, q, m)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn scan_avx512<const FRUSTUM: bool>(
    d: &[f32],
    s: usize,
    t: &Tables,
    w: Window,
    q: &Query,
    m: Option<&[f32]>,
) -> Scan {
    scan::<16, FRUSTUM>(d, s, t, w, q, m)
}
