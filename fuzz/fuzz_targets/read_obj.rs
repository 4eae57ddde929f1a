//! The OBJ reader on arbitrary bytes, then validation as `load_mesh`
//! does it: every input must give a mesh or a typed error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wnoffset::mesh::MeshFormat;

fuzz_target!(|data: &[u8]| {
    wnoffset::mesh::io::load_bytes(data, MeshFormat::Obj, &Default::default()).ok();
});
