//! The bundled model, the ABC hex nut NH-Rep 00000006 with its B-rep faces
//! (`assets/NH-Rep__00000006.obj` and `.faceid`), embedded in the binary so
//! that an installed editor opens it without the source tree.

use crate::mesh::io::write_atomic;
use std::io::Write;
use std::path::PathBuf;

const OBJ: &[u8] = include_bytes!("../../assets/NH-Rep__00000006.obj");
const FACEID: &[u8] = include_bytes!("../../assets/NH-Rep__00000006.faceid");

/// The file name the bundled model is opened under.
pub const BUNDLED_MODEL_NAME: &str = "NH-Rep__00000006.obj";

/// A path to the bundled model: the embedded files, copied on first use into
/// a folder of the temp directory named after this version.
///
/// Why a copy and not a reader: the worker, the recent-files list and the
/// window title all go by path, and a file the user can see is one they can
/// also open in other tools. Each file is written atomically, so two
/// editors starting at once both find whole files.
pub fn default_model_path() -> PathBuf {
    let dir = std::env::temp_dir().join(concat!("wnoffset-", env!("CARGO_PKG_VERSION")));
    let obj = dir.join(BUNDLED_MODEL_NAME);
    let faceid = obj.with_extension("faceid");
    let written = std::fs::create_dir_all(&dir)
        .map_err(|e| e.to_string())
        .and_then(|()| {
            for (path, bytes) in [(&obj, OBJ), (&faceid, FACEID)] {
                let same = std::fs::metadata(path).is_ok_and(|m| m.len() == bytes.len() as u64);
                if !same {
                    write_atomic(path, |w| w.write_all(bytes)).map_err(|e| e.to_string())?;
                }
            }
            Ok(())
        });
    // The load that follows names the path and fails clearly; say why here.
    if let Err(e) = written {
        eprintln!(
            "wnoffset-editor: could not write the bundled model to {}: {e}",
            dir.display()
        );
    }
    obj
}
