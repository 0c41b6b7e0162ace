//! NFF (Neutral File Format) reading: the token stream (`lexer`), the entity
//! grammar (`parser`) and the limits that keep a hostile file from exhausting
//! memory (`limits`). Owns text -> [`Scene`]; must not render or validate
//! render settings.
//!
//! ```text
//! v
//! from 0 0 5
//! at 0 0 0
//! up 0 1 0
//! angle 45
//! hither 1
//! resolution 512 512
//! b 0.1 0.1 0.1
//! l 5 5 5
//! f 1 0 0 0.8 0.2 20 0 1
//! s 0 0 0 1
//! c 0 0 0 1  0 1 0 0.5
//! p 3  0 0 0  1 0 0  0 1 0
//! pp 3  0 0 0 0 0 1  1 0 0 0 0 1  0 1 0 0 0 1
//! ```

pub mod lexer;
pub mod limits;
pub mod parser;

use crate::error::{Error, Result};
use crate::scene::Scene;
use std::path::Path;

pub use parser::parse_str;

/// Read and parse an NFF file, refusing files larger than [`limits::MAX_FILE_BYTES`].
pub fn load(path: &Path) -> Result<Scene> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.len() > limits::MAX_FILE_BYTES {
        return Err(Error::Scene {
            file: path.display().to_string(),
            message: format!(
                "file is {} bytes, over the limit of {} bytes",
                meta.len(),
                limits::MAX_FILE_BYTES
            ),
        });
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_bytes(&bytes, &path.display().to_string())
}

/// Parse NFF from raw bytes (e.g. a scene submitted over the network).
pub fn parse_bytes(bytes: &[u8], file: &str) -> Result<Scene> {
    if bytes.len() as u64 > limits::MAX_FILE_BYTES {
        return Err(Error::Scene {
            file: file.to_string(),
            message: format!(
                "scene is {} bytes, over the limit of {} bytes",
                bytes.len(),
                limits::MAX_FILE_BYTES
            ),
        });
    }
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let before = &bytes[..e.valid_up_to()];
        let line = before.iter().filter(|&&b| b == b'\n').count() as u32 + 1;
        let column = before.iter().rev().take_while(|&&b| b != b'\n').count() as u32 + 1;
        Error::Parse {
            at: crate::error::Location {
                file: file.to_string(),
                line,
                column,
            },
            message: "invalid UTF-8: NFF is plain ASCII text".into(),
        }
    })?;
    parse_str(text, file)
}
