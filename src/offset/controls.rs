//! Per-part and per-patch control of a run (the paper: "one can fix a few
//! parts"): a target distance per group of faces, reached through the
//! per-sample expected offsets `o_i`, and groups whose vertices do not move.

use std::collections::{BTreeMap, BTreeSet};

use super::params::Distance;

/// Distances and fixed groups of a run, over a per-face group id (part or patch ids).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Controls {
    /// Group id of every face; required when `distances` or `fixed` is not empty.
    pub groups: Option<Vec<u32>>,
    /// Target distance per group; groups not listed use the run's distance.
    pub distances: BTreeMap<u32, Distance>,
    /// Groups whose vertices keep their input positions exactly.
    pub fixed: BTreeSet<u32>,
}

impl Controls {
    /// Whether the run is controlled per group at all.
    pub fn is_active(&self) -> bool {
        !self.distances.is_empty() || !self.fixed.is_empty()
    }

    /// Checks the controls against a mesh with `num_faces` faces; the message
    /// says what is wrong.
    pub fn validate(&self, num_faces: usize) -> Result<(), String> {
        if !self.is_active() {
            return Ok(());
        }
        let Some(groups) = &self.groups else {
            return Err(
                "per-part distances and fixed parts need part or patch ids on the faces".into(),
            );
        };
        if groups.len() != num_faces {
            return Err(format!("{} group ids for {num_faces} faces", groups.len()));
        }
        let present: BTreeSet<u32> = groups.iter().copied().collect();
        let listed = self.distances.keys().chain(&self.fixed);
        if let Some(bad) = listed.clone().find(|id| !present.contains(id)) {
            return Err(format!(
                "id {bad} names no faces (ids present: {})",
                present
                    .iter()
                    .map(u32::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        if let Some(both) = self.fixed.iter().find(|id| self.distances.contains_key(id)) {
            return Err(format!("id {both} is both fixed and given a distance"));
        }
        Ok(())
    }
}

/// Parses a distance map: one `id distance` pair per line (distance as for
/// `--distance`: model units or `2%`); `#` starts a comment, blank lines are skipped.
pub fn parse_distance_map(text: &str) -> Result<BTreeMap<u32, Distance>, String> {
    let mut out = BTreeMap::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let at = |msg: String| format!("line {}: {msg}", i + 1);
        let mut tokens = line.split_whitespace();
        let (Some(id), Some(d), None) = (tokens.next(), tokens.next(), tokens.next()) else {
            return Err(at(format!("expected `id distance`, found {line:?}")));
        };
        let id: u32 = id
            .parse()
            .map_err(|_| at(format!("{id:?} is not a non-negative integer id")))?;
        let d = Distance::parse(d).map_err(at)?;
        if out.insert(id, d).is_some() {
            return Err(at(format!("id {id} appears twice")));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_distance_maps_and_names_bad_lines() {
        let m = parse_distance_map("# parts\n3 0.5\n\n7 -2%  # inward\n").unwrap();
        assert_eq!(m[&3], Distance::Absolute(0.5));
        assert_eq!(m[&7], Distance::Relative(-0.02));
        assert!(parse_distance_map("3").unwrap_err().contains("line 1"));
        assert!(
            parse_distance_map("1 2\nx 2")
                .unwrap_err()
                .contains("line 2")
        );
        assert!(
            parse_distance_map("1 2\n1 3")
                .unwrap_err()
                .contains("twice")
        );
        assert!(
            parse_distance_map("1 abc")
                .unwrap_err()
                .contains("not a distance")
        );
    }

    #[test]
    fn validation_names_the_problem() {
        let mut c = Controls {
            groups: Some(vec![0, 0, 1]),
            ..Controls::default()
        };
        assert!(c.validate(3).is_ok());
        c.fixed.insert(2);
        assert!(c.validate(3).unwrap_err().contains("id 2 names no faces"));
        c.fixed = [1].into();
        c.distances.insert(1, Distance::Absolute(1.0));
        assert!(c.validate(3).unwrap_err().contains("both fixed"));
        c.groups = None;
        assert!(c.validate(3).is_err());
    }
}
