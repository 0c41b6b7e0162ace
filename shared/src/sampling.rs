//! Antialiasing: where inside a pixel the eye rays go and how their colours
//! are averaged. Owns the sample pattern (`--spp` stratified jitter, `--aa
//! adaptive` Whitted-style corner subdivision), the per-pixel seed and the box
//! filter; must not trace rays itself (it is handed a `sample(x, y)` closure)
//! or choose which pixels to render (see `render`).
//!
//! Determinism: every sample position is a pure function of the pixel
//! `(i, j)`, the sample index and the settings, and every colour a pure
//! function of its position, so farm and local renders are byte-identical.
//! Adaptive AA reuses the corners a pixel shares with its left neighbour
//! when that neighbour was rendered just before it (same chunk): the pixels
//! do not change, only the ray counts depend on the split into chunks.
//!
//! | mode | samples of pixel `(i, j)` |
//! |---|---|
//! | `none`, `spp 1` | the centre `(i + 0.5, j + 0.5)`: the render before antialiasing existed |
//! | `none`, `spp N` | `N` jittered samples in a `cols x rows` grid of strata (`cols * rows = N`, see [`strata`]) |
//! | `adaptive` | the 4 corners; a square whose corners differ by more than the threshold (max over channels) is split in 4, down to `--aa-max-depth` levels |

use crate::counters::Counters;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// How a pixel is sampled (the `--aa` flag).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AaMode {
    /// `--spp` stratified jittered samples (1 = the pixel centre).
    #[default]
    None,
    /// Whitted's adaptive subdivision of the pixel square from its corners.
    Adaptive,
}

impl AaMode {
    /// Every accepted name, for help and error messages.
    pub const NAMES: &'static [&'static str] = &["none", "adaptive"];
}

impl std::fmt::Display for AaMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            AaMode::None => "none",
            AaMode::Adaptive => "adaptive",
        })
    }
}

impl std::str::FromStr for AaMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(AaMode::None),
            "adaptive" => Ok(AaMode::Adaptive),
            _ => Err(format!(
                "unknown antialiasing mode `{s}`: expected one of {}",
                AaMode::NAMES.join(", ")
            )),
        }
    }
}

/// Largest `--spp`.
pub const MAX_SPP: u32 = 1024;
/// Deepest `--aa-max-depth`: 6 levels split a pixel into 64 x 64 squares.
pub const MAX_AA_DEPTH: u32 = 6;

/// The strata grid `(cols, rows)` of `n` samples: `cols * rows = n` with
/// `rows` the largest divisor of `n` not above `sqrt(n)` (a square grid when
/// `n` is a square, `2 x 4` for 8, `n x 1` for a prime).
pub fn strata(n: u32) -> (u32, u32) {
    let mut rows = (n as f64).sqrt() as u32;
    while rows > 1 && !n.is_multiple_of(rows) {
        rows -= 1;
    }
    let rows = rows.max(1);
    (n / rows, rows)
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash of `x`.
#[inline]
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Two uniform numbers in `[0, 1)` for sample `s` of pixel `(i, j)`: the
/// seed is a hash of nothing but these three numbers.
#[inline]
pub fn jitter(i: u32, j: u32, s: u32) -> (f64, f64) {
    let h = mix(mix((u64::from(i) << 32) | u64::from(j)) ^ u64::from(s));
    let g = mix(h);
    // The top 53 bits, scaled: exactly representable, always below 1.
    let unit = |v: u64| (v >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    (unit(h), unit(g))
}

/// How every pixel of a render is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampler {
    /// The mode.
    pub aa: AaMode,
    /// Samples per pixel for [`AaMode::None`].
    pub spp: u32,
    /// Largest per-channel difference of corners left unsplit (adaptive).
    pub threshold: f64,
    /// Levels of subdivision allowed (adaptive; 0 = corners only).
    pub max_depth: u32,
}

/// Per-thread scratch of the adaptive sampler: corner colours of the current
/// pixel on its finest lattice, stamped so that no clearing is needed.
#[derive(Debug, Default)]
pub struct Scratch {
    stamp: u32,
    cells: Vec<(u32, DVec3)>,
    /// The pixel the cells were last filled for.
    last: Option<(u32, u32)>,
}

impl Sampler {
    /// Colour of pixel `(i, j)`: the box-filtered average of `sample(x, y, c)`
    /// (image point in pixel units) over this sampler's pattern.
    pub fn pixel<F>(
        &self,
        i: u32,
        j: u32,
        scratch: &mut Scratch,
        c: &mut Counters,
        mut sample: F,
    ) -> DVec3
    where
        F: FnMut(f64, f64, &mut Counters) -> DVec3,
    {
        let (x0, y0) = (f64::from(i), f64::from(j));
        match self.aa {
            AaMode::None if self.spp <= 1 => sample(x0 + 0.5, y0 + 0.5, c),
            AaMode::None => {
                // 1. One jittered sample in each stratum, 2. the plain mean.
                let (cols, rows) = strata(self.spp);
                let mut sum = DVec3::ZERO;
                for s in 0..self.spp {
                    let (u, v) = jitter(i, j, s);
                    let (cx, cy) = (f64::from(s % cols), f64::from(s / cols));
                    sum += sample(
                        x0 + (cx + u) / f64::from(cols),
                        y0 + (cy + v) / f64::from(rows),
                        c,
                    );
                }
                sum / f64::from(self.spp)
            }
            AaMode::Adaptive => self.adaptive(i, j, scratch, c, &mut sample),
        }
    }

    /// Whitted's adaptive antialiasing of one pixel.
    fn adaptive<F>(
        &self,
        i: u32,
        j: u32,
        scratch: &mut Scratch,
        c: &mut Counters,
        sample: &mut F,
    ) -> DVec3
    where
        F: FnMut(f64, f64, &mut Counters) -> DVec3,
    {
        // The finest lattice has `side` points a side; corner (a, b) of it
        // lies at (i + a / n, j + b / n) with n = side - 1.
        let n = 1u32 << self.max_depth;
        let side = (n + 1) as usize;
        if scratch.cells.len() < side * side {
            scratch.cells.resize(side * side, (0, DVec3::ZERO));
        }
        scratch.stamp = scratch.stamp.wrapping_add(1);
        if scratch.stamp == 0 {
            // Wrapped: old stamps could collide, so forget them.
            scratch.cells.iter_mut().for_each(|e| e.0 = 0);
            scratch.stamp = 1;
        }
        // The left neighbour's right edge is this pixel's left edge: the
        // same lattice points (x = (i - 1) + n/n = i exactly), so the same
        // rays and the same colours. Only the ray counts depend on it.
        if scratch.last == Some((i.wrapping_sub(1), j)) {
            let old = scratch.stamp.wrapping_sub(1);
            for b in 0..side {
                let (stamp, col) = scratch.cells[b * side + side - 1];
                if stamp == old && old != 0 {
                    scratch.cells[b * side] = (scratch.stamp, col);
                }
            }
        }
        scratch.last = Some((i, j));
        let mut at = Lattice {
            i,
            j,
            n,
            side,
            scratch,
            sample,
        };
        let corners = [
            at.get(0, 0, c),
            at.get(n, 0, c),
            at.get(0, n, c),
            at.get(n, n, c),
        ];
        at.square(0, 0, n, corners, self.threshold, c)
    }
}

/// One pixel's lattice of corner samples, each traced at most once.
struct Lattice<'s, 'f, F> {
    i: u32,
    j: u32,
    n: u32,
    side: usize,
    scratch: &'s mut Scratch,
    sample: &'f mut F,
}

impl<F> Lattice<'_, '_, F>
where
    F: FnMut(f64, f64, &mut Counters) -> DVec3,
{
    /// The colour at lattice point `(a, b)`, traced on first use.
    fn get(&mut self, a: u32, b: u32, c: &mut Counters) -> DVec3 {
        let k = b as usize * self.side + a as usize;
        let (stamp, col) = self.scratch.cells[k];
        if stamp == self.scratch.stamp {
            return col;
        }
        let n = f64::from(self.n);
        let col = (self.sample)(
            f64::from(self.i) + f64::from(a) / n,
            f64::from(self.j) + f64::from(b) / n,
            c,
        );
        self.scratch.cells[k] = (self.scratch.stamp, col);
        col
    }

    /// Mean colour of the square with top-left lattice point `(a, b)` and
    /// side `s`, given its corners `[tl, tr, bl, br]`.
    fn square(
        &mut self,
        a: u32,
        b: u32,
        s: u32,
        k: [DVec3; 4],
        threshold: f64,
        c: &mut Counters,
    ) -> DVec3 {
        // 1. Flat enough (or as small as allowed): the corners' mean.
        let lo = k[0].min(k[1]).min(k[2]).min(k[3]);
        let hi = k[0].max(k[1]).max(k[2]).max(k[3]);
        if s == 1 || (hi - lo).max_element() <= threshold {
            return (k[0] + k[1] + k[2] + k[3]) * 0.25;
        }
        // 2. Otherwise split in four, sharing the five new points.
        c.aa_squares_split += 1;
        let h = s / 2;
        let top = self.get(a + h, b, c);
        let left = self.get(a, b + h, c);
        let mid = self.get(a + h, b + h, c);
        let right = self.get(a + s, b + h, c);
        let bottom = self.get(a + h, b + s, c);
        let q = [
            self.square(a, b, h, [k[0], top, left, mid], threshold, c),
            self.square(a + h, b, h, [top, k[1], mid, right], threshold, c),
            self.square(a, b + h, h, [left, mid, k[2], bottom], threshold, c),
            self.square(a + h, b + h, h, [mid, right, bottom, k[3]], threshold, c),
        ];
        (q[0] + q[1] + q[2] + q[3]) * 0.25
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strata_are_square_when_they_can_be() {
        assert_eq!(strata(1), (1, 1));
        assert_eq!(strata(16), (4, 4));
        assert_eq!(strata(8), (4, 2));
        assert_eq!(strata(7), (7, 1));
        assert_eq!(strata(1024), (32, 32));
    }

    #[test]
    fn jitter_is_in_the_unit_square_and_depends_on_every_input() {
        let a = jitter(3, 4, 5);
        assert!((0.0..1.0).contains(&a.0) && (0.0..1.0).contains(&a.1));
        assert_eq!(a, jitter(3, 4, 5));
        assert_ne!(a, jitter(4, 3, 5));
        assert_ne!(a, jitter(3, 4, 6));
    }

    #[test]
    fn one_sample_is_the_centre_and_samples_stay_in_their_strata() {
        let mut c = Counters::default();
        let mut scratch = Scratch::default();
        let one = Sampler {
            aa: AaMode::None,
            spp: 1,
            threshold: 0.0,
            max_depth: 0,
        };
        let p = one.pixel(2, 7, &mut scratch, &mut c, |x, y, _| DVec3::new(x, y, 0.0));
        assert_eq!((p.x, p.y), (2.5, 7.5));
        let sixteen = Sampler { spp: 16, ..one };
        let mut seen = Vec::new();
        sixteen.pixel(2, 7, &mut scratch, &mut c, |x, y, _| {
            seen.push(((x - 2.0) * 4.0, (y - 7.0) * 4.0));
            DVec3::ZERO
        });
        for (s, (x, y)) in seen.iter().enumerate() {
            assert_eq!((x.floor() as usize, y.floor() as usize), (s % 4, s / 4));
        }
    }

    #[test]
    fn adaptive_splits_only_across_an_edge() {
        let mut c = Counters::default();
        let mut scratch = Scratch::default();
        let aa = Sampler {
            aa: AaMode::Adaptive,
            spp: 1,
            threshold: 0.1,
            max_depth: 3,
        };
        let mut rays = 0;
        // Flat: the four corners only.
        let flat = aa.pixel(0, 0, &mut scratch, &mut c, |_, _, _| {
            rays += 1;
            DVec3::ONE
        });
        assert_eq!((flat, rays), (DVec3::ONE, 4));
        // A vertical edge at x = 0.3: the mean converges on the covered area.
        let edge = aa.pixel(0, 0, &mut scratch, &mut c, |x, _, _| {
            DVec3::splat(f64::from(u8::from(x < 0.3)))
        });
        assert!((edge.x - 0.3).abs() < 0.13, "{edge}");
        assert!(c.aa_squares_split > 0);
    }
}
