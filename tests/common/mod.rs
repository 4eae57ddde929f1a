//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use wnoffset::mesh::{LoadOptions, Normalization, TriMesh, load_mesh};
use wnoffset::offset::{CancelToken, NoProgress, OffsetParams, offset};

/// The shared test data folder; a missing folder is a setup error, not a skip.
pub fn data_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    assert!(
        dir.join("MANIFEST.md").is_file(),
        "test data not found at {} (expected the shared data checkout next to the repository)",
        dir.display()
    );
    dir
}

/// The gallery models every field and offset test runs on.
pub const GALLERY: [&str; 6] = [
    "gallery/libigl-tutorial-data__fandisk.off",
    "gallery/avaxman-DirectionalFields-school__joint.off",
    "gallery/NH-Rep__00000006.obj",
    "gallery/NH-Rep__00007974_5.obj",
    "gallery/trimesh__groups.obj",
    "gallery/OCCT__sh2.stl",
];

/// Loads a data file (relative to the data folder) and scales it so its major axis is 1.
pub fn load_unit(rel: &str) -> TriMesh {
    let path = data_dir().join(rel);
    let loaded = load_mesh(&path, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut mesh = loaded.mesh;
    Normalization::from_mesh(&mesh).apply(&mut mesh);
    mesh
}

/// Offsets `mesh` to the end, checks that connectivity is kept and no coordinate
/// is NaN, and prints steps, LM iterations, measured distances and the target.
pub fn run_offset(mesh: &TriMesh, params: &OffsetParams) -> TriMesh {
    let (out, report) = offset(mesh, params, &mut NoProgress, &CancelToken::new()).unwrap();
    assert_eq!(out.faces, mesh.faces, "connectivity must be kept");
    assert!(out.positions.iter().all(|p| p.is_finite()));
    eprintln!(
        "{} steps, iterations {:?}, measured {:?}, target {}",
        report.steps.len(),
        report
            .steps
            .iter()
            .map(|s| s.iterations)
            .collect::<Vec<_>>(),
        report.measured,
        report.target
    );
    out
}

/// The `wnoffset` binary, ready for arguments.
pub fn wnoffset_cli() -> std::process::Command {
    // `option_env!`: test files that never call this also build without the
    // `cli` feature, when Cargo builds no `wnoffset` binary.
    let Some(bin) = option_env!("CARGO_BIN_EXE_wnoffset") else {
        panic!("the wnoffset binary is not built: enable the `cli` feature");
    };
    std::process::Command::new(bin)
}

/// Runs `cmd`, which must succeed; its standard output.
pub fn run_ok(cmd: &mut std::process::Command) -> String {
    let out = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}
