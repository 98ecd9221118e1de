//! Value parsers of numeric flags. Flags take `allow_negative_numbers`, so `--threshold -1` is read
//! as a value (not as an unknown flag `-1`) and then refused with a message saying why.

/// A number > 0 (`inf` allowed where a flag means "no limit").
pub fn positive(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{s} must be a positive number"))
    }
}

/// A number >= 0.
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{s} must not be negative"))
    }
}

fn number(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if !v.is_nan() => Ok(v),
        _ => Err(format!("`{s}` is not a number")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signs_are_checked_with_a_reason() {
        assert_eq!(positive("0.08"), Ok(0.08));
        assert_eq!(positive("inf"), Ok(f64::INFINITY));
        assert!(positive("-1").unwrap_err().contains("positive"));
        assert!(positive("0").is_err());
        assert!(positive("NaN").unwrap_err().contains("not a number"));
        assert_eq!(non_negative("0"), Ok(0.0));
        assert!(non_negative("-0.5").unwrap_err().contains("negative"));
        assert!(non_negative("x").unwrap_err().contains("not a number"));
    }
}
