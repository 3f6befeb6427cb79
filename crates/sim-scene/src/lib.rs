//! Ground-truth scene renderer for tests and benchmarks.
//!
//! Builds textured triangle scenes ([`scene`], [`shapes`], [`texture`]), renders
//! them exactly with the `sim-geometry` BVH and camera models ([`render`]),
//! optionally adds sensor noise ([`noise`]) and writes posed datasets
//! ([`dataset`]). [`library`] holds ready-made scenes with exact ground truth
//! (bridge abutment, spalling region of known area, fiducial corners).
//!
//! Conventions: world frame in metres (library scenes: z up); camera frames
//! follow OpenCV (x right, y down, z forward); poses are `world_from_camera`
//! isometries (`p_world = pose * p_camera`), i.e. camera-to-world as in
//! `groundtruth.txt`. Pixel centres are at integer coordinates.

pub mod dataset;
pub mod defects;
pub mod error;
pub mod library;
pub mod noise;
pub mod plane;
pub mod procedural;
pub mod render;
pub mod scene;
pub mod shapes;
pub mod texture;

pub use dataset::{write_depth_png, write_posed_dataset, write_rgb_png};
pub use error::SceneError;
pub use noise::SensorNoise;
pub use plane::PlaneFrame;
pub use render::{Frame, RenderOptions, look_at, render_equirect, render_pinhole};
pub use scene::{BoxSpec, NO_SURFACE, Quad, Scene, SceneBuilder, Surface, SurfaceHit, SurfaceKind, TextureId};
pub use texture::{Filter, Texture, TextureSource, Wrap};
