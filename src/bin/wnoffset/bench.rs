//! `wnoffset bench`: throughput figures (benchmarks, not tests).

use crate::{BenchFieldArgs, build_field, load};
use anyhow::Result;
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;
use wnoffset::field::{ReferenceOptions, reference_value};

/// Runs `wnoffset bench field`.
pub fn bench_field(a: &BenchFieldArgs) -> Result<()> {
    let loaded = load(&a.mesh, &a.load.options())?;
    let mesh = &loaded.mesh;
    let sigma = a.sigma.absolute(mesh.major_axis());
    let t = Instant::now();
    let field = build_field(&loaded, &a.sigma)?;
    let build = t.elapsed().as_secs_f64();
    let points: Vec<DVec3> = (0..mesh.num_faces())
        .map(|f| mesh.face_centroid(f))
        .collect();
    let mut times = Vec::new();
    let mut values = Vec::new();
    let cpu = || -> f64 {
        let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
        let f: Vec<&str> = s
            .rsplit(')')
            .next()
            .unwrap_or("")
            .split_whitespace()
            .collect();
        (f[11].parse::<f64>().unwrap_or(0.0) + f[12].parse::<f64>().unwrap_or(0.0)) / 100.0
    };
    let c0 = cpu();
    for _ in 0..a.repeat.max(1) {
        let t = Instant::now();
        values = field.values(&points);
        times.push(t.elapsed().as_secs_f64());
    }
    println!(
        "cpu_us_per_query {:.2}",
        (cpu() - c0) * 1e6 / (points.len() * a.repeat.max(1)) as f64
    );
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let stride = (points.len() / a.check.max(1)).max(1);
    let checked: Vec<usize> = (0..points.len()).step_by(stride).collect();
    let max_err = checked
        .par_iter()
        .map(|&i| {
            (values[i] - reference_value(mesh, sigma, points[i], ReferenceOptions::default())).abs()
        })
        .reduce(|| 0.0, f64::max);
    println!(
        "mesh            {} ({} vertices, {} faces)",
        a.mesh.display(),
        mesh.num_vertices(),
        mesh.num_faces()
    );
    println!(
        "sigma           {sigma:.6e} model units ({} of the major axis)",
        sigma / mesh.major_axis()
    );
    println!("threads         {}", rayon::current_num_threads());
    println!("build           {:.3} s", build);
    println!(
        "evaluation      median {:.3} s over {} runs (min {:.3}, max {:.3})",
        median,
        times.len(),
        times[0],
        times[times.len() - 1]
    );
    println!(
        "throughput      {:.0} evaluations/s",
        points.len() as f64 / median
    );
    println!(
        "max |W - ref|   {:.3e} over {} barycentres",
        max_err,
        checked.len()
    );
    Ok(())
}
