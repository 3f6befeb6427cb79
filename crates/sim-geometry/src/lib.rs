//! Spatial math shared by every SIM service: frames, cameras, ray casting, area.
//!
//! Implements the geometry of the SIM thesis (`/work/shared/reference/sim-thesis.txt`):
//! pinhole projection (Eq. 3.1–3.3), ray casting against the spatial mesh
//! (Algorithm 1, accelerated with a BVH), plane fitting and shoelace area
//! (Eq. 3.4–3.5), SSL/MSL frame algebra (Eq. 4.3, 5.2) and the cubemap
//! decomposition of panoramas (§5.3.1).

#![warn(missing_docs)]

pub mod area;
mod area_mesh;
pub mod bvh;
mod bvh_build;
pub mod camera;
pub mod cubemap;
pub mod error;
pub mod frames;
pub mod mesh;
pub mod pointcloud;

pub use bvh::{Bvh, Hit, Ray, brute_force_intersect};
pub use camera::{Distortion, Equirectangular, PinholeCamera};
pub use error::{FrameError, FrameMismatch, GeometryError, MeshError};
pub use frames::{CamQuery, CamRef, Frame, MapQuery, MapRef, NamedTransform, Transform};
pub use mesh::TriMesh;
