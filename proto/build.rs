//! Compiles `seamap/v1/*.proto` with `protox` (pure Rust: no `protoc` install).

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files = [
        "seamap/v1/geometry.proto",
        "seamap/v1/sensors.proto",
        "seamap/v1/ingest.proto",
        "seamap/v1/map.proto",
        "seamap/v1/navigation.proto",
        "seamap/v1/session.proto",
        "seamap/v1/recording.proto",
        "seamap/v1/storage.proto",
    ];
    for file in files {
        println!("cargo:rerun-if-changed={file}");
    }
    let descriptors = protox::compile(files, ["."])?;
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    // For gRPC server reflection.
    std::fs::write(
        out_dir.join("seamap_descriptor.bin"),
        prost::Message::encode_to_vec(&descriptors),
    )?;
    tonic_prost_build::configure().compile_fds(descriptors)?;
    Ok(())
}
