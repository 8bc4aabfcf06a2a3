//! Compiles `seamap/v1/*.proto` with `protox` (pure Rust: no `protoc` install).

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let files = [
        "seamap/v1/sensors.proto",
        "seamap/v1/ingest.proto",
        "seamap/v1/recording.proto",
    ];
    for file in files {
        println!("cargo:rerun-if-changed={file}");
    }
    let descriptors = protox::compile(files, ["."])?;
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    // Kept for gRPC server reflection (the service issue registers it).
    std::fs::write(
        out_dir.join("seamap_descriptor.bin"),
        prost::Message::encode_to_vec(&descriptors),
    )?;
    tonic_prost_build::configure().compile_fds(descriptors)?;
    Ok(())
}
