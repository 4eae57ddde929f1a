//! Criterion benchmarks of the smoothed winding number: BVH build, and W at
//! every face barycentre of a gallery model (sigma = 0.005 of the major axis).

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use std::hint::black_box;
use std::path::Path;
use wnoffset::field::{FieldOptions, SmoothedWindingNumber};
use wnoffset::mesh::{LoadOptions, Normalization, TriMesh, load_mesh};

fn gallery(name: &str) -> TriMesh {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/gallery")
        .join(name);
    let mut mesh = match load_mesh(&path, &LoadOptions::default()) {
        Ok(l) => l.mesh,
        Err(e) => panic!("benchmark data missing: {e}"),
    };
    Normalization::from_mesh(&mesh).apply(&mut mesh);
    mesh
}

fn field(c: &mut Criterion) {
    let mut group = c.benchmark_group("field");
    group.sample_size(10);
    for name in [
        "libigl-tutorial-data__fandisk.off",
        "avaxman-DirectionalFields-school__joint.off",
    ] {
        let mesh = gallery(name);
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
