//! Criterion benchmarks of the smoothed winding number: BVH build, and W at
//! every face barycentre of a model (sigma = 0.005 of the major axis): the
//! bundled nut always, fandisk and joint when the shared data
//! (`../shared/data`, or `WNOFFSET_SHARED_DATA`) is there.

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use std::hint::black_box;
use std::path::Path;
use wnoffset::field::{FieldOptions, SmoothedWindingNumber};
use wnoffset::mesh::{LoadOptions, Normalization, TriMesh, load_mesh};

/// The model `name` from `assets/` or the shared gallery, scaled to a unit
/// major axis; `None` (with a message) when it is not there.
fn model(name: &str) -> Option<TriMesh> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let shared = std::env::var_os("WNOFFSET_SHARED_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| repo.join("../shared/data"));
    let Some(path) = [
        repo.join("assets").join(name),
        shared.join("gallery").join(name),
    ]
    .into_iter()
    .find(|p| p.is_file()) else {
        eprintln!("skipped: {name} (no ../shared/data)");
        return None;
    };
    let mut mesh = match load_mesh(&path, &LoadOptions::default()) {
        Ok(l) => l.mesh,
        Err(e) => panic!("{}: {e}", path.display()),
    };
    Normalization::from_mesh(&mesh).apply(&mut mesh);
    Some(mesh)
}

fn field(c: &mut Criterion) {
    let mut group = c.benchmark_group("field");
    group.sample_size(10);
    for name in [
        "NH-Rep__00000006.obj",
        "libigl-tutorial-data__fandisk.off",
        "avaxman-DirectionalFields-school__joint.off",
    ] {
        let Some(mesh) = model(name) else {
            continue;
        };
        let points: Vec<DVec3> = (0..mesh.num_faces())
            .map(|f| mesh.face_centroid(f))
            .collect();
        let label = format!(
            "{} ({} faces)",
            name.split("__").nth(1).unwrap_or(name),
            mesh.num_faces()
        );
        group.bench_function(format!("build/{label}"), |b| {
            b.iter(|| SmoothedWindingNumber::new(black_box(&mesh), 0.005, FieldOptions::default()))
        });
        let f = match SmoothedWindingNumber::new(&mesh, 0.005, FieldOptions::default()) {
            Ok(f) => f,
            Err(e) => panic!("{e}"),
        };
        group.bench_function(format!("values at barycentres/{label}"), |b| {
            b.iter(|| f.values(black_box(&points)))
        });
        group.bench_function(format!("values+gradients at barycentres/{label}"), |b| {
            b.iter(|| f.samples(black_box(&points)))
        });
    }
    group.finish();
}

criterion_group!(benches, field);
criterion_main!(benches);
