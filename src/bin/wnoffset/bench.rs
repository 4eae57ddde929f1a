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
    let cpu0 = process_cpu_seconds();
    for _ in 0..a.repeat.max(1) {
        let t = Instant::now();
        values = field.values(&points);
        times.push(t.elapsed().as_secs_f64());
    }
    let cpu = process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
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
    if let Some(c) = cpu {
        // CPU time is what a loaded machine does not distort.
        println!(
            "cpu time        {:.1} us per evaluation (all threads)",
            c * 1e6 / (points.len() * a.repeat.max(1)) as f64
        );
    }
    println!(
        "max |W - ref|   {:.3e} over {} barycentres",
        max_err,
        checked.len()
    );
    Ok(())
}

/// User + system CPU seconds of this process so far (Linux `/proc/self/stat`;
/// `None` elsewhere), at the kernel's clock-tick resolution.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th.
    let rest = stat.rsplit(')').next()?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // The USER_HZ of every Linux ABI.
    Some(ticks / 100.0)
}
