//! Order statistics and histograms of a list of values.

use serde::Serialize;

/// Order statistics of a list of values (same unit as the values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Number of values.
    pub count: usize,
    /// Smallest value.
    pub min: f64,
    /// 5th percentile.
    pub p05: f64,
    /// Median (50th percentile).
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest value.
    pub max: f64,
    /// Arithmetic mean.
    pub mean: f64,
}

impl Summary {
    /// Statistics of `values` (NaNs are dropped); `None` when none are left.
    /// Percentiles interpolate linearly between order statistics.
    pub fn of(values: &[f64]) -> Option<Summary> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_unstable_by(f64::total_cmp);
        Some(Summary {
            count: v.len(),
            min: v[0],
            p05: percentile_sorted(&v, 5.0),
            median: percentile_sorted(&v, 50.0),
            p95: percentile_sorted(&v, 95.0),
            max: v[v.len() - 1],
            mean: v.iter().sum::<f64>() / v.len() as f64,
        })
    }

    /// Every statistic divided by `d` (e.g. distances relative to a target).
    pub fn scaled(&self, d: f64) -> Summary {
        Summary {
            count: self.count,
            min: self.min / d,
            p05: self.p05 / d,
            median: self.median / d,
            p95: self.p95 / d,
            max: self.max / d,
            mean: self.mean / d,
        }
    }
}

/// The `p`-th percentile (0..=100) of ascending `sorted`, interpolated
/// linearly between neighbours; NaN for an empty slice.
pub fn percentile_sorted(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let x = (p.clamp(0.0, 100.0) / 100.0) * (n - 1) as f64;
            let i = (x.floor() as usize).min(n - 2);
            let t = x - i as f64;
            sorted[i] + t * (sorted[i + 1] - sorted[i])
        }
    }
}

/// Counts of values in equal bins over `[lo, hi]`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Histogram {
    /// Lower end of the first bin.
    pub lo: f64,
    /// Upper end of the last bin.
    pub hi: f64,
    /// Number of values per bin; bin `i` covers `lo + i w .. lo + (i + 1) w`,
    /// `w = (hi - lo) / counts.len()`; values outside `[lo, hi]` go to the end bins.
    pub counts: Vec<usize>,
}

impl Histogram {
    /// Bins `values` (NaNs dropped) into `bins` equal bins over `[lo, hi]`
    /// (at least one bin; an empty or inverted range is widened around `lo`).
    pub fn new(values: &[f64], lo: f64, hi: f64, bins: usize) -> Histogram {
        let bins = bins.max(1);
        let (lo, hi) = if hi > lo && (hi - lo).is_finite() {
            (lo, hi)
        } else {
            // All values equal (e.g. an identical mesh): a small range around them.
            let pad = (lo.abs() * 1e-6).max(1e-12);
            (lo - pad, lo + pad)
        };
        let mut counts = vec![0usize; bins];
        let w = (hi - lo) / bins as f64;
        for &x in values.iter().filter(|x| !x.is_nan()) {
            let i = ((x - lo) / w).floor();
            let i = if i < 0.0 {
                0
            } else {
                (i as usize).min(bins - 1)
            };
            counts[i] += 1;
        }
        Histogram { lo, hi, counts }
    }

    /// Width of one bin.
    pub fn bin_width(&self) -> f64 {
        (self.hi - self.lo) / self.counts.len().max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_bins() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        let s = Summary::of(&v).unwrap();
        assert_eq!(
            (s.min, s.p05, s.median, s.p95, s.max),
            (0., 5., 50., 95., 100.)
        );
        let h = Histogram::new(&v, 0.0, 100.0, 10);
        assert_eq!(h.counts.iter().sum::<usize>(), 101);
        assert_eq!(h.counts[9], 11);
        assert!(Summary::of(&[f64::NAN]).is_none());
        assert_eq!(
            Histogram::new(&[0.0, 0.0], 0.0, 0.0, 4)
                .counts
                .iter()
                .sum::<usize>(),
            2
        );
    }
}
