//! Error types of the control core. Binaries wrap these in `anyhow` with context; the library
//! never panics on bad input, it returns one of these.

use thiserror::Error;

/// A configuration value outside its allowed range, or a file that cannot be read or parsed.
/// Every variant names the file and, where there is one, the key, so the user can fix it.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: key `{key}` = {value} is out of range: allowed {allowed}")]
    OutOfRange { file: String, key: String, value: String, allowed: String },
}

impl ConfigError {
    pub fn out_of_range(file: &str, key: &str, value: impl ToString, allowed: &str) -> Self {
        ConfigError::OutOfRange {
            file: file.to_string(),
            key: key.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }
}

/// Collects range checks against one file, so every `validate` reads as a list of rules.
pub struct Checker<'a> {
    pub file: &'a str,
    pub prefix: &'a str,
}

impl Checker<'_> {
    fn key(&self, key: &str) -> String {
        if self.prefix.is_empty() {
            key.to_string()
        } else {
            format!("{}.{}", self.prefix, key)
        }
    }

    /// `lo < v < hi` (open bounds; use infinities for one-sided ranges).
    pub fn open(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > lo && v < hi {
            Ok(())
        } else {
            Err(ConfigError::out_of_range(self.file, &self.key(key), v, &range_text(lo, hi, false)))
        }
    }

    /// `v > 0` and finite.
    pub fn positive(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        self.open(key, v, 0.0, f64::INFINITY)
    }

    /// `v >= 0` and finite.
    pub fn non_negative(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(ConfigError::out_of_range(self.file, &self.key(key), v, &range_text(0.0, f64::INFINITY, true)))
        }
    }

    /// Any finite value.
    pub fn finite(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(ConfigError::out_of_range(self.file, &self.key(key), v, "any finite number"))
        }
    }

    /// A rule that is not a simple interval; `allowed` says it in words.
    pub fn rule(&self, key: &str, ok: bool, v: impl ToString, allowed: &str) -> Result<(), ConfigError> {
        if ok {
            Ok(())
        } else {
            Err(ConfigError::out_of_range(self.file, &self.key(key), v, allowed))
        }
    }
}

fn range_text(lo: f64, hi: f64, lo_closed: bool) -> String {
    let l = if lo_closed { "<=" } else { "<" };
    match (lo.is_finite(), hi.is_finite()) {
        (true, true) => format!("{lo} {l} value < {hi}"),
        (true, false) => format!("value {} {lo}", if lo_closed { ">=" } else { ">" }),
        (false, true) => format!("value < {hi}"),
        (false, false) => "any finite number".to_string(),
    }
}
