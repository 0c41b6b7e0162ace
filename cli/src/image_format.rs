//! Which image format an `-o FILE` asks for, read from the file's extension: `.png`
//! (8-bit, clamped) or `.pfm` (the linear floats). Any other extension, or none, is refused
//! with the ones known, never written as PNG under another name.
//!
//! Owns: the extension -> format rule and its error text. Must not touch: encoding (the
//! renderer library's `image_out`) or which commands can write which format (their files).

use std::path::Path;

/// An image format `-o` can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG, 8-bit RGB, clamped to 0..1.
    Png,
    /// Portable float map: linear 32-bit float RGB, bottom row first.
    Pfm,
}

/// Every format with its extension, in the order the error text lists them.
const KNOWN: [(&str, ImageFormat); 2] = [("png", ImageFormat::Png), ("pfm", ImageFormat::Pfm)];

impl ImageFormat {
    /// The format `path`'s extension names (case-insensitive), or why it names none.
    pub fn from_path(path: &Path) -> Result<ImageFormat, String> {
        let known = KNOWN
            .iter()
            .map(|(ext, _)| format!(".{ext}"))
            .collect::<Vec<_>>()
            .join(", ");
        let Some(ext) = path.extension().and_then(|e| e.to_str()) else {
            return Err(format!(
                "-o {}: no file extension to pick the image format from (known: {known})",
                path.display()
            ));
        };
        KNOWN
            .iter()
            .find(|(name, _)| name.eq_ignore_ascii_case(ext))
            .map(|&(_, format)| format)
            .ok_or_else(|| {
                format!(
                    "-o {}: unknown image format `.{ext}` (known: {known})",
                    path.display()
                )
            })
    }

    /// `path` must name a PNG: what a farm sends back (`what` says which command it is).
    pub fn require_png(path: &Path, what: &str) -> Result<(), String> {
        match ImageFormat::from_path(path)? {
            ImageFormat::Png => Ok(()),
            ImageFormat::Pfm => Err(format!(
                "-o {}: {what} writes the master's 8-bit PNG only; render with --local for PFM",
                path.display()
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extension_picks_the_format_in_any_case() {
        assert_eq!(
            ImageFormat::from_path(Path::new("a/b.png")),
            Ok(ImageFormat::Png)
        );
        assert_eq!(
            ImageFormat::from_path(Path::new("b.PFM")),
            Ok(ImageFormat::Pfm)
        );
    }

    #[test]
    fn an_unknown_or_missing_extension_is_refused_naming_the_known_ones() {
        let e = ImageFormat::from_path(Path::new("x.jpg")).unwrap_err();
        assert!(e.contains("unknown image format `.jpg`"), "{e}");
        assert!(e.contains(".png, .pfm"), "{e}");
        let e = ImageFormat::from_path(Path::new("out")).unwrap_err();
        assert!(e.contains("no file extension"), "{e}");
    }

    #[test]
    fn a_farm_output_must_be_png() {
        assert!(ImageFormat::require_png(Path::new("x.png"), "submit").is_ok());
        let e = ImageFormat::require_png(Path::new("x.pfm"), "submit").unwrap_err();
        assert!(e.contains("--local"), "{e}");
    }
}
