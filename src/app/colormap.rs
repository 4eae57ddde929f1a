//! Colour maps for per-vertex values and the slice (from `colorous`), and
//! the values the offset can be coloured by.

use serde::{Deserialize, Serialize};

/// A colour map the user can pick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ColorMap {
    /// Perceptually uniform, dark blue to yellow.
    #[default]
    Viridis,
    /// High-contrast rainbow.
    Turbo,
    /// Diverging red - white - blue: for values about a centre (distance over target about 1).
    RedBlue,
    /// Perceptually uniform and colour-blind safe.
    Cividis,
}

impl ColorMap {
    /// Every map, in menu order.
    pub const ALL: [ColorMap; 4] = [
        ColorMap::Viridis,
        ColorMap::Turbo,
        ColorMap::RedBlue,
        ColorMap::Cividis,
    ];

    /// Its name in menus.
    pub fn name(self) -> &'static str {
        match self {
            ColorMap::Viridis => "viridis",
            ColorMap::Turbo => "turbo",
            ColorMap::RedBlue => "red-blue",
            ColorMap::Cividis => "cividis",
        }
    }

    fn gradient(self) -> colorous::Gradient {
        match self {
            ColorMap::Viridis => colorous::VIRIDIS,
            ColorMap::Turbo => colorous::TURBO,
            ColorMap::RedBlue => colorous::RED_BLUE,
            ColorMap::Cividis => colorous::CIVIDIS,
        }
    }

    /// The colour at `t` in `[0, 1]` (clamped), RGBA8.
    pub fn rgba8(self, t: f64) -> [u8; 4] {
        let t = if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let c = self.gradient().eval_continuous(t);
        [c.r, c.g, c.b, 255]
    }

    /// The colour at `t` in `[0, 1]` (clamped), linear floats for the viewport.
    pub fn rgba(self, t: f64) -> [f32; 4] {
        let [r, g, b, a] = self.rgba8(t);
        [r, g, b, a].map(|c| c as f32 / 255.0)
    }
}

/// The per-vertex value the offset is coloured by.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ColorBy {
    /// The mesh's own colour (or its patches).
    #[default]
    Mesh,
    /// Signed distance to the input over the target distance.
    DistanceOverTarget,
    /// At feature vertices, the largest dihedral change of their feature edges, degrees.
    DihedralDeviation,
    /// The input's smoothed winding number at the offset's vertices.
    InputField,
}

impl ColorBy {
    /// Every choice, in menu order.
    pub const ALL: [ColorBy; 4] = [
        ColorBy::Mesh,
        ColorBy::DistanceOverTarget,
        ColorBy::DihedralDeviation,
        ColorBy::InputField,
    ];

    /// Its name in menus and on the colour bar.
    pub fn name(self) -> &'static str {
        match self {
            ColorBy::Mesh => "mesh colour",
            ColorBy::DistanceOverTarget => "distance / target",
            ColorBy::DihedralDeviation => "dihedral change at features (deg)",
            ColorBy::InputField => "W of the input",
        }
    }
}

/// The range a colour bar spans for `values` (NaN for vertices without a
/// value): their 1st to 99th percentile, so that a few outliers do not wash
/// out the rest; `None` without finite values.
pub fn value_range(values: &[f64]) -> Option<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let (lo, hi) = (at(0.01), at(0.99));
    Some(if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, hi + 0.5)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_run_from_their_first_to_their_last_colour() {
        for map in ColorMap::ALL {
            assert_ne!(map.rgba8(0.0), map.rgba8(1.0), "{}", map.name());
            assert_eq!(map.rgba8(-1.0), map.rgba8(0.0));
            assert_eq!(map.rgba8(2.0), map.rgba8(1.0));
            assert_eq!(map.rgba8(f64::NAN), map.rgba8(0.0));
        }
    }

    #[test]
    fn the_range_leaves_outliers_out() {
        let mut values: Vec<f64> = (0..1000).map(|i| 1.0 + i as f64 * 1e-4).collect();
        values.extend([f64::NAN, 50.0]);
        let (lo, hi) = value_range(&values).unwrap();
        assert!((lo - 1.01e0).abs() < 0.01 && hi < 1.2, "{lo} .. {hi}");
        assert_eq!(value_range(&[f64::NAN]), None);
        assert_eq!(value_range(&[2.0, 2.0]), Some((1.5, 2.5)));
    }
}
