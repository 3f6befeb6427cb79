//! Compiles every `.proto` under `proto/sim/v1/` and writes a descriptor set
//! for gRPC reflection (after Qdrant's `lib/api/build.rs`).

use std::path::{Path, PathBuf};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../proto");
    let dir = root.join("sim/v1");
    let mut protos: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "proto"))
        .collect();
    protos.sort();
    // Rebuild when a file changes or a file is added to the directory.
    println!("cargo:rerun-if-changed={}", dir.display());
    for p in &protos {
        println!("cargo:rerun-if-changed={}", p.display());
    }
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    tonic_prost_build::configure()
        // Hand-written, wire-identical (src/pose_batch.rs): lets the session
        // service encode a pose once for every receiver in the same frame.
        .extern_path(".sim.v1.PoseBatch", "crate::pose_batch::PoseBatch")
        .file_descriptor_set_path(out.join("sim_v1_descriptor.bin"))
        .compile_protos(&protos, std::slice::from_ref(&root))?;
    // The same files once more, generated as prost would without the
    // hand-written PoseBatch: only the wire-compatibility test of
    // `src/pose_batch.rs` includes it.
    let check = out.join("wire_check");
    std::fs::create_dir_all(&check)?;
    tonic_prost_build::configure()
        .build_client(false)
        .build_server(false)
        .out_dir(&check)
        .compile_protos(&protos, &[root])?;
    Ok(())
}
