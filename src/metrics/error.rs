//! Why a metric cannot be computed, and the connectivity checks behind the
//! per-vertex and per-face comparisons.

use crate::field::FieldError;
use crate::mesh::TriMesh;

/// Why a metric cannot be computed.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// Two meshes compared vertex by vertex have different vertex counts.
    #[error(
        "the meshes do not share connectivity: input has {input} vertices, output {output}; per-vertex metrics need the output of an offset of this input (use the Hausdorff distance for unrelated meshes)"
    )]
    VertexCountMismatch {
        /// Vertices of the input mesh.
        input: usize,
        /// Vertices of the output mesh.
        output: usize,
    },
    /// Two meshes compared face by face have different face counts.
    #[error(
        "the meshes do not share connectivity: input has {input} faces, output {output}; per-face metrics need the output of an offset of this input (use the Hausdorff distance for unrelated meshes)"
    )]
    FaceCountMismatch {
        /// Faces of the input mesh.
        input: usize,
        /// Faces of the output mesh.
        output: usize,
    },
    /// The same face index has different corners in the two meshes.
    #[error(
        "the meshes do not share connectivity: face {face} is {input:?} in the input and {output:?} in the output"
    )]
    FaceMismatch {
        /// The first differing face.
        face: usize,
        /// Its corners in the input.
        input: [u32; 3],
        /// Its corners in the output.
        output: [u32; 3],
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        /// The face.
        face: usize,
        /// The bad vertex index.
        index: u32,
        /// Number of vertices in the mesh.
        vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate; validate the mesh first")]
    NonFinite {
        /// The vertex.
        vertex: usize,
    },
    /// Per-face labels (parts, components) do not match the face count.
    #[error(
        "{labels} part ids were given for {faces} faces; the .partid file must have one id per face"
    )]
    LabelCountMismatch {
        /// Number of labels given.
        labels: usize,
        /// Number of faces in the mesh.
        faces: usize,
    },
    /// The mesh has no faces (nothing to measure against).
    #[error("the mesh has no faces; load a mesh with triangles")]
    EmptyMesh,
    /// A target distance could not be parsed or is not usable.
    #[error(
        "target distance {text:?}: {reason}; write e.g. `2%` (of the bounding box's major axis) or `0.05` (model units)"
    )]
    BadTarget {
        /// The text as given.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
    /// An option is out of range.
    #[error("{name} = {value} is out of range: {expect}")]
    BadOption {
        /// Option name.
        name: &'static str,
        /// Given value.
        value: f64,
        /// What is accepted.
        expect: &'static str,
    },
    /// The winding-number field used for signs could not be built.
    #[error("winding number of the input: {0}")]
    Field(#[from] FieldError),
    /// JSON serialization failed.
    #[error("writing the report as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Checks that every face indexes an existing vertex and every coordinate is finite.
pub fn check_mesh(mesh: &TriMesh) -> Result<(), MetricsError> {
    if let Some(vertex) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(MetricsError::NonFinite { vertex });
    }
    let n = mesh.positions.len();
    for (face, tri) in mesh.faces.iter().enumerate() {
        if let Some(&index) = tri.iter().find(|&&i| i as usize >= n) {
            return Err(MetricsError::IndexOutOfRange {
                face,
                index,
                vertices: n,
            });
        }
    }
    Ok(())
}

/// Checks that `output` has the vertex count and the face list of `input`
/// (the output of an offset keeps its input's connectivity), and that both
/// meshes are well formed ([`check_mesh`]).
pub fn check_same_connectivity(input: &TriMesh, output: &TriMesh) -> Result<(), MetricsError> {
    check_mesh(input)?;
    check_mesh(output)?;
    if input.num_vertices() != output.num_vertices() {
        return Err(MetricsError::VertexCountMismatch {
            input: input.num_vertices(),
            output: output.num_vertices(),
        });
    }
    if input.num_faces() != output.num_faces() {
        return Err(MetricsError::FaceCountMismatch {
            input: input.num_faces(),
            output: output.num_faces(),
        });
    }
    if let Some(face) = (0..input.num_faces()).find(|&f| input.faces[f] != output.faces[f]) {
        return Err(MetricsError::FaceMismatch {
            face,
            input: input.faces[face],
            output: output.faces[face],
        });
    }
    Ok(())
}
