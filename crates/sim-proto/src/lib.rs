//! Generated types and gRPC stubs of the `sim.v1` API (`proto/sim/v1/*.proto`).
//!
//! The descriptor set [`FILE_DESCRIPTOR_SET`] feeds gRPC server reflection.

#![allow(missing_docs, clippy::all, missing_debug_implementations)]

/// The `sim.v1` package.
pub mod v1 {
    tonic::include_proto!("sim.v1");
    pub use crate::pose_batch::{EncodedPose, PoseBatch};
}

pub mod pose_batch;

/// Encoded `FileDescriptorSet` of every `sim.v1` proto file, for reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("sim_v1_descriptor");

/// Fully qualified gRPC service names of the API, as routed by the gateway.
pub mod service_names {
    pub const MAP_STORE: &str = "sim.v1.MapStoreService";
    pub const LOCALIZATION: &str = "sim.v1.LocalizationService";
    pub const SEGMENTATION: &str = "sim.v1.SegmentationService";
    pub const SESSION: &str = "sim.v1.SessionService";
    pub const ADMIN: &str = "sim.v1.AdminService";
}
