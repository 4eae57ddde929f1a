//! Mesh file IO: OBJ, PLY, STL and OFF readers and writers, sidecars, dispatch.

mod atomic;
mod load;
mod number;
mod obj;
mod off;
mod ply;
mod sidecar;
mod soup;
mod stl;

pub use atomic::{temp_path, write_atomic};
pub use load::{
    LoadOptions, LoadedMesh, MeshFormat, load_bytes, load_mesh, parse_bytes, read_mesh, save_mesh,
};
pub use obj::{parse_obj, parse_obj_with_polygons, write_obj};
pub use off::{parse_off, write_off};
pub use ply::{PlyEncoding, parse_ply, write_ply};
pub use sidecar::{
    parse_id_sidecar, read_faceid, read_id_sidecar, read_partid, sidecar_path, write_id_sidecar,
};
pub use stl::{parse_stl, write_stl};
