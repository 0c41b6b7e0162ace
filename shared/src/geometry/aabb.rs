//! Axis-aligned boxes: bounds of shapes and the slab test. Must not know shapes.

use super::Ray;
use glam::DVec3;

/// An axis-aligned box `[min, max]`; empty when any `min > max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (union identity).
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    /// Box spanning two corners.
    pub fn new(min: DVec3, max: DVec3) -> Self {
        Aabb { min, max }
    }

    /// Smallest box holding both.
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// True when no point is inside.
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    /// Box grown to hold `p`.
    pub fn with_point(&self, p: DVec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// The eight corners (corner `k` takes `max` on the axes of `k`'s bits).
    pub fn corners(&self) -> [DVec3; 8] {
        std::array::from_fn(|k| {
            DVec3::new(
                if k & 1 == 0 { self.min.x } else { self.max.x },
                if k & 2 == 0 { self.min.y } else { self.max.y },
                if k & 4 == 0 { self.min.z } else { self.max.z },
            )
        })
    }

    /// Centre point.
    pub fn center(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }

    /// True when the boxes share any point (touching counts).
    pub fn overlaps(&self, o: &Aabb) -> bool {
        self.min.cmple(o.max).all() && o.min.cmple(self.max).all()
    }

    /// Parametric interval `[t0, t1]` of the ray inside the box, clipped to
    /// `[tmin, tmax]`, or `None`. Zero direction components are handled
    /// without `0 * inf` NaNs: such an axis constrains only when the origin is
    /// outside the slab.
    pub fn clip(&self, ray: &Ray, tmin: f64, tmax: f64) -> Option<(f64, f64)> {
        let inv = ray.dir.to_array().map(|d| 1.0 / d);
        self.clip_inv(ray, inv, tmin, tmax)
    }

    /// [`Aabb::clip`] with the reciprocal direction `inv` (`1 / d` per
    /// component; unread where `d` is zero) computed by the caller, who
    /// needs it too.
    #[inline]
    pub fn clip_inv(&self, ray: &Ray, inv: [f64; 3], tmin: f64, tmax: f64) -> Option<(f64, f64)> {
        let mut t = (tmin, tmax);
        // As arrays: a `DVec3` indexed by a loop variable is a match per
        // access, and the loop was not always unrolled.
        let (lo, hi) = (self.min.to_array(), self.max.to_array());
        let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
        // Indexed, not `enumerate`d: the iterator cost ~11 instructions a ray.
        #[allow(clippy::needless_range_loop)]
        for a in 0..3 {
            t = slab_narrow(t, (lo[a], hi[a]), o[a], d[a], inv[a]);
        }
        nonempty(t)
    }
}

/// The interval when it is not empty (`t0 <= t1`).
#[inline(always)]
pub fn nonempty((t0, t1): (f64, f64)) -> Option<(f64, f64)> {
    (t0 <= t1).then_some((t0, t1))
}

/// `t0..t1` narrowed to where `o + t d` (one coordinate of a ray, `inv` =
/// `1 / d`, unread when `d` is zero) lies in `lo..=hi`; a zero `d`
/// constrains only when `o` is outside. The result is empty
/// (`t0 > t1`) when nothing is left, so a clip by several slabs tests once,
/// at the end (narrowing an empty interval leaves it empty: `t0` only
/// grows, `t1` only shrinks). Selects, not branches, on the distances: a
/// ray near the silhouette of a clipped hull took a mispredicted early exit
/// per slab. A NaN distance (a subnormal `d`, whose `inv` is infinite, times
/// zero) narrows nothing, as `f64::max` / `f64::min` ignore it.
#[inline(always)]
pub fn slab_narrow(
    (t0, t1): (f64, f64),
    (lo, hi): (f64, f64),
    o: f64,
    d: f64,
    inv: f64,
) -> (f64, f64) {
    use std::hint::select_unpredictable as select;
    if d == 0.0 {
        return if o < lo || o > hi {
            (f64::INFINITY, f64::NEG_INFINITY)
        } else {
            (t0, t1)
        };
    }
    let (a, b) = ((lo - o) * inv, (hi - o) * inv);
    let swap = a > b;
    let (near, far) = (select(swap, b, a), select(swap, a, b));
    (select(near > t0, near, t0), select(far < t1, far, t1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_parallel_ray_on_the_slab_boundary_has_no_nan() {
        let b = Aabb::new(DVec3::ZERO, DVec3::ONE);
        let r = Ray {
            origin: DVec3::new(-1.0, 0.0, 0.5),
            dir: DVec3::X,
        };
        let (t0, t1) = b.clip(&r, 0.0, f64::INFINITY).unwrap();
        assert_eq!((t0, t1), (1.0, 2.0));
        let miss = Ray {
            origin: DVec3::new(-1.0, 1.5, 0.5),
            dir: DVec3::X,
        };
        assert!(b.clip(&miss, 0.0, f64::INFINITY).is_none());
    }

    /// The clip as it was written before `slab_narrow`: a branch per slab,
    /// leaving at the first that empties the interval.
    fn clip_leaving_early(
        mut t: (f64, f64),
        slabs: &[((f64, f64), f64, f64)],
    ) -> Option<(f64, f64)> {
        for &((lo, hi), o, d) in slabs {
            if d == 0.0 {
                if o < lo || o > hi {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d;
            let (mut near, mut far) = ((lo - o) * inv, (hi - o) * inv);
            if near > far {
                std::mem::swap(&mut near, &mut far);
            }
            t = (t.0.max(near), t.1.min(far));
            if t.0 > t.1 {
                return None;
            }
        }
        Some(t)
    }

    #[test]
    fn narrowing_then_one_test_equals_leaving_at_the_first_empty_slab() {
        // Directions include zero, subnormal (infinite reciprocal) and
        // tiny components; origins on, inside and outside the slabs.
        let dirs = [0.0, -0.0, 5e-324, -5e-324, 1e-300, 0.3, -0.7, 2.0, -1e5];
        let origins = [-2.0, -1.0, 0.0, 0.25, 1.0, 3.0];
        let slabs = [
            (-1.0, 1.0),
            (0.0, 0.5),
            (0.25, 0.25),
            (2.0, 4.0),
            (-3.0, -2.5),
        ];
        let mut cases = Vec::new();
        for &s in &slabs {
            for &o in &origins {
                for &d in &dirs {
                    cases.push((s, o, d));
                }
            }
        }
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut pick = |n: usize| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % n as u64) as usize
        };
        let (mut empty, mut kept) = (0, 0);
        for _ in 0..20_000 {
            let chain: Vec<_> = (0..1 + pick(4)).map(|_| cases[pick(cases.len())]).collect();
            let start = [(0.0, f64::INFINITY), (-1.0, 1.0), (0.5, 0.75)][pick(3)];
            let mut t = start;
            for &(slab, o, d) in &chain {
                t = slab_narrow(t, slab, o, d, 1.0 / d);
            }
            let got = nonempty(t);
            assert_eq!(
                got,
                clip_leaving_early(start, &chain),
                "{start:?} {chain:?}"
            );
            if got.is_some() {
                kept += 1;
            } else {
                empty += 1;
            }
        }
        assert!(empty > 1000 && kept > 1000, "{empty} empty, {kept} kept");
        // An empty interval stays empty, whatever the slab (the early exit
        // passed it on through a zero-direction slab).
        let inside = ((0.0, 0.5), 0.25, 0.0);
        assert_eq!(
            nonempty(slab_narrow(
                (0.5, 0.25),
                inside.0,
                inside.1,
                inside.2,
                f64::NAN
            )),
            None
        );
    }
}
