//! Extra IPOPT options (`--ipopt key=value`): parsed, typed, passed verbatim.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::IpoptError;

/// The value of an extra IPOPT option.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OptionValue {
    /// An integer option, e.g. `max_iter`.
    Int(i32),
    /// A numeric option, e.g. `tol`.
    Num(f64),
    /// A string option, e.g. `mu_strategy`.
    Str(String),
}

impl fmt::Display for OptionValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OptionValue::Int(v) => write!(f, "{v}"),
            OptionValue::Num(v) => write!(f, "{v:e}"),
            OptionValue::Str(v) => f.write_str(v),
        }
    }
}

/// One extra IPOPT option, passed to IPOPT verbatim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IpoptOption {
    /// IPOPT's option name, e.g. `mu_strategy`.
    pub key: String,
    /// The option's value.
    pub value: OptionValue,
}

impl IpoptOption {
    /// Parses `key=value` (whitespace around either is trimmed). The value is
    /// an [`OptionValue::Int`] if it parses as `i32`, else an
    /// [`OptionValue::Num`] if it parses as a finite `f64`, else an
    /// [`OptionValue::Str`].
    ///
    /// # Errors
    /// [`IpoptError::MalformedOption`] naming the text if there is no `=`,
    /// or the key or the value is empty.
    pub fn parse(text: &str) -> Result<Self, IpoptError> {
        let malformed = |reason| IpoptError::MalformedOption {
            text: text.to_owned(),
            reason,
        };
        let (key, value) = text
            .split_once('=')
            .ok_or_else(|| malformed("expected key=value"))?;
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() {
            return Err(malformed("empty key"));
        }
        if value.is_empty() {
            return Err(malformed("empty value"));
        }
        let value = if let Ok(v) = value.parse::<i32>() {
            OptionValue::Int(v)
        } else if let Some(v) = value.parse::<f64>().ok().filter(|v| v.is_finite()) {
            OptionValue::Num(v)
        } else {
            OptionValue::Str(value.to_owned())
        };
        Ok(Self {
            key: key.to_owned(),
            value,
        })
    }
}

impl FromStr for IpoptOption {
    type Err = IpoptError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        Self::parse(text)
    }
}

impl fmt::Display for IpoptOption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.key, self.value)
    }
}
