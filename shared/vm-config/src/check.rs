//! Range checks shared by every crate that validates a part of the file.
//! A check takes the field's dotted path and fails with `(field, message)`,
//! which [`crate::Document::section`] turns into a [`crate::ConfigError`]
//! naming the file. NaN fails every check.

/// A checked value, or the offending field and what was wrong.
pub type VResult<T> = Result<T, (String, String)>;

/// Fails with `field` and `msg`.
pub fn err<T>(field: impl Into<String>, msg: impl Into<String>) -> VResult<T> {
    Err((field.into(), msg.into()))
}

/// `lo <= x <= hi`, NaN rejected.
pub fn range(field: &str, x: f64, lo: f64, hi: f64) -> VResult<f64> {
    if x >= lo && x <= hi {
        Ok(x)
    } else {
        err(field, format!("must be in [{lo}, {hi}], got {x}"))
    }
}

/// `x > 0` and finite.
pub fn positive(field: &str, x: f64) -> VResult<f64> {
    if x > 0.0 && x.is_finite() {
        Ok(x)
    } else {
        err(field, format!("must be a positive finite number, got {x}"))
    }
}

/// Every component finite.
pub fn finite3(field: &str, v: [f64; 3]) -> VResult<[f64; 3]> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        err(field, format!("must be finite, got {v:?}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_fails_every_check_and_names_the_field() {
        assert_eq!(range("a.b", f64::NAN, 0.0, 1.0).unwrap_err().0, "a.b");
        assert!(positive("x", f64::NAN).is_err());
        assert!(positive("x", 0.0).is_err());
        assert!(finite3("v", [0.0, f64::INFINITY, 0.0]).is_err());
        assert_eq!(range("a", 0.5, 0.0, 1.0), Ok(0.5));
    }
}
