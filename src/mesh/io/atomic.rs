//! Saving without ever overwriting a file in place.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::mesh::MeshError;

/// The temporary file a save goes to first: `<target>.tmp` in the same folder,
/// so the final rename stays on one file system and is atomic.
pub fn temp_path(target: &Path) -> PathBuf {
    let mut name = target
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    target.with_file_name(name)
}

/// Writes through `body` into `<target>.tmp`, syncs it, then renames it over
/// `target`; on any failure the temporary file is removed and `target` is
/// left exactly as it was.
pub fn write_atomic<F>(target: &Path, body: F) -> Result<(), MeshError>
where
    F: FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
{
    let tmp = temp_path(target);
    let io_err = |path: &Path, source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    };
    let result = (|| {
        let file = File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        body(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err(target, e));
    }
    std::fs::rename(&tmp, target).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io_err(target, e)
    })
}
