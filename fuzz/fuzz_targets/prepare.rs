//! `prepare` (repairs and remeshing) on whatever the OBJ reader makes of
//! arbitrary bytes, with a small face budget so each run stays short: it
//! must return a mesh or a typed error, never panic or hang.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wnoffset::mesh::{MeshFormat, PrepareOptions, prepare};

fuzz_target!(|data: &[u8]| {
    let Ok((mesh, _)) = wnoffset::mesh::io::parse_bytes(data, MeshFormat::Obj) else {
        return;
    };
    let options = PrepareOptions {
        max_faces: 20_000,
        iterations: 3,
        ..PrepareOptions::default()
    };
    prepare(&mesh, &options).ok();
});
