//! Shortest exact decimal text for f64, shared by the text writers.

use std::io::Write;

/// Writes `x` with the fewest digits that parse back to exactly `x`.
///
/// Rust's `{}` already prints the shortest round-trip digits but never uses an
/// exponent, so tiny or huge values would print hundreds of digits; those use
/// `{:e}` instead, which every OBJ/PLY/OFF reader (strtod) accepts.
pub(crate) fn write_f64<W: Write>(w: &mut W, x: f64) -> std::io::Result<()> {
    let a = x.abs();
    if x == 0.0 || (1e-5..1e16).contains(&a) || !x.is_finite() {
        write!(w, "{x}")
    } else {
        write!(w, "{x:e}")
    }
}
