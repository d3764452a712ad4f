//! Numbers from the command line, checked where they enter: finite, in range.
//!
//! Each parser is a clap `value_parser`, so a bad value is refused before anything runs,
//! with the flag's name and the accepted range (`--seconds: nan is not a finite number`).

/// A number of seconds for a command that runs for a while: finite, above 0 and at most a
/// day.
pub fn seconds(s: &str) -> Result<f64, String> {
    in_range(s, 1e-3, 86_400.0)
}

/// A finite number in `[lo, hi]`.
pub fn in_range(s: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let v = finite(s)?;
    if v < lo || v > hi {
        return Err(format!("{v} is outside {lo}..={hi}"));
    }
    Ok(v)
}

/// A finite number.
pub fn finite(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("{s} is not a finite number"));
    }
    Ok(v)
}

/// A finite number as `f32` (whose range it must fit).
pub fn finite_f32(s: &str) -> Result<f32, String> {
    let v = finite(s)?;
    if v.abs() > f64::from(f32::MAX) {
        return Err(format!("{v} is too large"));
    }
    Ok(v as f32)
}

/// A finite number above zero.
pub fn positive(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v <= 0.0 {
        return Err(format!("{v} must be above 0"));
    }
    Ok(v)
}

/// A finite number above zero, as `f32`.
pub fn positive_f32(s: &str) -> Result<f32, String> {
    positive(s)?;
    finite_f32(s)
}

/// A probability, 0..=1.
#[cfg_attr(not(feature = "sim"), allow(dead_code))] // the simulator's options
pub fn probability(s: &str) -> Result<f64, String> {
    in_range(s, 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_stats_seconds_negative_nan_or_infinite_are_refused() {
        for bad in ["-1", "nan", "inf", "-inf", "1e300", "0", "x", ""] {
            assert!(seconds(bad).is_err(), "{bad}");
        }
        assert_eq!(seconds("2.5"), Ok(2.5));
    }

    #[test]
    fn probabilities_stay_in_zero_to_one() {
        for bad in ["2", "-0.1", "nan"] {
            assert!(probability(bad).is_err(), "{bad}");
        }
        assert_eq!(probability("1e-3"), Ok(1e-3));
    }

    #[test]
    fn finite_numbers_fit_their_type() {
        assert!(finite_f32("1e30").is_ok());
        assert!(finite_f32("1e39").is_err());
        assert!(finite("nan").is_err());
        assert!(positive("-1").is_err());
        assert!(positive("0").is_err());
    }
}
