//! Hard limits on what a scene file may ask for, so a hostile or broken file
//! cannot exhaust memory. Owns the numbers only.

/// Largest scene file accepted, bytes (SPD's largest is 1.5 MB).
pub const MAX_FILE_BYTES: u64 = 256 * 1024 * 1024;
/// Most objects one scene may hold.
pub const MAX_OBJECTS: usize = 10_000_000;
/// Most vertices one polygon may have (SPD's gears use 144).
pub const MAX_POLYGON_VERTICES: usize = 1_000_000;
/// Largest image side in pixels.
pub const MAX_RESOLUTION: u32 = 32_768;
/// Most lights one scene may hold.
pub const MAX_LIGHTS: usize = 100_000;
