//! Antialiasing: where inside a pixel the eye rays go and how their colours
//! are averaged. Owns the sample pattern (`--spp` stratified jitter, `--aa
//! adaptive` Whitted-style corner subdivision), the per-pixel seed and the box
//! filter; must not trace rays itself (it is handed a `sample(x, y)` closure)
//! or choose which pixels to render (see `render`).
//!
//! Determinism: every sample position is a pure function of the pixel
//! `(i, j)`, the sample index and the settings, and every colour a pure
//! function of its position, so farm and local renders are byte-identical.
//! Adaptive AA reuses the lattice points a pixel shares with its left and
//! upper neighbours when they were rendered before it in the same tile
//! ([`Scratch::for_tile`]): the pixels do not change, only the ray counts
//! depend on the split into tiles (a one-row farm task shares only along
//! its row).
//!
//! | mode | samples of pixel `(i, j)` |
//! |---|---|
//! | `none`, `spp 1` | the centre `(i + 0.5, j + 0.5)`: the render before antialiasing existed |
//! | `none`, `spp N` | `N` jittered samples in a `cols x rows` grid of strata (`cols * rows = N`, see [`strata`]) |
//! | `adaptive` | the 4 corners; a square of level `k` (a `4^-k` share of the pixel) whose corners, clamped to the display range `[0, 1]`, spread by more than `threshold * 4^k` in some channel is split in 4, down to `--aa-max-depth` levels |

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

/// How much more spread a square needs than its parent to be split: a
/// quarter square is a quarter of its parent's share of the pixel, so the
/// error it can leave in the pixel is a quarter as large for the same spread
/// (the rule is `spread * 4^-level > threshold`). Of the growths measured on
/// `balls-3` and `gears-2` (1, 2, 2.83, 4, 8; `docs/error-vs-time.md`), 4
/// casts the fewest rays for the RMSE of 16 spp: 1.94 M against 2.26 M for 1.
const LEVEL_GROWTH: f64 = 4.0;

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

/// Per-tile scratch of the adaptive sampler: corner colours of the current
/// pixel on its finest lattice, stamped so that no clearing is needed, and
/// the bottom edges of the pixels of the row above (within one tile).
#[derive(Debug, Default)]
pub struct Scratch {
    stamp: u32,
    cells: Vec<(u32, DVec3)>,
    /// The pixel the cells were last filled for.
    last: Option<(u32, u32)>,
    /// First pixel column of the tile (edge sharing only within `x0..x0 + cols`).
    x0: u32,
    /// Pixel columns of the tile (0 = no sharing with the row above).
    cols: u32,
    /// Lattice points on horizontal pixel edges, `cols * n + 1` of them, each
    /// tagged with `line + 1` (the image line `y = line` it lies on; 0 = empty).
    edge: Vec<(u32, DVec3)>,
}

impl Scratch {
    /// Scratch for a tile of pixel columns `x0..x0 + cols` rendered row by
    /// row, left to right: each pixel reuses the corners its left and upper
    /// neighbours traced.
    pub fn for_tile(x0: u32, cols: u32) -> Scratch {
        Scratch {
            x0,
            cols,
            ..Scratch::default()
        }
    }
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
        // The upper neighbour's bottom edge is this pixel's top edge: again
        // the same lattice points ((j - 1) + n/n = j exactly). Tags keep a
        // point of another line from ever being taken for one of this line.
        let in_tile = scratch.cols > 0 && (scratch.x0..scratch.x0 + scratch.cols).contains(&i);
        let base = (i.wrapping_sub(scratch.x0) * n) as usize;
        if in_tile {
            let len = scratch.cols as usize * n as usize + 1;
            if scratch.edge.len() < len {
                scratch.edge.resize(len, (0, DVec3::ZERO));
            }
            for a in 0..side {
                let (tag, col) = scratch.edge[base + a];
                if tag == j.wrapping_add(1) && tag != 0 {
                    scratch.cells[a] = (scratch.stamp, col);
                }
            }
        }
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
        let colour = at.square(0, 0, n, corners, self.threshold, c);
        // Hand this pixel's traced bottom edge (line j + 1) to the row below.
        if in_tile {
            let stamp = scratch.stamp;
            for a in 0..side {
                let (s, col) = scratch.cells[n as usize * side + a];
                if s == stamp {
                    scratch.edge[base + a] = (j.wrapping_add(2), col);
                }
            }
        }
        colour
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
        // 1. As small as allowed (the contrast is not even computed) or
        //    flat enough: the corners' mean.
        if s == 1 || contrast(&k) <= threshold {
            return (k[0] + k[1] + k[2] + k[3]) * 0.25;
        }
        // 2. Otherwise split in four, sharing the five new points; the
        //    quarters, each a quarter of this square's share of the pixel,
        //    need four times the spread to be split in turn.
        c.aa_squares_split += 1;
        let h = s / 2;
        let threshold = threshold * LEVEL_GROWTH;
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

/// How much the four corners of a square differ: the largest per-channel
/// spread of their colours clamped to `[0, 1]` (display range), so that two
/// over-exposed corners (both shown as white) never count as different.
#[inline]
fn contrast(k: &[DVec3; 4]) -> f64 {
    let d = |v: DVec3| v.clamp(DVec3::ZERO, DVec3::ONE);
    let (a, b, e, f) = (d(k[0]), d(k[1]), d(k[2]), d(k[3]));
    (a.max(b).max(e).max(f) - a.min(b).min(e).min(f)).max_element()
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
    fn a_tile_traces_each_shared_corner_once_and_changes_no_pixel() {
        // Proves: sharing corners with the left and upper neighbours traces
        // every lattice point of a flat tile exactly once, and on a busy
        // pattern gives bit for bit the pixels of unshared sampling.
        let aa = Sampler {
            aa: AaMode::Adaptive,
            spp: 1,
            threshold: 0.1,
            max_depth: 2,
        };
        let (w, h) = (7u32, 5u32);
        let mut c = Counters::default();
        let mut rays = 0;
        let mut tile = Scratch::for_tile(10, w);
        for j in 3..3 + h {
            for i in 10..10 + w {
                aa.pixel(i, j, &mut tile, &mut c, |_, _, _| {
                    rays += 1;
                    DVec3::ONE
                });
            }
        }
        assert_eq!(rays, (w + 1) * (h + 1));
        // A pattern with edges inside pixels, sampled shared and unshared.
        let busy = |x: f64, y: f64, _: &mut Counters| {
            DVec3::new(
                (x * 1.7).sin().abs(),
                f64::from(u8::from((x + y) % 1.3 < 0.6)),
                y * 0.01,
            )
        };
        let (mut shared, mut alone) = (0u64, 0u64);
        let mut tile = Scratch::for_tile(10, w);
        for j in 3..3 + h {
            for i in 10..10 + w {
                let a = aa.pixel(i, j, &mut tile, &mut c, |x, y, c| {
                    shared += 1;
                    busy(x, y, c)
                });
                let b = aa.pixel(i, j, &mut Scratch::default(), &mut c, |x, y, c| {
                    alone += 1;
                    busy(x, y, c)
                });
                assert_eq!(
                    a.to_array().map(f64::to_bits),
                    b.to_array().map(f64::to_bits)
                );
            }
        }
        assert!(shared < alone * 3 / 4, "shared {shared} alone {alone}");
    }

    #[test]
    fn contrast_ignores_overexposure() {
        // Proves: corners all shown as white do not differ; a real step does.
        let white = [
            DVec3::splat(1.0),
            DVec3::splat(3.0),
            DVec3::splat(1.5),
            DVec3::splat(9.0),
        ];
        assert_eq!(contrast(&white), 0.0);
        let step = [
            DVec3::splat(0.2),
            DVec3::splat(3.0),
            DVec3::splat(0.2),
            DVec3::splat(0.2),
        ];
        assert!((contrast(&step) - 0.8).abs() < 1e-15);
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
