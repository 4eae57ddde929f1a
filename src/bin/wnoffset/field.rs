//! `wnoffset field`: the smoothed winding number at points from a file.

use crate::{FieldArgs, build_field, load};
use anyhow::{Context, Result, bail};
use glam::DVec3;
use std::io::{BufWriter, Write};
use std::path::Path;

fn read_points(path: &Path) -> Result<Vec<DVec3>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading points from {}", path.display()))?;
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let nums: Vec<f64> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|t| !t.is_empty())
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| {
                format!(
                    "{}:{}: expected three numbers `x y z`",
                    path.display(),
                    i + 1
                )
            })?;
        if nums.len() != 3 || nums.iter().any(|x| !x.is_finite()) {
            bail!(
                "{}:{}: expected three finite numbers `x y z`, got `{line}`",
                path.display(),
                i + 1
            );
        }
        points.push(DVec3::new(nums[0], nums[1], nums[2]));
    }
    Ok(points)
}

/// Runs `wnoffset field`.
pub fn field(a: &FieldArgs) -> Result<()> {
    let points = read_points(&a.points)?;
    let loaded = if a.quiet {
        crate::load_with(&a.mesh, &a.load.options(), &|_: &str| {})?
    } else {
        load(&a.mesh, &a.load.options())?
    };
    let field = build_field(&loaded, &a.sigma)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    if a.gradient {
        for s in field.samples(&points) {
            writeln!(
                out,
                "{} {} {} {}",
                s.value, s.gradient.x, s.gradient.y, s.gradient.z
            )?;
        }
    } else {
        for w in field.values(&points) {
            writeln!(out, "{w}")?;
        }
    }
    out.flush()?;
    Ok(())
}
