//! Helpers shared by the integration tests.
#![allow(dead_code)]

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
