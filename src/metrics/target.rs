//! A distance as users type it: `2%` of the bounding box's major axis, or an
//! absolute length in model units. Shared by `wnoffset check` and the offset
//! commands so both read `--target` the same way.

use super::error::MetricsError;
use serde::Serialize;
use std::fmt;
use std::str::FromStr;

/// A signed offset distance (negative = inward).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetDistance {
    /// Model units.
    Absolute(f64),
    /// A fraction of the bounding box's major axis (`2%` is 0.02).
    RelativeToMajorAxis(f64),
}

impl TargetDistance {
    /// Parses `2%`, `-1.5 %`, `0.05`, `-3e-2`: a finite, non-zero number,
    /// optionally followed by `%` (percent of the major axis).
    pub fn parse(text: &str) -> Result<TargetDistance, MetricsError> {
        let bad = |reason: &str| MetricsError::BadTarget {
            text: text.to_string(),
            reason: reason.to_string(),
        };
        let t = text.trim();
        let (number, percent) = match t.strip_suffix('%') {
            Some(n) => (n.trim_end(), true),
            None => (t, false),
        };
        if number.is_empty() {
            return Err(bad("no number"));
        }
        let value: f64 = number.parse().map_err(|_| bad("not a number"))?;
        if !value.is_finite() {
            return Err(bad("not a finite number"));
        }
        if value == 0.0 {
            return Err(bad("a zero distance is no offset"));
        }
        Ok(if percent {
            TargetDistance::RelativeToMajorAxis(value / 100.0)
        } else {
            TargetDistance::Absolute(value)
        })
    }

    /// The distance in model units for a mesh whose bounding box's major axis
    /// is `major_axis` (model units).
    pub fn resolve(&self, major_axis: f64) -> f64 {
        match *self {
            TargetDistance::Absolute(d) => d,
            TargetDistance::RelativeToMajorAxis(f) => f * major_axis,
        }
    }
}

impl FromStr for TargetDistance {
    type Err = MetricsError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        TargetDistance::parse(s)
    }
}

impl fmt::Display for TargetDistance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            TargetDistance::Absolute(d) => write!(f, "{d}"),
            TargetDistance::RelativeToMajorAxis(r) => write!(f, "{}%", r * 100.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_percent_and_absolute() {
        assert_eq!(
            TargetDistance::parse("2%").unwrap(),
            TargetDistance::RelativeToMajorAxis(0.02)
        );
        let d = TargetDistance::parse(" -1.5 % ").unwrap().resolve(10.0);
        assert!((d + 0.15).abs() < 1e-15, "{d}");
        assert_eq!(
            TargetDistance::parse("0.05").unwrap(),
            TargetDistance::Absolute(0.05)
        );
        for bad in ["", "%", "abc", "0", "0%", "nan", "inf%", "2%%"] {
            assert!(TargetDistance::parse(bad).is_err(), "{bad:?} accepted");
        }
    }
}
