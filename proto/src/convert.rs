//! Wire <-> domain conversions, all in one place.
//!
//! Owns: `RenderSettings` both ways, counters, flat pixel packing, job-state mapping helpers
//! and the scene content hash. Must not touch: any policy (defaults for rows per task,
//! timeouts) — callers decide those.

use crate::v1;
use octofarm_shared::{Counters, RenderSettings};

/// A wire message that does not map onto the domain.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConvertError {
    /// `RenderSettings.accel` names no accelerator.
    #[error("unknown accelerator {name:?}: {message}")]
    UnknownAccel {
        /// The name that was sent.
        name: String,
        /// The renderer's explanation.
        message: String,
    },
    /// A pixel buffer is not a multiple of 3 floats.
    #[error("pixel buffer of {0} floats is not RGB triples")]
    RaggedPixels(usize),
}

impl TryFrom<&v1::RenderSettings> for RenderSettings {
    type Error = ConvertError;

    /// Unset wire fields keep `RenderSettings::default()`; `threads` is the worker's business
    /// and stays at its default (0 = all).
    fn try_from(w: &v1::RenderSettings) -> Result<Self, Self::Error> {
        let mut s = RenderSettings::default();
        s.width = (w.width != 0).then_some(w.width);
        s.height = (w.height != 0).then_some(w.height);
        if let Some(d) = w.max_depth {
            s.max_depth = d;
        }
        if let Some(c) = w.cutoff {
            s.cutoff = c;
        }
        if let Some(a) = w.ambient {
            s.ambient = a;
        }
        if !w.accel.is_empty() {
            s.accel = w.accel.parse().map_err(|e| ConvertError::UnknownAccel {
                name: w.accel.clone(),
                message: format!("{e}"),
            })?;
        }
        Ok(s)
    }
}

impl From<&RenderSettings> for v1::RenderSettings {
    /// Every field explicit, so the worker renders exactly what the client asked.
    fn from(s: &RenderSettings) -> Self {
        v1::RenderSettings {
            width: s.width.unwrap_or(0),
            height: s.height.unwrap_or(0),
            max_depth: Some(s.max_depth),
            cutoff: Some(s.cutoff),
            ambient: Some(s.ambient),
            accel: s.accel.to_string(),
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
    if flat.len() % 3 != 0 {
        return Err(ConvertError::RaggedPixels(flat.len()));
    }
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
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

    #[test]
    fn settings_round_trip_keeps_every_field() {
        let mut s = RenderSettings::default();
        s.width = Some(64);
        s.height = Some(48);
        s.max_depth = 3;
        s.cutoff = 0.25;
        s.ambient = 0.5;
        let w = v1::RenderSettings::from(&s);
        let back = RenderSettings::try_from(&w).unwrap();
        assert_eq!(back.width, Some(64));
        assert_eq!(back.height, Some(48));
        assert_eq!(back.max_depth, 3);
        assert_eq!(back.cutoff, 0.25);
        assert_eq!(back.ambient, 0.5);
        assert_eq!(back.accel.to_string(), s.accel.to_string());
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
        assert!(matches!(
            RenderSettings::try_from(&w),
            Err(ConvertError::UnknownAccel { .. })
        ));
    }

    #[test]
    fn pixels_round_trip_and_ragged_is_refused() {
        let px = vec![[1.0, 2.0, 3.0], [0.5, 0.25, 0.125]];
        assert_eq!(pixels_from_wire(&pixels_to_wire(&px)).unwrap(), px);
        assert_eq!(pixels_from_wire(&[1.0, 2.0]), Err(ConvertError::RaggedPixels(2)));
    }

    #[test]
    fn scene_hash_is_stable() {
        assert_eq!(scene_hash(b""), "cbf29ce484222325-0");
        assert_ne!(scene_hash(b"a"), scene_hash(b"b"));
    }
}
