//! Trigonometry from the four IEEE-754 operations only, so geometry is bit-identical everywhere.
//!
//! `f64::sin`, `cos`, `tan` and `atan2` call the platform's libm, whose last bits differ between
//! operating systems and library versions. Terrain generation and the scan pattern must give the
//! same numbers on every machine (docs/specification.md section 4), so they use these functions instead:
//! argument reduction by a three-part π/2 (Cody–Waite) and Taylor polynomials evaluated with
//! `+ - * /` and `sqrt`, which IEEE-754 rounds exactly. The accuracy is a few ulp for
//! arguments below `1e6` in magnitude, far beyond what geometry needs.

use std::f64::consts::FRAC_PI_2;

/// π/2 split in three parts whose sum equals π/2 to ~1e-50 (Cody–Waite reduction).
const PIO2_HI: f64 = 1.570_796_326_734_125_6;
const PIO2_MID: f64 = 6.077_100_506_303_966e-11;
const PIO2_LO: f64 = 2.022_266_248_795_950_6e-21;

/// Reduces `x` to `r` in about [-π/4, π/4] and the quadrant `q` (mod 4) with `x = q π/2 + r`.
fn reduce(x: f64) -> (f64, i64) {
    // `f64::round` is exact and computed without libm.
    let q = (x / FRAC_PI_2).round();
    let r = ((x - q * PIO2_HI) - q * PIO2_MID) - q * PIO2_LO;
    // `q` is integral and below 2^53 for the arguments geometry uses.
    (r, (q as i64).rem_euclid(4))
}

/// sin(r) for |r| <= π/4 (Taylor series to r^23, error below 1e-17).
fn sin_poly(r: f64) -> f64 {
    let r2 = r * r;
    let mut term = r;
    let mut sum = r;
    let mut k = 1.0;
    for _ in 0..11 {
        term *= -r2 / ((2.0 * k) * (2.0 * k + 1.0));
        sum += term;
        k += 1.0;
    }
    sum
}

/// cos(r) for |r| <= π/4 (Taylor series to r^22, error below 1e-17).
fn cos_poly(r: f64) -> f64 {
    let r2 = r * r;
    let mut term = 1.0;
    let mut sum = 1.0;
    let mut k = 1.0;
    for _ in 0..11 {
        term *= -r2 / ((2.0 * k - 1.0) * (2.0 * k));
        sum += term;
        k += 1.0;
    }
    sum
}

/// Sine and cosine of `x` (radians), bit-identical on every platform.
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !x.is_finite() {
        return (f64::NAN, f64::NAN);
    }
    let (r, q) = reduce(x);
    let (s, c) = (sin_poly(r), cos_poly(r));
    match q {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// Sine of `x` (radians), bit-identical on every platform.
pub fn sin(x: f64) -> f64 {
    sin_cos(x).0
}

/// Cosine of `x` (radians), bit-identical on every platform.
pub fn cos(x: f64) -> f64 {
    sin_cos(x).1
}

/// Tangent of `x` (radians), bit-identical on every platform.
pub fn tan(x: f64) -> f64 {
    let (s, c) = sin_cos(x);
    s / c
}

/// Converts degrees to radians.
pub fn to_radians(degrees: f64) -> f64 {
    degrees * (std::f64::consts::PI / 180.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_libm_to_a_few_ulp() {
        let mut x = -20.0;
        while x < 20.0 {
            let (s, c) = sin_cos(x);
            assert!((s - x.sin()).abs() < 4e-16, "sin({x}) = {s} vs {}", x.sin());
            assert!((c - x.cos()).abs() < 4e-16, "cos({x}) = {c} vs {}", x.cos());
            x += 0.001_3;
        }
    }

    #[test]
    fn tangent_of_common_slopes() {
        for deg in [5.0_f64, 10.0, 15.0, 20.0, 45.0, 89.0] {
            let t = tan(to_radians(deg));
            assert!(
                (t - deg.to_radians().tan()).abs() < 1e-14 * t.max(1.0),
                "{deg}"
            );
        }
        assert!((tan(to_radians(45.0)) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn non_finite_gives_nan() {
        assert!(sin(f64::INFINITY).is_nan());
        assert!(cos(f64::NAN).is_nan());
    }
}
