//! `wnoffset bench`: throughput figures (benchmarks, not tests).

use crate::offset::offset_input;
use crate::{BenchFieldArgs, BenchPrepareArgs, BenchSolveArgs, build_field_with, load};
use anyhow::Result;
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;
use wnoffset::field::{FieldOptions, ReferenceOptions, reference_value};
use wnoffset::mesh::io::read_mesh;
use wnoffset::mesh::{LoadOptions, prepare};
use wnoffset::offset::{
    CancelToken, Distance, JacobianPattern, LeastSquares, LinearSolver, NoProgress,
    NormalEquations, OffsetParams, Offsetter, Pcg, PcgOptions, Preconditioner, SolveOptions,
    damping_scale,
};

/// Runs `wnoffset bench field`.
pub fn bench_field(a: &BenchFieldArgs) -> Result<()> {
    let loaded = load(&a.mesh, &a.load.options())?;
    let mesh = &loaded.mesh;
    let sigma = a.sigma.absolute(mesh.major_axis());
    let t = Instant::now();
    let mut options = if a.offsetting {
        FieldOptions::offsetting()
    } else {
        FieldOptions::default()
    };
    options.beta = a.beta.unwrap_or(options.beta);
    options.near_sigmas = a.near_sigmas.unwrap_or(options.near_sigmas);
    options.angular_order = a.angular_order.unwrap_or(options.angular_order);
    options.leaf_size = a.leaf_size.unwrap_or(options.leaf_size);
    options.near_expansion_sigmas = a
        .near_expansion_sigmas
        .unwrap_or(options.near_expansion_sigmas);
    let field = build_field_with(&loaded, &a.sigma, options)?;
    let build = t.elapsed().as_secs_f64();
    let points: Vec<DVec3> = (0..mesh.num_faces())
        .map(|f| mesh.face_centroid(f) + mesh.face_normal(f) * (a.lift * sigma))
        .collect();
    let cpu0 = process_cpu_seconds();
    let (values, times) = timed(a.repeat, || field.values(&points));
    let cpu = process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    let median = times[times.len() / 2];
    // The rows the Jacobian needs: values with their spatial gradients.
    let (_, sample_times) = timed(a.repeat, || field.samples(&points));
    let sample_median = sample_times[sample_times.len() / 2];
    let stride = (points.len() / a.check.max(1)).max(1);
    let checked: Vec<usize> = (0..points.len()).step_by(stride).collect();
    let max_error = |at: &[DVec3], w: &[f64]| {
        at.par_iter()
            .zip(w)
            .map(|(&q, w)| (w - reference_value(mesh, sigma, q, ReferenceOptions::default())).abs())
            .reduce(|| 0.0, f64::max)
    };
    let checked_points: Vec<DVec3> = checked.iter().map(|&i| points[i]).collect();
    let checked_values: Vec<f64> = checked.iter().map(|&i| values[i]).collect();
    let max_err = max_error(&checked_points, &checked_values);
    let off_surface: Vec<DVec3> = if a.off_surface {
        checked
            .iter()
            .flat_map(|&f| {
                let (c, n) = (mesh.face_centroid(f), mesh.face_normal(f));
                [1.0, -1.0, 3.0, -3.0].map(|k| c + n * (k * sigma))
            })
            .collect()
    } else {
        Vec::new()
    };
    let off_err = max_error(&off_surface, &field.values(&off_surface));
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
    println!(
        "field options   {} (beta {}, near {} sigma, angular order {}, leaf {}, near expansions up to {} sigma)",
        if a.offsetting {
            "offsetting"
        } else {
            "default"
        },
        options.beta,
        options.near_sigmas,
        options.angular_order,
        options.leaf_size,
        options.near_expansion_sigmas
    );
    if a.lift != 0.0 {
        println!(
            "points          barycentres moved {} sigma along their normals",
            a.lift
        );
    }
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
        "with gradients  median {:.3} s over {} runs (min {:.3}): {:.0} value-and-gradient evaluations/s",
        sample_median,
        sample_times.len(),
        sample_times[0],
        points.len() as f64 / sample_median
    );
    if let Some(c) = cpu {
        // CPU time is what a loaded machine does not distort.
        println!(
            "cpu time        {:.1} us per evaluation (all threads)",
            c * 1e6 / (points.len() * a.repeat.max(1)) as f64
        );
    }
    println!(
        "max |W - ref|   {:.3e} over {} {}",
        max_err,
        checked.len(),
        if a.lift != 0.0 {
            "of those points"
        } else {
            "barycentres"
        }
    );
    if a.off_surface {
        println!(
            "max |W - ref|   {:.3e} over {} points 1 and 3 sigma off them",
            off_err,
            off_surface.len()
        );
    }
    Ok(())
}

/// The solvers `bench solve` compares, by name.
fn solver_configs(a: &BenchSolveArgs) -> Vec<(String, LinearSolver)> {
    let pcg = |preconditioner, tolerance, warm_start| {
        LinearSolver::Pcg(PcgOptions {
            tolerance,
            max_iterations: a.pcg_max_iterations,
            preconditioner,
            warm_start,
        })
    };
    let mut out = vec![("faer LLT".to_string(), LinearSolver::Cholesky)];
    for &tol in &a.pcg_tolerance {
        out.push((
            format!("PCG Jacobi tol {tol:.0e}"),
            pcg(Preconditioner::Jacobi, tol, false),
        ));
        out.push((
            format!("PCG block tol {tol:.0e}"),
            pcg(Preconditioner::BlockJacobi, tol, false),
        ));
        out.push((
            format!("PCG block warm {tol:.0e}"),
            pcg(Preconditioner::BlockJacobi, tol, true),
        ));
    }
    if !a.only.is_empty() {
        out.retain(|(name, _)| a.only.iter().any(|o| name.contains(o.as_str())));
    }
    out
}

/// Runs `f` `repeat` times (at least once): its last result and the wall
/// times of the runs, sorted.
fn timed<T>(repeat: usize, mut f: impl FnMut() -> T) -> (T, Vec<f64>) {
    let mut run = || {
        let t = Instant::now();
        let out = f();
        (out, t.elapsed().as_secs_f64())
    };
    let (mut last, first) = run();
    let mut times = vec![first];
    for _ in 1..repeat {
        let (out, time) = run();
        last = out;
        times.push(time);
    }
    times.sort_by(f64::total_cmp);
    (last, times)
}

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t.get(t.len() / 2).copied().unwrap_or(f64::NAN)
}

/// `|(J^T J + D) dx + J^T r| / |J^T r|` computed directly (not from CG's recursion).
fn relative_residual(p: &JacobianPattern, jac: &[f64], r: &[f64], d: &[f64], dx: &[f64]) -> f64 {
    let mut g: Vec<f64> = d.iter().zip(dx).map(|(d, x)| d * x).collect();
    let mut b = vec![0.0; p.num_cols];
    for (row, &rr) in r.iter().enumerate().take(p.num_rows()) {
        let span = p.row_ptr[row]..p.row_ptr[row + 1];
        let jdx: f64 = p.cols[span.clone()]
            .iter()
            .zip(&jac[span.clone()])
            .map(|(&c, j)| j * dx[c as usize])
            .sum();
        for k in span {
            g[p.cols[k] as usize] += jac[k] * (jdx + rr);
            b[p.cols[k] as usize] += jac[k] * rr;
        }
    }
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    norm(&g) / norm(&b)
}

/// `m(0) - m(dx)` of `m(dx) = |r + J dx|^2 + dx^T D dx`, directly.
fn model_decrease(p: &JacobianPattern, jac: &[f64], r: &[f64], d: &[f64], dx: &[f64]) -> f64 {
    let mut dec: f64 = -d.iter().zip(dx).map(|(d, x)| d * x * x).sum::<f64>();
    for (row, &rr) in r.iter().enumerate().take(p.num_rows()) {
        let span = p.row_ptr[row]..p.row_ptr[row + 1];
        let jdx: f64 = p.cols[span.clone()]
            .iter()
            .zip(&jac[span])
            .map(|(&c, j)| j * dx[c as usize])
            .sum();
        dec += rr * rr - (rr + jdx).powi(2);
    }
    dec
}

/// Runs `wnoffset bench solve`: the first offset step's damped normal equations
/// on MESH, solved by each solver, then a full step with each.
pub fn bench_solve(a: &BenchSolveArgs) -> Result<()> {
    let loaded = load(&a.mesh, &a.load.options())?;
    // The mesh `wnoffset offset` would offset (prepared when unsuitable).
    let how = crate::offset::Preparing {
        sigma: a.sigma,
        feature_angle: 30.0,
        no_prepare: a.no_prepare,
        bounds: None,
        spin: false,
    };
    let (input, _) = offset_input(&loaded, &a.mesh, &how, &|m: &str| eprintln!("{m}"))?;
    let mesh = &input;
    let params = OffsetParams {
        distance: Distance::parse(&a.distance).map_err(anyhow::Error::msg)?,
        sigma: a.sigma,
        ..OffsetParams::default()
    };
    println!(
        "mesh            {} ({} vertices, {} faces)",
        a.mesh.display(),
        mesh.num_vertices(),
        mesh.num_faces()
    );
    println!("threads         {}", rayon::current_num_threads());
    let run = Offsetter::new(mesh, &params)?;
    let t = Instant::now();
    let Some(mut system) = run.next_system()? else {
        anyhow::bail!("the offset plan has no step (distance 0?)");
    };
    let build = t.elapsed().as_secs_f64();
    let lm_lambda = system.lm_options.lambda;
    // The step's problem over each vertex's free axes, as the solve sees it.
    let (mut problem, start) = system.reduced();
    let pattern = problem.pattern();
    let n = pattern.num_cols;
    let mut r = Vec::new();
    let mut jac = Vec::new();
    let t = Instant::now();
    problem.residuals(&start, &mut r);
    let t_res = t.elapsed().as_secs_f64();
    let t = Instant::now();
    problem.jacobian(&start, &mut jac);
    let t_jac = t.elapsed().as_secs_f64();
    let e0: f64 = r.iter().map(|v| v * v).sum();
    let scale = damping_scale(&pattern, &jac, problem.damping_rows());
    println!(
        "system          {} rows ({} field), {} unknowns, {} Jacobian nonzeros; built in {:.2} s, residuals {:.2} s, Jacobian {:.2} s",
        pattern.num_rows(),
        problem.damping_rows(),
        n,
        pattern.nnz(),
        build,
        t_res,
        t_jac
    );
    println!(
        "start           energy {e0:.6e}, field RMS {:.4e}, damping scale {scale:.4e}",
        problem.field_error_rms(&r).unwrap_or(f64::NAN)
    );
    let lambdas = [lm_lambda, lm_lambda / a.lambda_divisor];
    let repeat = a.repeat.max(1);
    let mut trial = vec![0.0; n];
    let mut r_trial = Vec::new();
    for &lambda in &lambdas {
        let damping = vec![lambda * scale; n];
        println!("\nlambda {lambda:.3e} (damping {:.3e})", lambda * scale);
        println!(
            "  {:<24} {:>10} {:>10} {:>11} {:>7} {:>11} {:>12} {:>9}",
            "solver",
            "setup s",
            "assemble s",
            "solve s",
            "iters",
            "rel. resid",
            "model decr.",
            "gain"
        );
        for (name, solver) in solver_configs(a) {
            let (setup, assemble, times, iters, dx) = match solver {
                LinearSolver::Cholesky => {
                    let t = Instant::now();
                    let mut ne = NormalEquations::new(pattern.clone())?;
                    let setup = t.elapsed().as_secs_f64();
                    let t = Instant::now();
                    ne.assemble(&jac)?;
                    let assemble = t.elapsed().as_secs_f64();
                    let mut times = Vec::new();
                    let mut dx = Vec::new();
                    for _ in 0..repeat {
                        let t = Instant::now();
                        dx = ne.solve(&jac, &r, &damping)?;
                        times.push(t.elapsed().as_secs_f64());
                    }
                    (setup, assemble, times, "-".to_string(), dx)
                }
                LinearSolver::Pcg(o) => {
                    let t = Instant::now();
                    let mut pcg = Pcg::new(pattern.clone())?;
                    let setup = t.elapsed().as_secs_f64();
                    let t = Instant::now();
                    pcg.assemble(&jac)?;
                    let assemble = t.elapsed().as_secs_f64();
                    let mut times = Vec::new();
                    let mut dx = Vec::new();
                    let mut its = 0;
                    for _ in 0..repeat {
                        let t = Instant::now();
                        let (x, rep) = pcg.solve(&jac, &r, &damping, &o)?;
                        times.push(t.elapsed().as_secs_f64());
                        dx = x.to_vec();
                        its = rep.iterations;
                    }
                    (setup, assemble, times, its.to_string(), dx)
                }
            };
            if a.probe && solver == LinearSolver::Cholesky {
                // Is the linear model right near x? Actual energy along t dx vs the model.
                for t in [1e-3, 1e-2, 1e-1] {
                    for ((tr, x), d) in trial.iter_mut().zip(&start).zip(&dx) {
                        *tr = x + t * d;
                    }
                    problem.residuals(&trial, &mut r_trial);
                    let e_t: f64 = r_trial.iter().map(|v| v * v).sum();
                    let scaled: Vec<f64> = dx.iter().map(|d| t * d).collect();
                    let zero = vec![0.0; n];
                    let m_t = e0 - model_decrease(&pattern, &jac, &r, &zero, &scaled);
                    println!(
                        "  probe t {t:.0e}: energy {e_t:.6e}, linear model {m_t:.6e}, |t dx|_max {:.3e}",
                        scaled.iter().fold(0.0f64, |m, v| m.max(v.abs()))
                    );
                }
            }
            let resid = relative_residual(&pattern, &jac, &r, &damping, &dx);
            let pred = model_decrease(&pattern, &jac, &r, &damping, &dx);
            // Actual over predicted decrease: the gain ratio of the step.
            for ((t, x), d) in trial.iter_mut().zip(&start).zip(&dx) {
                *t = x + d;
            }
            problem.residuals(&trial, &mut r_trial);
            let e1: f64 = r_trial.iter().map(|v| v * v).sum();
            println!(
                "  {:<24} {:>10.3} {:>10.3} {:>11.4} {:>7} {:>11.3e} {:>12.4e} {:>9.3}",
                name,
                setup,
                assemble,
                median(times),
                iters,
                resid,
                pred,
                (e0 - e1) / pred
            );
        }
    }
    drop(problem);
    if a.no_step {
        return Ok(());
    }
    println!(
        "\nfull steps (LM) with each solver, from the input (#k: step k; energies of its last iterate)"
    );
    println!(
        "  {:<24} {:>5} {:>4} {:>8} {:>13} {:>11} {:>9} {:>8} {:>8} {:>8} {:>8}",
        "solver",
        "LM it",
        "acc",
        "CG it",
        "final energy",
        "field RMS",
        "converged",
        "step s",
        "solve s",
        "resid s",
        "jac s"
    );
    for (name, solver) in solver_configs(a) {
        let params = OffsetParams {
            solve: SolveOptions {
                linear_solver: Some(solver),
                ..params.solve.clone()
            },
            ..params.clone()
        };
        let mut run = Offsetter::new(mesh, &params)?;
        for k in 1..=a.steps.max(1) {
            let Some(step) = run.step(&mut NoProgress, &CancelToken::new())? else {
                break;
            };
            let s = step.seconds;
            // An accepted iterate changes the energy (a rejected one repeats it).
            let accepted = step.energies.windows(2).filter(|w| w[1] != w[0]).count();
            println!(
                "  {:<24} {:>5} {:>4} {:>8} {:>13.6e} {:>11.4e} {:>9} {:>8.2} {:>8.2} {:>8.2} {:>8.2}",
                format!("{name} #{k}"),
                step.iterations,
                accepted,
                step.linear_iterations,
                step.energies.last().copied().unwrap_or(f64::NAN),
                step.field_rms,
                step.converged,
                s.total,
                s.solve,
                s.residuals,
                s.jacobian
            );
        }
    }
    Ok(())
}

/// Runs `wnoffset bench prepare`: the whole preparation (repairs, then the
/// remeshing) `repeat` times on the mesh as read, nothing written.
pub fn bench_prepare(a: &BenchPrepareArgs) -> Result<()> {
    let (mesh, _) = read_mesh(&a.mesh, &LoadOptions::default())?;
    let options = a.tuning.options(&a.mesh);
    let (mut total, mut repairs, mut remesh) = (Vec::new(), Vec::new(), Vec::new());
    let mut last = None;
    for _ in 0..a.repeat.max(1) {
        let t = Instant::now();
        let prepared = prepare(&mesh, &options)?;
        total.push(t.elapsed().as_secs_f64());
        repairs.push(prepared.report.repair_seconds);
        remesh.push(prepared.report.remesh_seconds);
        last = Some(prepared.report);
    }
    let Some(report) = last else {
        return Ok(());
    };
    let sigma = report.sigma.max(f64::MIN_POSITIVE);
    println!("mesh            {}", a.mesh.display());
    println!(
        "input           {} vertices, {} faces",
        report.input_vertices, report.input_faces
    );
    println!(
        "output          {} vertices, {} faces (target edge {:.3e} = {:.2} sigma, sigma {:.3e})",
        report.output_vertices,
        report.output_faces,
        report.target_edge,
        report.target_edge / sigma,
        report.sigma
    );
    let (lo, hi) = total.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), &t| {
        (lo.min(t), hi.max(t))
    });
    let plural = |n: usize| if n == 1 { "" } else { "s" };
    let threads = rayon::current_num_threads();
    println!(
        "time            median {:.3} s over {} run{} (min {:.3}, max {:.3}; repairs {:.3}, remeshing {:.3}), {} thread{}",
        median(total.clone()),
        total.len(),
        plural(total.len()),
        lo,
        hi,
        median(repairs),
        median(remesh),
        threads,
        plural(threads)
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
