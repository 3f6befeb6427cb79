//! Absolute pose (P3P, generalized P3P, LO-RANSAC, LM refinement) and triangulation.
//!
//! Pure-Rust geometry on [`nalgebra`] types for the SIM localisation
//! pipeline (thesis Ch. 4 "SSL": P3P RANSAC on 2D-3D matches; Ch. 5 "MSL":
//! joint minimisation of the multi-image reprojection error, Eq. 5.3).
//!
//! Conventions:
//! * bearings are unit vectors in the camera frame;
//! * a pose `T_c_w` (camera-from-world) maps world points into the camera,
//!   `bearing ∝ T_c_w · X`; for rigs `T_r_w` (rig-from-world) and each
//!   [`Camera`] carries `rig_from_camera`;
//! * SE(3) perturbations are on the left, `δ = (v, ω)` ([`se3`]).
//!
//! Modules: [`p3p()`] (Lambda Twist), [`gp3p()`] (generalized P3P),
//! [`ransac`] (generic LO-RANSAC) and [`estimate_pose`] on top of it,
//! [`refine_pose`] (Levenberg–Marquardt on SE(3)), [`estimate_focal`] (the focal
//! length the correspondences imply, to catch wrong intrinsics), [`triangulate()`].

pub mod camera;
pub mod error;
mod estimate;
pub mod focal;
pub mod gp3p;
pub mod p3p;
mod poly;
pub mod ransac;
pub mod refine;
pub mod se3;
pub mod triangulate;

pub use camera::{Camera, ErrorModel, Observation};
pub use error::{Degeneracy, PoseError, TriangulationError};
pub use estimate::{PoseEstimate, RansacOptions, estimate_pose};
pub use focal::{FocalEstimate, FocalOptions, estimate_focal, estimate_focal_sweep};
pub use gp3p::{gp3p, gp3p_into};
pub use p3p::{p3p, p3p_into};
pub use refine::{RefineOptions, RefineResult, RobustLoss, refine_pose};
pub use triangulate::{Triangulated, TriangulationOptions, triangulate, triangulate_with};
