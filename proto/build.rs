//! Generates the Rust code for `octofarm/v1/octofarm.proto` and the descriptor set used by
//! server reflection. Does generation and nothing else. Needs no `protoc`: `protox` (pure Rust)
//! parses the `.proto` into a FileDescriptorSet that is fed to tonic-prost-build.

use prost::Message;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "octofarm/v1/octofarm.proto";
    println!("cargo:rerun-if-changed={proto}");
    let fds = protox::compile([proto], ["."])?;
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out_dir.join("octofarm_descriptor.bin"), fds.encode_to_vec())?;
    tonic_prost_build::configure()
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
