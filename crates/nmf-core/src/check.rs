//! Range checks of configuration values: every crate's `validate` reports a value out of
//! its range by the configuration key a user writes (`planner.resolution`), so a library
//! caller and the command line get the same error.

/// A configuration value out of its range.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value} is out of range {range}")]
pub struct OutOfRange {
    /// The key as the configuration file writes it (`section.name`).
    pub key: &'static str,
    pub value: String,
    /// The valid range, in words.
    pub range: String,
}

impl OutOfRange {
    pub fn new(key: &'static str, value: impl std::fmt::Debug, range: impl Into<String>) -> Self {
        OutOfRange {
            key,
            value: format!("{value:?}"),
            range: range.into(),
        }
    }
}

/// A real value: finite and accepted by `ok`.
pub fn real(
    key: &'static str,
    value: f64,
    ok: impl Fn(f64) -> bool,
    range: &str,
) -> Result<(), OutOfRange> {
    if value.is_finite() && ok(value) {
        Ok(())
    } else {
        Err(OutOfRange::new(key, value, range))
    }
}

/// A count in `lo ..= hi`.
pub fn count(key: &'static str, value: usize, lo: usize, hi: usize) -> Result<(), OutOfRange> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(OutOfRange::new(key, value, format!("{lo} ..= {hi}")))
    }
}

/// A condition on several values, reported as one key.
pub fn holds(
    ok: bool,
    key: &'static str,
    value: impl std::fmt::Debug,
    range: &str,
) -> Result<(), OutOfRange> {
    if ok {
        Ok(())
    } else {
        Err(OutOfRange::new(key, value, range))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_out_of_range_name_their_key() {
        assert!(real("a.b", 0.5, |v| v > 0.0, "(0, inf)").is_ok());
        for v in [0.0, f64::NAN, f64::INFINITY] {
            let e = real("a.b", v, |v| v > 0.0, "(0, inf)").unwrap_err();
            assert_eq!(e.key, "a.b");
            assert!(e.to_string().starts_with("a.b = "), "{e}");
        }
        assert!(count("a.n", 3, 1, 3).is_ok());
        assert_eq!(
            count("a.n", 0, 1, 3).unwrap_err().to_string(),
            "a.n = 0 is out of range 1 ..= 3"
        );
    }
}
