//! Numbers as a reader reads them: a value with its uncertainty to the digits the uncertainty
//! allows (`0.011265 ± 0.000013`, never `0.0112 ± 0.0000`), a value to its unit's decimals
//! without a negative zero, and a value of no known resolution to a few significant digits,
//! in scientific form when it is very small or very large (`3.93e-191`, never 190 digits).
//! Every number a page, table or terminal shows goes through here; files for machines (CSV,
//! JSON) keep the exact values.

/// Significant digits of an uncertainty.
pub const UNCERTAINTY_DIGITS: usize = 2;
/// The most decimals shown before a value switches to scientific form.
pub const MAX_DECIMALS: usize = 6;

/// `1 message`, `3 messages`: a count with its noun.
pub fn count(n: impl Into<u64>, noun: &str) -> String {
    let n = n.into();
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// `x` with `decimals` decimals, `-0.00` written `0.00`; NaN and infinities as `n/a`, `∞`.
pub fn fixed(x: f64, decimals: usize) -> String {
    if !x.is_finite() {
        return not_finite(x);
    }
    if x.abs() >= 1e15 {
        return significant(x, 6);
    }
    let s = format!("{x:.decimals$}");
    unsigned_zero(s)
}

/// `x` to `digits` significant digits: plain below 10⁹ when that takes at most
/// [`MAX_DECIMALS`] decimals (trailing zeros kept, as they are significant), else `1.23e-7`.
pub fn significant(x: f64, digits: usize) -> String {
    if !x.is_finite() {
        return not_finite(x);
    }
    let digits = digits.max(1);
    if x == 0.0 {
        return "0".into();
    }
    let exp = x.abs().log10().floor() as i32;
    let decimals = (digits as i32 - 1 - exp).max(0) as usize;
    if exp >= 9 || decimals > MAX_DECIMALS {
        return format!("{:.*e}", digits - 1, x);
    }
    // Rounding can carry into a new digit (9.996 → 10.00): format, then trim one decimal.
    let s = format!("{x:.decimals$}");
    let whole_digits = s
        .trim_start_matches('-')
        .split('.')
        .next()
        .map_or(0, str::len);
    let carried = whole_digits > (exp + 1).max(1) as usize;
    if carried && decimals > 0 {
        return unsigned_zero(format!("{x:.*}", decimals - 1));
    }
    unsigned_zero(s)
}

/// The decimals at which `u` has [`UNCERTAINTY_DIGITS`] significant digits (0 for u ≥ 10).
pub fn decimals_for(u: f64) -> usize {
    if !(u.is_finite() && u > 0.0) {
        return 0;
    }
    let exp = u.log10().floor() as i32;
    (UNCERTAINTY_DIGITS as i32 - 1 - exp).max(0) as usize
}

/// `x ± u`, both to the last decimal `u` has [`UNCERTAINTY_DIGITS`] significant digits at:
/// `0.011265 ± 0.000013`, `86.66 ± 0.57`. A zero uncertainty is written `± 0` (after `x` to
/// 4 significant digits); a very small one in a shared power of ten, `(4.04 ± 0.11)e-10`;
/// one that is not a number, `x` alone.
pub fn plus_minus(x: f64, u: f64) -> String {
    if !x.is_finite() {
        return not_finite(x);
    }
    if !u.is_finite() || u < 0.0 {
        return significant(x, 4);
    }
    if u == 0.0 {
        return format!("{} ± 0", significant(x, 4));
    }
    let d = decimals_for(u);
    if d <= MAX_DECIMALS {
        return format!("{} ± {}", fixed(x, d), fixed(u, d));
    }
    // Too many decimals to read: a shared power of ten, the larger's.
    let exp = x.abs().max(u).log10().floor() as i32;
    let scale = 10f64.powi(-exp);
    let d = decimals_for(u * scale);
    format!("({} ± {})e{exp}", fixed(x * scale, d), fixed(u * scale, d))
}

/// `x` to the decimals of a unit whose resolution is `10^-decimals`, and a coarse unit's value
/// below 1 to 4 significant digits (a 0.2365 m wheel radius), at most [`MAX_DECIMALS`]: a
/// value below that resolution is written as zero at the unit's decimals.
pub fn in_unit(x: f64, decimals: usize) -> String {
    if decimals <= 1 && x != 0.0 && x.abs() < 1.0 && x.abs() >= 10f64.powi(-(MAX_DECIMALS as i32)) {
        let d = ((-x.abs().log10()).ceil() as usize + 3).min(MAX_DECIMALS);
        return fixed(x, d);
    }
    fixed(x, decimals)
}

fn not_finite(x: f64) -> String {
    if x.is_nan() {
        "n/a".into()
    } else if x > 0.0 {
        "∞".into()
    } else {
        "−∞".into()
    }
}

/// `-0.000` → `0.000`: a value that rounds to zero has no sign.
fn unsigned_zero(s: String) -> String {
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

/// A value with its unit (`0.01127`, `2.28 kW`), `n/a` when there is none: no space is left
/// hanging when the unit is empty.
pub fn value(x: Option<f64>, digits: usize, unit: &str) -> String {
    match (x, unit) {
        (None, _) => "n/a".into(),
        (Some(v), "") => fixed(v, digits),
        (Some(v), u) => format!("{} {u}", fixed(v, digits)),
    }
}

/// A value with its 95 % half-width when there is one, to the digits the half-width allows
/// (`0.011265 ± 0.000081`), else as [`value`] with `digits` decimals.
pub fn value_ci(x: Option<f64>, ci95: Option<f64>, digits: usize) -> String {
    match (x, ci95) {
        (Some(v), Some(h)) => plus_minus(v, h),
        _ => value(x, digits, ""),
    }
}

/// The warning for a fitted f1 whose 95 % interval holds 0, `None` otherwise.
pub fn f1_warning(set: &crate::results::CoastSet) -> Option<String> {
    if set.f1_significant != Some(false) {
        return None;
    }
    Some(format!(
        "f1 {} N/(m/s) is not significantly different from 0 (95 %): fix it (fit_f1 = false)",
        value_ci(set.f1_n_per_mps, set.f1_ci95_n_per_mps, 3)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_uncertainty_sets_the_digits() {
        assert_eq!(plus_minus(0.011265, 0.0000131), "0.011265 ± 0.000013");
        assert_eq!(plus_minus(0.0113, 0.0004), "0.01130 ± 0.00040");
        assert_eq!(plus_minus(86.6621, 0.5741), "86.66 ± 0.57");
        assert_eq!(plus_minus(1234.5, 56.0), "1234 ± 56");
        assert_eq!(plus_minus(0.48, 0.0), "0.4800 ± 0");
        assert_eq!(plus_minus(4.04e-10, 1.1e-11), "(4.04 ± 0.11)e-10");
        assert_eq!(plus_minus(0.5, f64::NAN), "0.5000");
    }

    #[test]
    fn tiny_and_huge_values_are_short() {
        assert_eq!(significant(3.927e-191, 4), "3.927e-191");
        assert_eq!(significant(0.000_123_45, 3), "0.000123");
        assert_eq!(significant(0.000_775_1, 4), "7.751e-4");
        assert_eq!(significant(0.000_775_1, 2), "0.00078");
        assert_eq!(significant(123_456.0, 4), "123456");
        assert_eq!(significant(9.9996, 4), "10.00");
        assert_eq!(significant(2.5e12, 3), "2.50e12");
        assert_eq!(significant(0.0, 4), "0");
        assert_eq!(fixed(-0.0004, 3), "0.000");
        assert_eq!(fixed(-0.004, 3), "-0.004");
        assert_eq!(fixed(f64::NAN, 2), "n/a");
    }

    #[test]
    fn a_unit_sets_the_decimals_and_tiny_values_are_zero() {
        assert_eq!(in_unit(0.2365, 1), "0.2365");
        assert_eq!(in_unit(3.93e-191, 1), "0.0");
        assert_eq!(in_unit(-3.93e-191, 4), "0.0000");
        assert_eq!(in_unit(54.88135, 1), "54.9");
    }
}
