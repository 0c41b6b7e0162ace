//! Pixels as the master keeps them: a job's rows in memory, results on their way in, pieces
//! in the store. A job whose output is the 8-bit PNG keeps RGB8 bytes (3 bytes a pixel,
//! quantised as the PNG writer quantises), from the worker's result to the PNG; only a job
//! that asks for a float output keeps linear RGB floats (12 bytes a pixel).
//!
//! Owns: [`PixelFormat`], [`Pixels`], [`PixelSlice`], converting a result into a job's
//! format and the PNG bytes of an image. Must not touch: which pixels go where (the
//! scheduler), the wire (`grpc`) or the file format (`store`).

use crate::error::FarmError;
use octofarm_shared::image_out::{to_rgb8, to_u8};
use std::borrow::Cow;
use std::ops::Range;

/// What a job keeps of each pixel, chosen by the output it asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// 8-bit RGB, as the PNG holds it: every job today.
    #[default]
    Rgb8,
    /// Linear RGB floats, exactly as rendered: for a job with a float output.
    F32,
}

/// Owned pixels, row-major.
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    /// r, g, b bytes per pixel.
    Rgb8(Vec<u8>),
    /// Linear RGB per pixel.
    F32(Vec<[f32; 3]>),
}

/// Borrowed pixels, row-major (a result's, or part of a job's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PixelSlice<'a> {
    /// r, g, b bytes per pixel (length a multiple of 3).
    Rgb8(&'a [u8]),
    /// Linear RGB per pixel.
    F32(&'a [[f32; 3]]),
}

impl Pixels {
    /// `n` black pixels in `format`.
    pub fn black(format: PixelFormat, n: usize) -> Pixels {
        match format {
            PixelFormat::Rgb8 => Pixels::Rgb8(vec![0; n * 3]),
            PixelFormat::F32 => Pixels::F32(vec![[0.0; 3]; n]),
        }
    }

    /// Borrow them all.
    pub fn as_slice(&self) -> PixelSlice<'_> {
        match self {
            Pixels::Rgb8(b) => PixelSlice::Rgb8(b),
            Pixels::F32(p) => PixelSlice::F32(p),
        }
    }

    /// How many pixels.
    pub fn len(&self) -> usize {
        self.as_slice().len()
    }

    /// True when there is no pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Their format.
    pub fn format(&self) -> PixelFormat {
        self.as_slice().format()
    }

    /// Borrow pixels `range` (pixel indices).
    pub fn range(&self, range: Range<usize>) -> PixelSlice<'_> {
        self.as_slice().range(range)
    }

    /// Split off the pixels from index `at` on (as `Vec::split_off`).
    pub fn split_off(&mut self, at: usize) -> Pixels {
        match self {
            Pixels::Rgb8(b) => Pixels::Rgb8(b.split_off(at * 3)),
            Pixels::F32(p) => Pixels::F32(p.split_off(at)),
        }
    }

    /// Overwrite the pixels from index `at` with `src`, converted to this format (check it
    /// first with [`PixelSlice::check_into`]; a float source into a float image is copied
    /// bit for bit, into an 8-bit one quantised as the PNG writer quantises).
    pub fn write(&mut self, at: usize, src: PixelSlice<'_>) -> Result<(), FarmError> {
        src.check_into(self.format())?;
        match (self, src) {
            (Pixels::Rgb8(dst), PixelSlice::Rgb8(s)) => {
                dst[at * 3..at * 3 + s.len()].copy_from_slice(s);
            }
            (Pixels::Rgb8(dst), PixelSlice::F32(s)) => {
                let dst = &mut dst[at * 3..(at + s.len()) * 3];
                for (d, p) in dst.chunks_exact_mut(3).zip(s) {
                    d.copy_from_slice(&p.map(to_u8));
                }
            }
            (Pixels::F32(dst), PixelSlice::F32(s)) => {
                dst[at..at + s.len()].copy_from_slice(s);
            }
            (Pixels::F32(_), PixelSlice::Rgb8(_)) => unreachable!("refused by check_into"),
        }
        Ok(())
    }

    /// The 8-bit bytes of the pixels (borrowed when they are 8-bit already).
    pub fn rgb8(&self) -> Cow<'_, [u8]> {
        self.as_slice().rgb8()
    }

    /// The 8-bit bytes of the pixels (moved when they are 8-bit already).
    pub fn into_rgb8(self) -> Vec<u8> {
        match self {
            Pixels::Rgb8(b) => b,
            Pixels::F32(p) => to_rgb8(&p),
        }
    }
}

impl<'a> PixelSlice<'a> {
    /// How many pixels.
    pub fn len(&self) -> usize {
        match self {
            PixelSlice::Rgb8(b) => b.len() / 3,
            PixelSlice::F32(p) => p.len(),
        }
    }

    /// True when there is no pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Their format.
    pub fn format(&self) -> PixelFormat {
        match self {
            PixelSlice::Rgb8(_) => PixelFormat::Rgb8,
            PixelSlice::F32(_) => PixelFormat::F32,
        }
    }

    /// Pixels `range` (pixel indices).
    pub fn range(&self, range: Range<usize>) -> PixelSlice<'a> {
        match *self {
            PixelSlice::Rgb8(b) => PixelSlice::Rgb8(&b[range.start * 3..range.end * 3]),
            PixelSlice::F32(p) => PixelSlice::F32(&p[range]),
        }
    }

    /// Copy them.
    pub fn to_owned(&self) -> Pixels {
        match *self {
            PixelSlice::Rgb8(b) => Pixels::Rgb8(b.to_vec()),
            PixelSlice::F32(p) => Pixels::F32(p.to_vec()),
        }
    }

    /// Whether these pixels can go into an image of `format`: floats must be finite and
    /// non-negative ([`crate::limits::check_pixels`]), bytes whole triples, and 8-bit
    /// pixels cannot stand in for a float output.
    pub fn check_into(&self, format: PixelFormat) -> Result<(), FarmError> {
        match (*self, format) {
            (PixelSlice::F32(p), _) => crate::limits::check_pixels(p),
            (PixelSlice::Rgb8(b), _) if !b.len().is_multiple_of(3) => {
                Err(FarmError::InvalidSettings(format!(
                    "{} bytes of 8-bit pixels are not RGB triples",
                    b.len()
                )))
            }
            (PixelSlice::Rgb8(_), PixelFormat::Rgb8) => Ok(()),
            (PixelSlice::Rgb8(_), PixelFormat::F32) => Err(FarmError::InvalidSettings(
                "8-bit pixels for a job with a float output: send floats".into(),
            )),
        }
    }

    /// The 8-bit bytes of the pixels (borrowed when they are 8-bit already).
    pub fn rgb8(&self) -> Cow<'a, [u8]> {
        match *self {
            PixelSlice::Rgb8(b) => Cow::Borrowed(b),
            PixelSlice::F32(p) => Cow::Owned(to_rgb8(p)),
        }
    }
}

impl<'a> From<&'a Pixels> for PixelSlice<'a> {
    fn from(p: &'a Pixels) -> Self {
        p.as_slice()
    }
}

impl<'a> From<&'a [[f32; 3]]> for PixelSlice<'a> {
    fn from(p: &'a [[f32; 3]]) -> Self {
        PixelSlice::F32(p)
    }
}

impl<'a, const N: usize> From<&'a [[f32; 3]; N]> for PixelSlice<'a> {
    fn from(p: &'a [[f32; 3]; N]) -> Self {
        PixelSlice::F32(p)
    }
}

impl<'a> From<&'a Vec<[f32; 3]>> for PixelSlice<'a> {
    fn from(p: &'a Vec<[f32; 3]>) -> Self {
        PixelSlice::F32(p)
    }
}

/// The PNG file of a `width` x `height` image: the bytes `octofarm_shared::image_out::encode_png`
/// makes of the same image as floats (it quantises them to these bytes, then encodes).
pub fn encode_png(width: u32, height: u32, pixels: &Pixels) -> Result<Vec<u8>, FarmError> {
    let rgb = pixels.rgb8().into_owned();
    let n = pixels.len();
    let img = image::RgbImage::from_raw(width, height, rgb).ok_or_else(|| {
        FarmError::Other(format!("{n} pixels do not make a {width}x{height} image"))
    })?;
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .map_err(|e| FarmError::Other(format!("encoding the PNG: {e}")))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_go_into_an_8bit_image_as_the_png_writer_quantises_them() {
        // Proves: a float result written into an 8-bit image holds `to_u8` of each channel,
        // and the PNG of it is byte for byte the PNG the float pipeline writes.
        let px: Vec<[f32; 3]> = (0..12)
            .map(|i| [i as f32 / 11.0, 0.5 / 255.0 * i as f32, 2.0])
            .collect();
        let mut img = Pixels::black(PixelFormat::Rgb8, 12);
        img.write(0, PixelSlice::F32(&px)).unwrap();
        assert_eq!(img, Pixels::Rgb8(to_rgb8(&px)));
        let want = octofarm_shared::image_out::encode_png(4, 3, &px).unwrap();
        assert_eq!(encode_png(4, 3, &img).unwrap(), want);
        let mut float = Pixels::black(PixelFormat::F32, 12);
        float.write(0, PixelSlice::F32(&px)).unwrap();
        assert_eq!(float, Pixels::F32(px.clone()));
        assert_eq!(encode_png(4, 3, &float).unwrap(), want);
    }

    #[test]
    fn bad_or_lossy_results_are_refused() {
        // Proves: NaN and negative floats, ragged bytes, and 8-bit pixels for a float
        // output are errors, and a refused write leaves the image as it was.
        let mut float = Pixels::black(PixelFormat::F32, 2);
        assert!(float.write(0, PixelSlice::Rgb8(&[1; 6])).is_err());
        assert!(float.write(0, PixelSlice::F32(&[[f32::NAN; 3]])).is_err());
        assert_eq!(float, Pixels::black(PixelFormat::F32, 2));
        let mut bytes = Pixels::black(PixelFormat::Rgb8, 2);
        assert!(bytes.write(0, PixelSlice::Rgb8(&[1; 5])).is_err());
        assert!(bytes.write(0, PixelSlice::F32(&[[-1.0; 3]])).is_err());
        assert_eq!(bytes, Pixels::black(PixelFormat::Rgb8, 2));
        bytes.write(1, PixelSlice::Rgb8(&[7, 8, 9])).unwrap();
        assert_eq!(bytes, Pixels::Rgb8(vec![0, 0, 0, 7, 8, 9]));
        assert_eq!(bytes.range(1..2), PixelSlice::Rgb8(&[7, 8, 9]));
        assert_eq!(bytes.split_off(1), Pixels::Rgb8(vec![7, 8, 9]));
    }
}
