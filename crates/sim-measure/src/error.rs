//! Why a measurement cannot be made. The service decides the gRPC code of each
//! variant; the messages are for the caller and name what is wrong.

use crate::ply::PlyError;

/// Everything that can go wrong while measuring or loading a surface.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeasureError {
    /// Fewer than three boundary rays hit the mesh.
    #[error("the surface does not cover the boundary: {hits} of {total} boundary rays hit the mesh (need at least 3)")]
    SurfaceNotCovered { hits: usize, total: usize },
    /// The hit points are coincident or collinear, so no plane exists.
    #[error("the boundary's surface points are degenerate (coincident or collinear); no reference plane exists")]
    Degenerate,
    /// The crack mask cannot be used.
    #[error("mask: {0}")]
    Mask(String),
    /// The crack mask exceeds the pixel budget.
    #[error("mask: {pixels} pixels exceeds the limit of {max}")]
    MaskTooLarge { pixels: u64, max: u64 },
    /// A site map has no PLY mesh asset ([`crate::surface::mesh_asset`]).
    #[error("map {map} has no mesh asset (upload a PLY with media type application/vnd.ply); its assets: [{}]", assets.join(", "))]
    NoMeshAsset { map: String, assets: Vec<String> },
    /// The mesh asset cannot be parsed as a surface.
    #[error("mesh asset {asset} is unusable: {error}")]
    MeshAsset { asset: String, error: PlyError },
    /// The mesh asset's bytes do not hash to the SHA-256 the store recorded.
    #[error("mesh asset {asset}: downloaded bytes hash to {actual}, the store recorded {expected}")]
    MeshChecksum { asset: String, expected: String, actual: String },
    /// The mesh asset exceeds the configured size limit.
    #[error("mesh asset {asset} exceeds the limit of {max_bytes} bytes")]
    MeshTooLarge { asset: String, max_bytes: u64 },
}
