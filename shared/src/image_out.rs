//! Image output: 8-bit PNG (clamped, through `image`), float RGB PFM, and
//! greyscale depth PFM. Owns pixel encoding; must not render.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// 8-bit value of a linear channel: clamp to [0, 1], scale, round to nearest.
#[inline]
pub fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// RGB8 bytes of an image, row-major from the top.
pub fn to_rgb8(pixels: &[[f32; 3]]) -> Vec<u8> {
    pixels.iter().flat_map(|p| p.map(to_u8)).collect()
}

/// PNG file bytes of an image.
pub fn encode_png(width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let img = image::RgbImage::from_raw(width, height, to_rgb8(pixels)).ok_or_else(|| {
        Error::Settings(format!(
            "{} pixels do not make a {width}x{height} image",
            pixels.len()
        ))
    })?;
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)?;
    Ok(out)
}

/// Write `bytes` to `path` atomically: a temporary file beside it, then rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Write an image as PNG.
pub fn write_png(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<()> {
    write_atomic(path, &encode_png(width, height, pixels)?)
}

/// PFM bytes: `channels` 1 (`Pf`) or 3 (`PF`), little-endian, rows bottom-to-top.
pub fn encode_pfm(width: u32, height: u32, channels: usize, values: &[f32]) -> Vec<u8> {
    let tag = if channels == 1 { "Pf" } else { "PF" };
    let mut out = format!("{tag}\n{width} {height}\n-1.0\n").into_bytes();
    let row = width as usize * channels;
    for r in values.chunks(row).rev() {
        for v in r {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Write a float RGB image as PFM.
pub fn write_pfm_rgb(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<()> {
    let flat: Vec<f32> = pixels.iter().flatten().copied().collect();
    write_atomic(path, &encode_pfm(width, height, 3, &flat))
}

/// Write a greyscale depth image as PFM (0 = no hit).
pub fn write_pfm_depth(path: &Path, width: u32, height: u32, depth: &[f32]) -> Result<()> {
    write_atomic(path, &encode_pfm(width, height, 1, depth))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_clamp_and_round() {
        assert_eq!(
            [
                to_u8(-1.0),
                to_u8(0.0),
                to_u8(0.5),
                to_u8(1.0),
                to_u8(7.0),
                to_u8(f32::NAN)
            ],
            [0, 0, 128, 255, 255, 0]
        );
    }

    #[test]
    fn pfm_rows_run_bottom_to_top() {
        let bytes = encode_pfm(1, 2, 1, &[1.0, 2.0]);
        let header = b"Pf\n1 2\n-1.0\n";
        assert_eq!(&bytes[..header.len()], header);
        assert_eq!(
            &bytes[header.len()..],
            [2.0f32.to_le_bytes(), 1.0f32.to_le_bytes()].concat()
        );
    }

    #[test]
    fn png_round_trips() {
        let px = vec![[1.0, 0.0, 0.5]; 6];
        let png = encode_png(3, 2, &px).unwrap();
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(back.dimensions(), (3, 2));
        assert_eq!(back.get_pixel(2, 1).0, [255, 0, 128]);
    }
}
