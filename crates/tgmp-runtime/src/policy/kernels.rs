//! The arithmetic of the native executor: a small matrix product, ELU and tanh, compiled once per
//! instruction set and picked at run time.
//!
//! Every output element is one chain of fused multiply-adds in a fixed order (`k = 0, 1, ...`),
//! and the exponential is a fixed polynomial of fused multiply-adds, so the result does not
//! depend on the vector width: the AVX-512, AVX2 and portable builds give the same bits, and a
//! log recorded on one machine replays bit for bit on another. The code is plain Rust over
//! fixed-size tiles; each instruction set gets its own copy through `#[target_feature]`, where
//! the compiler turns the tile loops into vector fused multiply-adds.

/// Columns of every matrix `b` and output are padded to a multiple of this.
pub const PAD: usize = 16;

/// The instruction set the kernels run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// x86-64 with AVX-512F (16 lanes, 32 registers).
    Avx512,
    /// x86-64 with AVX2 and FMA (8 lanes, 16 registers).
    Avx2,
    /// Portable code: hardware fused multiply-add without explicit vector features (aarch64),
    /// or, where the CPU has none, the library's exact software fused multiply-add (slow; the
    /// policy then prefers tract).
    Portable,
}

impl Isa {
    /// The best instruction set of this CPU.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Self::Avx2;
            }
        }
        Self::Portable
    }

    /// Whether this CPU can run `self`.
    pub fn available(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Self::Avx512 | Self::Avx2 => false,
            Self::Portable => true,
        }
    }

    /// Whether the fused multiply-add of this set runs in hardware.
    pub fn fast(self) -> bool {
        match self {
            Self::Avx512 | Self::Avx2 => true,
            Self::Portable => cfg!(any(target_arch = "aarch64", target_feature = "fma")),
        }
    }

    /// Short name, as printed in summaries and logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Avx512 => "avx512",
            Self::Avx2 => "avx2",
            Self::Portable => "portable",
        }
    }
}

/// Operands of `c[m * ldb + j] = sum_k a[m * depth + k] * b[k, j]` for `m < rows` and
/// `j < ldb`, with `b` packed in column panels by [`pack_order`].
#[derive(Debug)]
pub struct Product<'a> {
    /// `rows x depth`, row major.
    pub a: &'a [f32],
    /// Rows of `a` (and of `c`).
    pub rows: usize,
    /// Columns of `a`, rows of `b`.
    pub depth: usize,
    /// `depth x ldb`, in the order [`pack_order`] gives for this instruction set and `rows`.
    pub b: &'a [f32],
    /// Columns of `b` and `c`, a multiple of [`PAD`].
    pub ldb: usize,
}

impl Product<'_> {
    fn check(&self, c: &[f32]) {
        assert!(
            self.ldb.is_multiple_of(PAD)
                && self.a.len() == self.rows * self.depth
                && self.b.len() == self.depth * self.ldb
                && c.len() == self.rows * self.ldb,
            "matrix product operands do not fit: {} x {} by {} x {} into {}",
            self.rows,
            self.depth,
            self.b.len() / self.ldb.max(1),
            self.ldb,
            c.len()
        );
    }
}

/// Columns per register tile of the product with `isa` for `rows` rows.
const fn tile_columns(isa: Isa, rows: usize) -> usize {
    match (isa, rows) {
        (Isa::Avx512, 1) => 128,
        (Isa::Avx512, _) => 32,
        (Isa::Avx2, 1) => 64,
        (Isa::Portable, 1) => 32,
        (Isa::Avx2 | Isa::Portable, _) => 16,
    }
}

/// The packed order of a `depth x ldb` row-major matrix `b` for a product with `isa` and
/// `rows`: entry `i` of the packed matrix is entry `pack_order(..)[i]` of the row-major one.
///
/// `b` is cut into column panels (see [`panels`]), each stored row after row, so that a tile
/// reads its operand in one sequential sweep.
pub fn pack_order(isa: Isa, rows: usize, depth: usize, ldb: usize) -> Vec<usize> {
    let mut order = Vec::with_capacity(depth * ldb);
    for (j0, width) in panels(tile_columns(isa, rows), ldb) {
        for k in 0..depth {
            order.extend((j0..j0 + width).map(|j| k * ldb + j));
        }
    }
    order
}

/// The column panels `(first column, width)` of `ldb` columns for tiles of `nc` columns: as
/// many of `nc` as fit, then halves of `nc` down to [`PAD`] for what is left (the order in
/// which [`columns`] visits them).
fn panels(nc: usize, ldb: usize) -> impl Iterator<Item = (usize, usize)> {
    let mut j0 = 0;
    let mut width = nc;
    std::iter::from_fn(move || {
        while width > PAD && j0 + width > ldb {
            width /= 2;
        }
        (j0 + width <= ldb).then(|| {
            j0 += width;
            (j0 - width, width)
        })
    })
}

/// Calls `kernel(args)` from the build of the kernels for `isa` (see `isa_build`).
///
/// # Panics
/// When `isa` is not available on this CPU.
macro_rules! on_isa {
    ($isa:expr, $kernel:ident($($arg:expr),*)) => {
        match checked($isa) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `checked` confirmed AVX-512F and FMA.
            Isa::Avx512 => unsafe { avx512::$kernel($($arg),*) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `checked` confirmed AVX2 and FMA.
            Isa::Avx2 => unsafe { avx2::$kernel($($arg),*) },
            _ => portable::$kernel($($arg),*),
        }
    };
}

/// `c = a b` (see [`Product`]) with `isa` (which must be [`Isa::available`]).
///
/// # Panics
/// When the operand sizes disagree (a bug in the plan, never input dependent) or `isa` is not
/// available on this CPU.
pub fn product(isa: Isa, p: &Product<'_>, c: &mut [f32]) {
    p.check(c);
    on_isa!(isa, product(p, c));
}

/// ELU in place: `x` where `x >= 0` (or NaN), `alpha (exp(x) - 1)` below.
///
/// # Panics
/// When `isa` is not available on this CPU.
pub fn elu(isa: Isa, x: &mut [f32], alpha: f32) {
    on_isa!(isa, elu(x, alpha));
}

/// tanh in place.
///
/// # Panics
/// When `isa` is not available on this CPU.
pub fn tanh(isa: Isa, x: &mut [f32]) {
    on_isa!(isa, tanh(x));
}

/// `isa`, once it is known to run on this CPU.
///
/// # Panics
/// When it does not.
fn checked(isa: Isa) -> Isa {
    assert!(
        isa.available(),
        "{} is not available on this CPU",
        isa.name()
    );
    isa
}

/// One instruction set's build of the kernels: named functions carrying its target features,
/// whose bodies are the `#[inline(always)]` generic code below, so the compiler always inlines
/// that code into them and vectorises it with those features, in every profile. (A closure
/// handed to a `#[target_feature]` function is not: where it stays out of line, as it did in the
/// dev build of the Python module, it is compiled without the features and every `mul_add`
/// becomes a call to the software `fmaf`: `tgmp.Policy.run` took 1.66 ms instead of 48 us.)
macro_rules! isa_build {
    ($module:ident, $(#[$feature:meta])? one_row: $n1:expr, rows: $nr:expr) => {
        mod $module {
            use super::*;

            $(#[$feature])?
            pub(super) fn product(p: &Product<'_>, c: &mut [f32]) {
                product_tiles::<{ $n1 }, 4, { $nr }>(p, c);
            }

            $(#[$feature])?
            pub(super) fn elu(x: &mut [f32], alpha: f32) {
                for v in x {
                    *v = elu_one(*v, alpha);
                }
            }

            $(#[$feature])?
            pub(super) fn tanh(x: &mut [f32]) {
                for v in x {
                    *v = tanh_one(*v);
                }
            }
        }
    };
}

// One row: 8 registers of 16 lanes (AVX-512) or 8 lanes (AVX2); several rows: 4 x 2.
#[cfg(target_arch = "x86_64")]
isa_build!(avx512, #[target_feature(enable = "avx512f,fma")]
    one_row: tile_columns(Isa::Avx512, 1), rows: tile_columns(Isa::Avx512, 2));
#[cfg(target_arch = "x86_64")]
isa_build!(avx2, #[target_feature(enable = "avx2,fma")]
    one_row: tile_columns(Isa::Avx2, 1), rows: tile_columns(Isa::Avx2, 2));
isa_build!(portable,
    one_row: tile_columns(Isa::Portable, 1), rows: tile_columns(Isa::Portable, 2));

/// ReLU in place (NaN stays NaN).
pub fn relu(x: &mut [f32]) {
    for v in x {
        if *v <= 0.0 {
            *v = 0.0;
        }
    }
}

/// The product in tiles: a single row in column blocks of `N1`, several rows in blocks of `MR`
/// rows by `NR` columns; leftover rows and columns in smaller tiles (the panels of
/// [`pack_order`]).
#[inline(always)]
fn product_tiles<const N1: usize, const MR: usize, const NR: usize>(
    p: &Product<'_>,
    c: &mut [f32],
) {
    if p.rows == 1 {
        columns::<1, N1>(p, 0, c);
        return;
    }
    let full = p.rows / MR * MR;
    for m0 in (0..full).step_by(MR) {
        columns::<MR, NR>(p, m0, c);
    }
    for m0 in full..p.rows {
        columns::<1, NR>(p, m0, c);
    }
}

/// Rows `m0 .. m0 + MR` over all columns, panel by panel (see [`panels`]).
#[inline(always)]
fn columns<const MR: usize, const NC: usize>(p: &Product<'_>, m0: usize, c: &mut [f32]) {
    for (j0, width) in panels(NC, p.ldb) {
        match width {
            w if w == NC => tile::<MR, NC>(p, m0, j0, c),
            64 => tile::<MR, 64>(p, m0, j0, c),
            32 => tile::<MR, 32>(p, m0, j0, c),
            _ => tile::<MR, PAD>(p, m0, j0, c),
        }
    }
}

/// One `MR x NC` block of `c` at row `m0`, column `j0` (the panel of `b` starting at
/// `depth * j0`), accumulated in registers.
#[inline(always)]
fn tile<const MR: usize, const NC: usize>(p: &Product<'_>, m0: usize, j0: usize, c: &mut [f32]) {
    let mut acc = [[0.0f32; NC]; MR];
    let a = &p.a[m0 * p.depth..(m0 + MR) * p.depth];
    let panel = &p.b[p.depth * j0..p.depth * (j0 + NC)];
    for (k, row) in panel.chunks_exact(NC).enumerate() {
        for (m, acc_m) in acc.iter_mut().enumerate() {
            let am = a[m * p.depth + k];
            for (s, &bv) in acc_m.iter_mut().zip(row) {
                *s = am.mul_add(bv, *s);
            }
        }
    }
    for (m, acc_m) in acc.iter().enumerate() {
        let at = (m0 + m) * p.ldb + j0;
        c[at..at + NC].copy_from_slice(acc_m);
    }
}

/// `log2(e)`.
const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// `ln(2)` split in a part exact in few bits and the rest.
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
/// Adding this rounds a float in `[-2^22, 2^22]` to the nearest integer (ties to even), kept in
/// the low mantissa bits.
const ROUND_MAGIC: f32 = 12_582_912.0;
/// Below this `exp` is taken at the bound (`exp(-87) = 1.6e-38`, the ELU is `-alpha` there to
/// f32 precision).
const EXP_LOWER: f32 = -87.0;

/// `exp(t)` for `t <= 0` (`t` below [`EXP_LOWER`] or NaN must not be passed), branch free.
#[inline(always)]
fn exp_nonpositive(t: f32) -> f32 {
    // exp(t) = 2^n exp(r), n = round(t log2 e), |r| <= ln(2) / 2.
    let shifted = t * LOG2_E + ROUND_MAGIC;
    let n = shifted - ROUND_MAGIC;
    let r = (-n).mul_add(LN2_HI, t);
    let r = (-n).mul_add(LN2_LO, r);
    // Taylor polynomial to degree 7: error below 6e-9 on |r| <= 0.347.
    let mut poly: f32 = 1.0 / 5040.0;
    poly = poly.mul_add(r, 1.0 / 720.0);
    poly = poly.mul_add(r, 1.0 / 120.0);
    poly = poly.mul_add(r, 1.0 / 24.0);
    poly = poly.mul_add(r, 1.0 / 6.0);
    poly = poly.mul_add(r, 0.5);
    poly = poly.mul_add(r, 1.0);
    poly = poly.mul_add(r, 1.0);
    // 2^n from the integer in the low bits of `shifted` (n in [-126, 0]).
    let n_bits = shifted.to_bits().wrapping_sub(ROUND_MAGIC.to_bits());
    poly * f32::from_bits(n_bits.wrapping_add(127) << 23)
}

/// The argument of [`exp_nonpositive`] for `x`: `x` clamped to `[EXP_LOWER, 0]`, 0 for NaN.
#[inline(always)]
fn exp_argument(x: f32) -> f32 {
    if x < EXP_LOWER {
        EXP_LOWER
    } else if x < 0.0 {
        x
    } else {
        0.0
    }
}

/// One ELU value, branch free so that loops over it vectorise.
#[inline(always)]
fn elu_one(x: f32, alpha: f32) -> f32 {
    // exp is only needed below 0; NaN and positive inputs take 0 and are passed through.
    let negative = alpha * (exp_nonpositive(exp_argument(x)) - 1.0);
    if x < 0.0 { negative } else { x }
}

/// One tanh value: `sign(x) (1 - e) / (1 + e)` with `e = exp(-2 |x|)`; NaN stays NaN.
#[inline(always)]
fn tanh_one(x: f32) -> f32 {
    let e = exp_nonpositive(exp_argument(-2.0 * x.abs()));
    let magnitude = (1.0 - e) / (1.0 + e);
    if x.is_nan() { x } else { magnitude.copysign(x) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((*seed >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    fn isas() -> Vec<Isa> {
        [Isa::Avx512, Isa::Avx2, Isa::Portable]
            .into_iter()
            .filter(|i| i.available())
            .collect()
    }

    /// Keeps the first instruction set's result and asserts every later one equals it bit for
    /// bit.
    fn assert_same_bits(first: &mut Option<Vec<f32>>, isa: Isa, result: Vec<f32>) {
        match first {
            None => *first = Some(result),
            Some(f) => assert!(
                f.iter()
                    .zip(&result)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{} differs from the first instruction set",
                isa.name()
            ),
        }
    }

    /// The product against an f64 reference, and every instruction set bit for bit alike, over
    /// the shapes the policy uses (one row, several rows, leftover rows and columns).
    #[test]
    fn products_match_a_double_reference_and_each_other() {
        let mut seed = 7;
        for (rows, depth, ldb) in [
            (1, 455, 512),
            (1, 640, 32),
            (1, 3, 16),
            (16, 9, 64),
            (32, 144, 32),
            (5, 7, 48),
        ] {
            let a: Vec<f32> = (0..rows * depth).map(|_| lcg(&mut seed)).collect();
            let b: Vec<f32> = (0..depth * ldb).map(|_| lcg(&mut seed)).collect();
            let mut first: Option<Vec<f32>> = None;
            for isa in isas() {
                let order = pack_order(isa, rows, depth, ldb);
                let mut sorted = order.clone();
                sorted.sort_unstable();
                assert!(sorted.iter().copied().eq(0..depth * ldb), "a permutation");
                let packed: Vec<f32> = order.iter().map(|&i| b[i]).collect();
                let p = Product {
                    a: &a,
                    rows,
                    depth,
                    b: &packed,
                    ldb,
                };
                let mut c = vec![f32::NAN; rows * ldb];
                product(isa, &p, &mut c);
                for m in 0..rows {
                    for j in 0..ldb {
                        let exact: f64 = (0..depth)
                            .map(|k| f64::from(a[m * depth + k]) * f64::from(b[k * ldb + j]))
                            .sum();
                        let got = f64::from(c[m * ldb + j]);
                        assert!(
                            (got - exact).abs() < 1e-5 * (depth as f64).sqrt(),
                            "{}: ({rows}, {depth}, {ldb}) at ({m}, {j}): {got} vs {exact}",
                            isa.name()
                        );
                    }
                }
                assert_same_bits(&mut first, isa, c);
            }
        }
    }

    #[test]
    fn elu_matches_the_library_exponential_and_is_alike_on_every_isa() {
        let mut xs: Vec<f32> = (0..20_000).map(|i| -100.0 + i as f32 * 0.0061).collect();
        xs.extend([
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            -1e-30,
            f32::MAX,
            -f32::MAX,
        ]);
        let mut first: Option<Vec<f32>> = None;
        for isa in isas() {
            for alpha in [1.0f32, 0.5] {
                let mut y = xs.clone();
                elu(isa, &mut y, alpha);
                for (&x, &v) in xs.iter().zip(&y) {
                    let exact = if x < 0.0 {
                        f64::from(alpha) * f64::from(x).exp_m1()
                    } else {
                        f64::from(x)
                    };
                    assert!(
                        (f64::from(v) - exact).abs() <= 2e-7 * (1.0 + exact.abs()),
                        "{} elu({x}) = {v}, expected {exact}",
                        isa.name()
                    );
                }
                if alpha == 1.0 {
                    assert_same_bits(&mut first, isa, y);
                }
            }
            let mut special = [f32::NAN, f32::NEG_INFINITY, f32::INFINITY];
            elu(isa, &mut special, 1.0);
            assert!(special[0].is_nan(), "NaN stays NaN");
            assert_eq!(special[1], -1.0);
            assert_eq!(special[2], f32::INFINITY);
        }
    }

    #[test]
    fn tanh_matches_the_library_and_is_alike_on_every_isa() {
        let xs: Vec<f32> = (0..40_001).map(|i| -20.0 + i as f32 * 0.001).collect();
        let mut first: Option<Vec<f32>> = None;
        for isa in isas() {
            let mut y = xs.clone();
            tanh(isa, &mut y);
            for (&x, &v) in xs.iter().zip(&y) {
                let exact = f64::from(x).tanh();
                assert!(
                    (f64::from(v) - exact).abs() <= 2.5e-7,
                    "{} tanh({x}) = {v}, expected {exact}",
                    isa.name()
                );
            }
            assert_same_bits(&mut first, isa, y);
            let mut special = [f32::NAN, f32::NEG_INFINITY, f32::INFINITY, -0.0];
            tanh(isa, &mut special);
            assert!(special[0].is_nan());
            assert_eq!(special[1..3], [-1.0, 1.0]);
            assert!(special[3] == 0.0 && special[3].is_sign_negative());
        }
    }

    #[test]
    fn relu_keeps_nan() {
        let mut x = [-1.0, 0.0, 2.0, f32::NAN];
        relu(&mut x);
        assert_eq!(x[..3], [0.0, 0.0, 2.0]);
        assert!(x[3].is_nan());
    }
}
