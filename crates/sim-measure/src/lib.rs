//! Physical measurement of segmented defects (thesis Ch. 3, §3.3.1 and §4.4),
//! free of gRPC: the segmentation service validates a request, calls this
//! crate and maps the result.
//!
//! * [`raycast`]: boundary pixels back-projected, `X(λ) = C + λ V`,
//!   `V = P⁺ x_s` (Eq. 3.1-3.3), and intersected with the surface mesh through a
//!   BVH (Algorithm 1 without its loop over every triangle); [`PosedCamera`],
//!   and [`BvhCache`] for meshes sent again.
//! * [`area`]: best-fit reference plane, plane coordinates `y_s = T (X_s − X̄_s)`
//!   (Eq. 3.4), shoelace area (Eq. 3.5) with holes, the mesh surface area for
//!   non-planar boundaries, and a one-sigma uncertainty ([`measure_area`]).
//! * [`crack`]: crack length and widths from a mask ([`measure_crack`]), built
//!   on [`skeleton`] (Zhang-Suen thinning, the exact distance transform,
//!   branch tracing, Douglas-Peucker).
//! * [`plausible`]: whether a measurement is one defect's size (one surface
//!   patch, not the whole view, rays on the surface).
//! * [`ply`] and [`surface`]: a site map's PLY mesh asset: which asset, its
//!   checksum, parse and BVH, and a cache of loaded maps ([`MapSurfaces`]).

pub mod area;
pub mod crack;
mod error;
pub mod plausible;
pub mod ply;
pub mod raycast;
pub mod skeleton;
pub mod surface;

pub use area::{AreaMeasurement, area_uncertainty, measure_area, plane_equation};
pub use crack::{CrackMeasurement, decode_mask, measure_crack};
pub use error::MeasureError;
pub use plausible::Plausibility;
pub use ply::{PlyError, parse_ply, write_binary_ply};
pub use raycast::{BvhCache, PosedCamera, cast_pixels};
pub use skeleton::{Mask, Outside, distance_transform};
pub use surface::{AssetInfo, MapSurfaces, SurfaceKey};
