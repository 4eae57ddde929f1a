//! Pass/fail bounds on a metrics report, so that `wnoffset check --require`
//! can gate a pipeline: each requirement names one measured figure, a
//! comparison and a bound, e.g. `dihedral_mean<1` or `p05>=0.98`.

use super::report::{MeshCheckReport, MetricsReport};
use serde::Serialize;
use std::fmt;

/// A figure of a metrics report that a requirement can bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Figure {
    /// Faces of the output that cross another face (count).
    SelfIntersections,
    /// Faces whose normal turned by more than 90 degrees (count).
    Flipped,
    /// Mean dihedral deviation over the feature edges (degrees).
    DihedralMean,
    /// 95th percentile of the dihedral deviation (degrees).
    DihedralP95,
    /// 5th percentile of the smooth vertices' distance over the target.
    P05,
    /// Median of the smooth vertices' distance over the target.
    Median,
    /// 95th percentile of the smooth vertices' distance over the target.
    P95,
    /// Smallest triangle angle of the output (degrees).
    MinAngle,
}

impl Figure {
    /// Every figure with the name it is written with.
    pub const ALL: [(&'static str, Figure); 8] = [
        ("self_intersections", Figure::SelfIntersections),
        ("flipped", Figure::Flipped),
        ("dihedral_mean", Figure::DihedralMean),
        ("dihedral_p95", Figure::DihedralP95),
        ("p05", Figure::P05),
        ("median", Figure::Median),
        ("p95", Figure::P95),
        ("min_angle", Figure::MinAngle),
    ];

    /// The name the figure is written with.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, f)| *f == self)
            .map_or("?", |(n, _)| n)
    }

    /// The figure in an offset's report; `None` when it was not measured
    /// (the distances need a target).
    pub fn of_offset(self, r: &MetricsReport) -> Option<f64> {
        let relative = r.distance.smooth.relative.as_ref();
        match self {
            Figure::SelfIntersections => Some(r.self_intersections.num_faces as f64),
            Figure::Flipped => Some(r.flipped_faces.count as f64),
            Figure::DihedralMean => Some(r.dihedral.mean_deg),
            Figure::DihedralP95 => Some(r.dihedral.p95_deg),
            Figure::P05 => relative.map(|s| s.p05),
            Figure::Median => relative.map(|s| s.median),
            Figure::P95 => relative.map(|s| s.p95),
            Figure::MinAngle => Some(r.output_quality.min_angle_deg),
        }
    }

    /// Where the figure lies in the JSON of a [`MetricsReport`] (a JSON
    /// pointer, relative to the report): what [`Figure::of_offset`] reads,
    /// for reading it back from a report written earlier.
    pub fn report_pointer(self) -> &'static str {
        match self {
            Figure::SelfIntersections => "/self_intersections/num_faces",
            Figure::Flipped => "/flipped_faces/count",
            Figure::DihedralMean => "/dihedral/mean_deg",
            Figure::DihedralP95 => "/dihedral/p95_deg",
            Figure::P05 => "/distance/smooth/relative/p05",
            Figure::Median => "/distance/smooth/relative/median",
            Figure::P95 => "/distance/smooth/relative/p95",
            Figure::MinAngle => "/output_quality/min_angle_deg",
        }
    }

    /// The figure in a single mesh's report (self-intersections and angles
    /// only; the rest compare an offset with its input).
    pub fn of_mesh(self, r: &MeshCheckReport) -> Option<f64> {
        match self {
            Figure::SelfIntersections => Some(r.self_intersections.num_faces as f64),
            Figure::MinAngle => Some(r.quality.min_angle_deg),
            _ => None,
        }
    }
}

/// How a figure is compared with its bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Comparison {
    /// `<`
    Less,
    /// `<=`
    AtMost,
    /// `>`
    Greater,
    /// `>=`
    AtLeast,
    /// `==` (or `=`)
    Equal,
}

impl Comparison {
    fn holds(self, value: f64, bound: f64) -> bool {
        match self {
            Comparison::Less => value < bound,
            Comparison::AtMost => value <= bound,
            Comparison::Greater => value > bound,
            Comparison::AtLeast => value >= bound,
            Comparison::Equal => value == bound,
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Comparison::Less => "<",
            Comparison::AtMost => "<=",
            Comparison::Greater => ">",
            Comparison::AtLeast => ">=",
            Comparison::Equal => "==",
        }
    }
}

/// One bound: `figure comparison bound`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Requirement {
    /// What is bounded.
    pub figure: Figure,
    /// How.
    pub comparison: Comparison,
    /// The bound, in the figure's units.
    pub bound: f64,
}

impl fmt::Display for Requirement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}{}{}",
            self.figure.name(),
            self.comparison.symbol(),
            self.bound
        )
    }
}

/// Why a requirement could not be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RequirementError {
    /// No comparison operator in the text.
    #[error(
        "requirement {0:?} has no comparison; write e.g. `dihedral_mean<1` or `p05>=0.98` (operators < <= > >= ==)"
    )]
    NoComparison(String),
    /// The name is not a known figure.
    #[error("requirement {text:?}: unknown figure {name:?}; known: {known}")]
    UnknownFigure {
        /// The whole requirement.
        text: String,
        /// The name given.
        name: String,
        /// The names accepted.
        known: String,
    },
    /// The bound is not a finite number.
    #[error("requirement {text:?}: the bound {bound:?} is not a finite number")]
    BadBound {
        /// The whole requirement.
        text: String,
        /// The bound given.
        bound: String,
    },
}

/// The five targets of docs/RESULTS.md: no self-intersecting or flipped
/// face, dihedral mean under 1 degree, smooth distance p05..p95 within 2% of
/// the target, min angle of 10 degrees or more.
pub const TARGETS: &str =
    "self_intersections==0,flipped==0,dihedral_mean<1,p05>=0.98,p95<=1.02,min_angle>=10";

impl Requirement {
    /// Reads a comma-separated list of requirements (`targets` stands for
    /// [`TARGETS`]).
    pub fn parse_list(text: &str) -> Result<Vec<Requirement>, RequirementError> {
        let mut out = Vec::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            if part.eq_ignore_ascii_case("targets") {
                out.extend(Self::parse_list(TARGETS)?);
            } else {
                out.push(part.parse()?);
            }
        }
        Ok(out)
    }

    /// Whether `value` (`None`: not measured) meets the requirement.
    pub fn check(&self, value: Option<f64>) -> Verdict {
        Verdict {
            requirement: *self,
            value,
            met: value.is_some_and(|v| self.comparison.holds(v, self.bound)),
        }
    }
}

impl std::str::FromStr for Requirement {
    type Err = RequirementError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let text = text.trim();
        let at = text
            .find(['<', '>', '='])
            .ok_or_else(|| RequirementError::NoComparison(text.to_string()))?;
        let (name, rest) = text.split_at(at);
        let (comparison, bound) = [
            ("<=", Comparison::AtMost),
            (">=", Comparison::AtLeast),
            ("==", Comparison::Equal),
            ("<", Comparison::Less),
            (">", Comparison::Greater),
            ("=", Comparison::Equal),
        ]
        .into_iter()
        .find_map(|(symbol, c)| rest.strip_prefix(symbol).map(|b| (c, b)))
        .ok_or_else(|| RequirementError::NoComparison(text.to_string()))?;
        let name = name.trim().replace('-', "_").to_ascii_lowercase();
        let figure = Figure::ALL
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, f)| *f)
            .ok_or_else(|| RequirementError::UnknownFigure {
                text: text.to_string(),
                name: name.clone(),
                known: Figure::ALL.map(|(n, _)| n).join(", "),
            })?;
        let bound = bound
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|b| b.is_finite())
            .ok_or_else(|| RequirementError::BadBound {
                text: text.to_string(),
                bound: bound.trim().to_string(),
            })?;
        Ok(Requirement {
            figure,
            comparison,
            bound,
        })
    }
}

/// A requirement against what was measured.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Verdict {
    /// The requirement.
    pub requirement: Requirement,
    /// The measured figure; `None` when the report does not have it.
    pub value: Option<f64>,
    /// Whether it was met (never when not measured).
    pub met: bool,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let status = if self.met { "met" } else { "MISSED" };
        match self.value {
            Some(v) => write!(f, "{status}: {} (measured {v:.6})", self.requirement),
            None => write!(
                f,
                "{status}: {} (not measured: the distances need an OUTPUT and --target, the rest an OUTPUT)",
                self.requirement
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requirements_parse_and_compare() {
        let list = Requirement::parse_list("dihedral_mean<1, p05>=0.98,flipped==0").unwrap();
        assert_eq!(list.len(), 3);
        assert_eq!(list[0].figure, Figure::DihedralMean);
        assert_eq!(list[1].comparison, Comparison::AtLeast);
        assert!(list[0].check(Some(0.5)).met);
        assert!(!list[0].check(Some(1.0)).met);
        assert!(list[1].check(Some(0.98)).met);
        assert!(!list[2].check(Some(1.0)).met);
        assert!(!list[2].check(None).met);
        assert_eq!(Requirement::parse_list("targets").unwrap().len(), 6);
        assert_eq!(list[0].to_string(), "dihedral_mean<1");
    }

    /// Every figure's JSON pointer reads back, from the report's JSON, the
    /// value `of_offset` takes from the report: on a box grown by 2% of its
    /// size about its centre, measured against a target of 1%.
    #[test]
    fn report_pointers_read_back_what_of_offset_reads() {
        use crate::metrics::{MetricsOptions, compute_report};
        let input = crate::mesh::box_mesh(glam::DVec3::ZERO, glam::DVec3::new(1.0, 0.8, 0.6), 4);
        let mut output = input.clone();
        let centre = glam::DVec3::new(0.5, 0.4, 0.3);
        for p in &mut output.positions {
            *p = centre + (*p - centre) * 1.02;
        }
        let options = MetricsOptions {
            target: Some(0.01),
            ..MetricsOptions::default()
        };
        let report = compute_report(&input, &output, &options).unwrap();
        let json = serde_json::to_value(&report).unwrap();
        for (name, figure) in Figure::ALL {
            let from_json = json
                .pointer(figure.report_pointer())
                .and_then(serde_json::Value::as_f64);
            assert!(
                from_json.is_some(),
                "{name}: nothing at {}",
                figure.report_pointer()
            );
            assert_eq!(from_json, figure.of_offset(&report), "{name}");
        }
    }

    #[test]
    fn bad_requirements_say_what_is_wrong() {
        assert!(matches!(
            "dihedral_mean 1".parse::<Requirement>(),
            Err(RequirementError::NoComparison(_))
        ));
        assert!(matches!(
            "wobble<1".parse::<Requirement>(),
            Err(RequirementError::UnknownFigure { .. })
        ));
        assert!(matches!(
            "p05>=x".parse::<Requirement>(),
            Err(RequirementError::BadBound { .. })
        ));
        assert!(matches!(
            "p05>=inf".parse::<Requirement>(),
            Err(RequirementError::BadBound { .. })
        ));
    }
}
