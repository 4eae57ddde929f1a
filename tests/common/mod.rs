//! Helpers shared by the integration tests.
#![allow(dead_code)]

use glam::DVec3;
use std::path::{Path, PathBuf};
use wnoffset::mesh::{LoadOptions, Normalization, TriMesh, load_mesh};
use wnoffset::offset::{CancelToken, NoProgress, OffsetParams, offset};

/// The folder of the large CAD meshes: `WNOFFSET_SHARED_DATA` if set, else
/// `../shared/data` next to the repository; `None` when it is absent (a
/// fresh clone), and the tests that need it skip.
pub fn shared_data() -> Option<PathBuf> {
    let dir = std::env::var_os("WNOFFSET_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    dir.join("MANIFEST.md").is_file().then_some(dir)
}

/// A test mesh by its path in the shared data folder (`gallery/...`,
/// `dirty/...`): the copy in the repository's `tests/data` or `assets` when
/// there is one (same file name, sidecars beside it), else the shared file;
/// `None` when neither exists.
pub fn data_file(rel: &str) -> Option<PathBuf> {
    let name = Path::new(rel).file_name()?;
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    ["tests/data", "assets"]
        .iter()
        .map(|dir| repo.join(dir).join(name))
        .find(|p| p.is_file())
        .or_else(|| shared_data().map(|d| d.join(rel)).filter(|p| p.is_file()))
}

/// Says on stderr that a test (or one case of it) is skipped because `rel`
/// is not available.
pub fn skip(rel: &str) {
    // The test harness names each test's thread after the test.
    let test = std::thread::current().name().unwrap_or("?").to_owned();
    eprintln!(
        "skipped in {test}: {rel} is not in tests/data or assets, and ../shared/data (or WNOFFSET_SHARED_DATA) is absent"
    );
}

/// [`data_file`], or a skip message and return from the calling test.
#[macro_export]
macro_rules! require_data {
    ($rel:expr) => {
        match common::data_file($rel) {
            Some(path) => path,
            None => {
                common::skip($rel);
                return;
            }
        }
    };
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

/// Loads a data file ([`data_file`]) and scales it so its major axis is 1;
/// `None` (with a skip message) when the file is not available.
pub fn load_unit(rel: &str) -> Option<TriMesh> {
    let Some(path) = data_file(rel) else {
        skip(rel);
        return None;
    };
    let loaded = load_mesh(&path, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut mesh = loaded.mesh;
    Normalization::from_mesh(&mesh).apply(&mut mesh);
    Some(mesh)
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

/// A 1 x 1 plate from `z0` to `z1`: `n x n` squares on its two big faces,
/// one row of them across each side, so that nearly all of its smooth
/// vertices lie on the big faces.
pub fn plate(z0: f64, z1: f64, n: u32) -> TriMesh {
    let row = n + 1;
    let at = |layer: u32, i: u32, j: u32| layer * row * row + i * row + j;
    let mut positions = Vec::new();
    for z in [z0, z1] {
        for i in 0..row {
            for j in 0..row {
                positions.push(DVec3::new(i as f64 / n as f64, j as f64 / n as f64, z));
            }
        }
    }
    let mut faces = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let q = |l| {
                [
                    at(l, i, j),
                    at(l, i + 1, j),
                    at(l, i + 1, j + 1),
                    at(l, i, j + 1),
                ]
            };
            let [a, b, c, d] = q(1);
            faces.extend([[a, b, c], [a, c, d]]);
            let [a, b, c, d] = q(0);
            faces.extend([[a, c, b], [a, d, c]]);
        }
    }
    // The border, counter-clockwise seen from +z, and a side quad per edge.
    let border: Vec<(u32, u32)> = (0..n)
        .map(|i| (i, 0))
        .chain((0..n).map(|j| (n, j)))
        .chain((0..n).map(|i| (n - i, n)))
        .chain((0..n).map(|j| (0, n - j)))
        .collect();
    for (k, &(i, j)) in border.iter().enumerate() {
        let (i2, j2) = border[(k + 1) % border.len()];
        let (pb, qb, qt, pt) = (at(0, i, j), at(0, i2, j2), at(1, i2, j2), at(1, i, j));
        faces.extend([[pb, qb, qt], [pb, qt, pt]]);
    }
    TriMesh {
        positions,
        faces,
        patches: None,
    }
}

/// Plates `thickness` thick whose bottoms are at `bottoms` ([`plate`], 16
/// squares a side), as one mesh.
pub fn plate_stack(bottoms: &[f64], thickness: f64) -> TriMesh {
    let mut mesh = TriMesh::default();
    for &z in bottoms {
        mesh.append(&plate(z, z + thickness, 16));
    }
    mesh
}

/// The median distance its vertices moved along z, in `out`, of the inner
/// vertices (0.1 to 0.9 in x and y) of the bottom face at `z_lo` and the
/// top face at `z_hi` of a [`plate_stack`] `mesh`: its outer big faces.
pub fn outer_faces_offset(mesh: &TriMesh, out: &TriMesh, z_lo: f64, z_hi: f64) -> f64 {
    let mut heights: Vec<f64> = mesh
        .positions
        .iter()
        .zip(&out.positions)
        .filter(|(p, _)| {
            (p.z == z_lo || p.z == z_hi) && p.x > 0.1 && p.x < 0.9 && p.y > 0.1 && p.y < 0.9
        })
        .map(|(p, q)| (q.z - p.z).abs())
        .collect();
    heights.sort_by(f64::total_cmp);
    heights[heights.len() / 2]
}
