//! Wire <-> domain conversions, all in one place.
//!
//! Owns: `RenderSettings` both ways, counters, flat pixel packing, job-state mapping helpers
//! and the scene content hash. Must not touch: any policy (defaults for rows per task,
//! timeouts) — callers decide those.

use crate::v1;
use octofarm_shared::accel::OctreeParams;
use octofarm_shared::{Counters, RenderSettings};

/// A wire message that does not map onto the domain.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConvertError {
    /// A named choice (`accel`, `aa`, `octree.maps`) names nothing the renderer knows; the
    /// message is the renderer's, which names the field, the value and the choices.
    #[error("{message}")]
    UnknownName {
        /// Which field.
        field: &'static str,
        /// The name that was sent.
        name: String,
        /// The renderer's explanation.
        message: String,
    },
    /// A pixel buffer is not a multiple of 3 floats.
    #[error("pixel buffer of {0} floats is not RGB triples")]
    RaggedPixels(usize),
    /// A packed result does not hold the lease's pixels.
    #[error("packed pixels: expected {expected} bytes ({pixels} pixels), got {got}")]
    PackedSize {
        /// Bytes the lease's pixels take in RGB8.
        expected: usize,
        /// Bytes sent (decompressed, for LZ4).
        got: usize,
        /// Pixels of the lease.
        pixels: usize,
    },
    /// The LZ4 block does not decompress.
    #[error("packed pixels: bad LZ4 block: {0}")]
    BadLz4(String),
    /// An encoding this master does not know.
    #[error("unknown pixel encoding {0}")]
    UnknownEncoding(i32),
    /// Both `pixels` and `packed` were sent.
    #[error("pixels sent both as floats and packed")]
    BothPixelForms,
}

/// Parse a non-empty name, keeping `current` for an empty one.
fn named<T: std::str::FromStr>(
    field: &'static str,
    name: &str,
    current: T,
) -> Result<T, ConvertError>
where
    T::Err: std::fmt::Display,
{
    if name.is_empty() {
        return Ok(current);
    }
    name.parse().map_err(|e: T::Err| ConvertError::UnknownName {
        field,
        name: name.to_string(),
        message: e.to_string(),
    })
}

impl TryFrom<&v1::RenderSettings> for RenderSettings {
    type Error = ConvertError;

    /// Unset wire fields keep `RenderSettings::default()`; `threads` is the worker's business
    /// and stays at its default (0 = all).
    fn try_from(w: &v1::RenderSettings) -> Result<Self, Self::Error> {
        let d = RenderSettings::default();
        let o = w.octree.clone().unwrap_or_default();
        Ok(RenderSettings {
            width: (w.width != 0).then_some(w.width),
            height: (w.height != 0).then_some(w.height),
            max_depth: w.max_depth.unwrap_or(d.max_depth),
            cutoff: w.cutoff.unwrap_or(d.cutoff),
            ambient: w.ambient.unwrap_or(d.ambient),
            accel: named("accelerator", &w.accel, d.accel)?,
            octree: OctreeParams {
                max_objects: o.max_objects.map_or(d.octree.max_objects, |m| m as usize),
                max_depth: o.max_depth.unwrap_or(d.octree.max_depth),
                maps: named("octree maps", &o.maps, d.octree.maps)?,
            },
            spp: w.spp.unwrap_or(d.spp),
            aa: named("antialiasing mode", &w.aa, d.aa)?,
            aa_threshold: w.aa_threshold.unwrap_or(d.aa_threshold),
            aa_max_depth: w.aa_max_depth.unwrap_or(d.aa_max_depth),
            threads: d.threads,
        })
    }
}

impl From<&RenderSettings> for v1::RenderSettings {
    /// Every field explicit, so the worker renders exactly what the client asked. The
    /// destructuring is exhaustive on purpose: a new renderer setting fails to compile here
    /// until it has a wire field.
    fn from(s: &RenderSettings) -> Self {
        let RenderSettings {
            width,
            height,
            max_depth,
            cutoff,
            ambient,
            accel,
            octree,
            threads: _,
            spp,
            aa,
            aa_threshold,
            aa_max_depth,
        } = s;
        let OctreeParams {
            max_objects,
            max_depth: tree_depth,
            maps,
        } = octree;
        v1::RenderSettings {
            width: width.unwrap_or(0),
            height: height.unwrap_or(0),
            max_depth: Some(*max_depth),
            cutoff: Some(*cutoff),
            ambient: Some(*ambient),
            accel: accel.to_string(),
            spp: Some(*spp),
            aa: aa.to_string(),
            aa_threshold: Some(*aa_threshold),
            aa_max_depth: Some(*aa_max_depth),
            octree: Some(v1::OctreeSettings {
                max_objects: Some(u32::try_from(*max_objects).unwrap_or(u32::MAX)),
                max_depth: Some(*tree_depth),
                maps: maps.to_string(),
            }),
        }
    }
}

/// Counters to wire pairs, in the renderer's order.
pub fn counters_to_wire(c: &Counters) -> Vec<v1::Counter> {
    c.to_pairs()
        .into_iter()
        .map(|(name, value)| v1::Counter {
            name: name.to_string(),
            value,
        })
        .collect()
}

/// Wire pairs to counters; unknown names are ignored by the renderer's `from_pairs`.
pub fn counters_from_wire(c: &[v1::Counter]) -> Counters {
    let pairs: Vec<(String, u64)> = c.iter().map(|p| (p.name.clone(), p.value)).collect();
    Counters::from_pairs(&pairs)
}

/// RGB pixels to the flat wire layout (r, g, b per pixel).
pub fn pixels_to_wire(px: &[[f32; 3]]) -> Vec<f32> {
    px.iter().flatten().copied().collect()
}

/// The flat wire layout back to RGB pixels.
pub fn pixels_from_wire(flat: &[f32]) -> Result<Vec<[f32; 3]>, ConvertError> {
    if !flat.len().is_multiple_of(3) {
        return Err(ConvertError::RaggedPixels(flat.len()));
    }
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// A result's pixels in `enc`, as the `(pixels, packed)` fields of a
/// `CompleteTaskRequest`: floats for F32, else 8-bit bytes quantised as the PNG
/// writer quantises ([`octofarm_shared::image_out::to_u8`]), LZ4-compressed for RGB8_LZ4.
pub fn encode_pixels(px: &[[f32; 3]], enc: v1::PixelEncoding) -> (Vec<f32>, Vec<u8>) {
    use octofarm_shared::image_out::to_rgb8;
    match enc {
        v1::PixelEncoding::F32 => (pixels_to_wire(px), Vec::new()),
        v1::PixelEncoding::Rgb8 => (Vec::new(), to_rgb8(px)),
        v1::PixelEncoding::Rgb8Lz4 => (Vec::new(), lz4_flex::block::compress(&to_rgb8(px))),
    }
}

/// A result's pixels as they came: 8-bit bytes (RGB8, RGB8_LZ4) or floats (F32).
#[derive(Debug, Clone, PartialEq)]
pub enum ResultPixels {
    /// r, g, b bytes per pixel, quantised as the PNG writer quantises.
    Rgb8(Vec<u8>),
    /// Linear RGB per pixel.
    F32(Vec<[f32; 3]>),
}

impl ResultPixels {
    /// How many pixels.
    pub fn len(&self) -> usize {
        match self {
            ResultPixels::Rgb8(b) => b.len() / 3,
            ResultPixels::F32(p) => p.len(),
        }
    }

    /// True when there is no pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The pixels of a `CompleteTaskRequest` (`encoding`, `pixels`, `packed`) for a lease of
/// `expected` pixels: 8-bit encodings stay 8-bit (the bytes the PNG will hold), F32 stays
/// floats. A packed buffer of the wrong size is refused; LZ4 never allocates more than the
/// lease's size. (Float sizes are the master's check: it knows the lease.)
pub fn decode_pixels(
    encoding: i32,
    floats: &[f32],
    packed: &[u8],
    expected: usize,
) -> Result<ResultPixels, ConvertError> {
    let enc = v1::PixelEncoding::try_from(encoding)
        .map_err(|_| ConvertError::UnknownEncoding(encoding))?;
    if enc == v1::PixelEncoding::F32 {
        return pixels_from_wire(floats).map(ResultPixels::F32);
    }
    if !floats.is_empty() {
        return Err(ConvertError::BothPixelForms);
    }
    let want = expected * 3;
    let size_error = |got| ConvertError::PackedSize {
        expected: want,
        got,
        pixels: expected,
    };
    if enc == v1::PixelEncoding::Rgb8Lz4 {
        let mut out = vec![0u8; want];
        let n = lz4_flex::block::decompress_into(packed, &mut out)
            .map_err(|e| ConvertError::BadLz4(e.to_string()))?;
        if n != want {
            return Err(size_error(n));
        }
        Ok(ResultPixels::Rgb8(out))
    } else if packed.len() != want {
        Err(size_error(packed.len()))
    } else {
        Ok(ResultPixels::Rgb8(packed.to_vec()))
    }
}

/// Content hash of a scene: 64-bit FNV-1a of the bytes, then the length, as hex
/// (`"<16 hex>-<len>"`). Stable across platforms and Rust versions; used only as a cache
/// key between a master and its workers, not against adversaries.
pub fn scene_hash(bytes: &[u8]) -> String {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let h = bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME));
    format!("{h:016x}-{}", bytes.len())
}

impl v1::JobState {
    /// True for FINISHED, CANCELLED and FAILED: nothing will change any more.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            v1::JobState::Finished | v1::JobState::Cancelled | v1::JobState::Failed
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use octofarm_shared::image_out::to_u8;

    #[test]
    fn every_8bit_value_comes_back_to_itself() {
        // Proves: v / 255 quantises to v again, so an RGB8 result gives the PNG that the
        // float result gives.
        for v in 0..=255u8 {
            assert_eq!(to_u8(f32::from(v) / 255.0), v);
        }
    }

    #[test]
    fn packed_encodings_give_the_float_encodings_png_bytes() {
        // Proves: for every encoding, decode(encode(px)) quantises like px, including
        // out-of-range and half-step values; RGB8_LZ4 is smaller on a flat row.
        let px: Vec<[f32; 3]> = (0..700)
            .map(|i| {
                let x = i as f32 / 350.0 - 0.5;
                [
                    x,
                    (i % 7) as f32 / 255.0 + 0.5 / 255.0,
                    if i < 600 { 0.25 } else { 9.0 },
                ]
            })
            .collect();
        let want: Vec<[u8; 3]> = px.iter().map(|p| p.map(to_u8)).collect();
        for enc in [
            v1::PixelEncoding::F32,
            v1::PixelEncoding::Rgb8,
            v1::PixelEncoding::Rgb8Lz4,
        ] {
            let (floats, packed) = encode_pixels(&px, enc);
            let got: Vec<[u8; 3]> = match decode_pixels(enc as i32, &floats, &packed, px.len()) {
                Ok(ResultPixels::F32(back)) => back.iter().map(|p| p.map(to_u8)).collect(),
                Ok(ResultPixels::Rgb8(back)) => {
                    back.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
                }
                Err(e) => panic!("{enc:?}: {e}"),
            };
            assert_eq!(got, want, "{enc:?}");
        }
        let flat = vec![[0.5f32; 3]; 1000];
        let (_, lz) = encode_pixels(&flat, v1::PixelEncoding::Rgb8Lz4);
        assert!(lz.len() < 100, "{} bytes", lz.len());
    }

    #[test]
    fn bad_packed_results_are_refused() {
        // Proves: wrong sizes (short, long, decompressing to the wrong size), garbage
        // LZ4, an unknown encoding and both forms at once are errors, not images.
        let px = vec![[0.5f32; 3]; 10];
        let (_, rgb) = encode_pixels(&px, v1::PixelEncoding::Rgb8);
        let (_, lz) = encode_pixels(&px, v1::PixelEncoding::Rgb8Lz4);
        let rgb8 = v1::PixelEncoding::Rgb8 as i32;
        let lz4 = v1::PixelEncoding::Rgb8Lz4 as i32;
        assert!(matches!(
            decode_pixels(rgb8, &[], &rgb[..29], 10),
            Err(ConvertError::PackedSize { .. })
        ));
        assert!(decode_pixels(rgb8, &[], &rgb, 11).is_err());
        assert!(decode_pixels(lz4, &[], &lz, 11).is_err());
        assert!(decode_pixels(lz4, &[], &lz, 9).is_err());
        assert!(decode_pixels(lz4, &[], &[0xff; 40], 10).is_err());
        assert!(decode_pixels(lz4, &[], &[], 10).is_err());
        assert!(matches!(
            decode_pixels(77, &[], &rgb, 10),
            Err(ConvertError::UnknownEncoding(77))
        ));
        assert!(matches!(
            decode_pixels(rgb8, &[0.5; 30], &rgb, 10),
            Err(ConvertError::BothPixelForms)
        ));
        assert_eq!(decode_pixels(lz4, &[], &lz, 10).unwrap().len(), 10);
    }

    #[test]
    fn settings_round_trip_keeps_every_field() {
        // Proves: every pixel-affecting setting survives wire and back (threads is the
        // worker's own and is not carried).
        let s = RenderSettings {
            width: Some(64),
            height: Some(48),
            max_depth: 3,
            cutoff: 0.25,
            ambient: 0.5,
            accel: "brute".parse().unwrap(),
            octree: OctreeParams {
                max_objects: 3,
                max_depth: 5,
                maps: "12".parse().unwrap(),
            },
            threads: 0,
            spp: 4,
            aa: "adaptive".parse().unwrap(),
            aa_threshold: 0.125,
            aa_max_depth: 2,
        };
        let back = RenderSettings::try_from(&v1::RenderSettings::from(&s)).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn unset_settings_are_defaults() {
        let s = RenderSettings::try_from(&v1::RenderSettings::default()).unwrap();
        let d = RenderSettings::default();
        assert_eq!(s.width, None);
        assert_eq!(s.max_depth, d.max_depth);
        assert_eq!(s.cutoff, d.cutoff);
    }

    #[test]
    fn unknown_accel_is_refused() {
        let w = v1::RenderSettings {
            accel: "no-such-accel".into(),
            ..Default::default()
        };
        let e = RenderSettings::try_from(&w).unwrap_err();
        assert!(matches!(e, ConvertError::UnknownName { .. }));
        // Said once: "unknown accelerator `no-such-accel`: expected one of ...".
        let text = e.to_string();
        assert_eq!(text.matches("unknown accelerator").count(), 1, "{text}");
        assert!(
            text.contains("no-such-accel") && text.contains("expected one of"),
            "{text}"
        );
    }

    #[test]
    fn pixels_round_trip_and_ragged_is_refused() {
        let px = vec![[1.0, 2.0, 3.0], [0.5, 0.25, 0.125]];
        assert_eq!(pixels_from_wire(&pixels_to_wire(&px)).unwrap(), px);
        assert_eq!(
            pixels_from_wire(&[1.0, 2.0]),
            Err(ConvertError::RaggedPixels(2))
        );
    }

    #[test]
    fn scene_hash_is_stable() {
        assert_eq!(scene_hash(b""), "cbf29ce484222325-0");
        assert_ne!(scene_hash(b"a"), scene_hash(b"b"));
    }
}
