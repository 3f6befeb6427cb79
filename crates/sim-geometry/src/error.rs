//! Typed errors for every fallible operation in `sim-geometry`.

use thiserror::Error;

/// Errors raised while constructing or validating rigid transforms (`frames`).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FrameError {
    /// A quaternion handed to [`crate::frames::Transform::from_quat_translation`]
    /// is not of unit norm within tolerance.
    #[error("quaternion is not unit length (norm = {norm})")]
    NotUnitQuaternion {
        /// Euclidean norm of the supplied quaternion.
        norm: f64,
    },
    /// A 4x4 matrix is not a rigid transform (rotation not orthonormal,
    /// determinant not +1, or last row not `[0 0 0 1]`).
    #[error("matrix is not a rigid transform: {reason}")]
    NotRigid {
        /// Human readable reason.
        reason: &'static str,
    },
    /// Input contained NaN or infinite values.
    #[error("non-finite value in transform input")]
    NonFinite,
}

/// Composition of two [`crate::frames::NamedTransform`]s whose frames do not chain.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("frame mismatch: left transform expects points in `{expected}`, right transform produces `{found}`")]
pub struct FrameMismatch {
    /// `from_frame` of the left operand.
    pub expected: String,
    /// `to_frame` of the right operand.
    pub found: String,
}

/// Errors raised by mesh validation (`mesh`).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MeshError {
    /// A triangle references a vertex that does not exist.
    #[error("triangle {triangle} references vertex {index} but the mesh has {vertex_count} vertices")]
    IndexOutOfRange {
        /// Triangle index.
        triangle: usize,
        /// Offending vertex index.
        index: u32,
        /// Number of vertices in the mesh.
        vertex_count: usize,
    },
    /// A vertex has a NaN or infinite coordinate.
    #[error("vertex {index} has a non-finite coordinate")]
    NonFiniteVertex {
        /// Vertex index.
        index: usize,
    },
}

/// Errors raised by plane fitting and area computation (`area`).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum GeometryError {
    /// Fewer points than the operation needs.
    #[error("need at least {needed} points, got {got}")]
    TooFewPoints {
        /// Minimum number of points.
        needed: usize,
        /// Number supplied.
        got: usize,
    },
    /// The points are (nearly) coincident or collinear, so no plane is defined.
    #[error("points are degenerate (coincident or collinear)")]
    Degenerate,
    /// Input contained NaN or infinite values.
    #[error("non-finite coordinate in input")]
    NonFinite,
}
