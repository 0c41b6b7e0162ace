//! A leaf's triangles four at a time: at the build every leaf's triangles
//! are copied into blocks of [`LANES`] in structure-of-arrays form (vertex,
//! axis, lane), and one ray is tested against a whole block with the
//! watertight test of `geometry::intersect_sheared`, lane by lane the same
//! operations in the same order, so every lane's `t` and barycentrics are
//! bit-identical to the single test's (two lanes per SSE2 register on
//! x86-64, lane by lane elsewhere; no fused multiply-add is ever formed). Owns the blocks and the
//! block test; must not walk, mailbox, or decide which hit wins.

use super::build::NONE;
use crate::geometry::Shear;
use glam::DVec3;

/// Triangles in a block.
pub const LANES: usize = 4;

/// Up to [`LANES`] triangles: `p[vertex][axis][lane]`, and each lane's
/// object index ([`NONE`] for an empty lane, whose vertices are all zero:
/// its edge functions are zero, so it is edge-on and never hit).
#[derive(Debug, Clone, Copy)]
pub struct TriBlock {
    /// Vertex coordinates by vertex, axis, lane.
    pub p: [[[f64; LANES]; 3]; 3],
    /// Object index per lane.
    pub ids: [u32; LANES],
}

impl TriBlock {
    /// A block of `tris` (object index and vertices; at most [`LANES`]).
    pub fn new(tris: &[(u32, [DVec3; 3])]) -> TriBlock {
        assert!(tris.len() <= LANES, "a block holds {LANES} triangles");
        let mut b = TriBlock {
            p: [[[0.0; LANES]; 3]; 3],
            ids: [NONE; LANES],
        };
        for (l, (j, v)) in tris.iter().enumerate() {
            b.ids[l] = *j;
            for (k, vk) in v.iter().enumerate() {
                for a in 0..3 {
                    b.p[k][a][l] = vk[a];
                }
            }
        }
        b
    }
}

/// What a block test found: bit `l` of `ok` is set when lane `l`'s
/// triangle is hit with `tmin < t < tmax`; then `t[l]`, and the edge
/// functions `v[l]`, `w[l]` and their sum `det[l]` (the barycentrics are
/// `v / det`, `w / det`). The arrays are filled only when `ok` is not 0.
#[derive(Debug, Clone, Copy)]
pub struct BlockHits {
    /// Lanes hit in range, one bit each.
    pub ok: u32,
    /// Distance.
    pub t: [f64; LANES],
    /// Second edge function.
    pub v: [f64; LANES],
    /// Third edge function.
    pub w: [f64; LANES],
    /// Sum of the edge functions.
    pub det: [f64; LANES],
}

impl BlockHits {
    /// Lane `l`'s barycentrics, as `intersect_sheared` computes them.
    #[inline(always)]
    pub fn uv(&self, l: usize) -> (f64, f64) {
        (self.v[l] / self.det[l], self.w[l] / self.det[l])
    }
}

/// The ray from `origin` with shear `sh` against every lane of `b`.
#[inline(always)]
pub fn test(b: &TriBlock, origin: DVec3, sh: &Shear, tmin: f64, tmax: f64) -> BlockHits {
    // The axis permutation as constants, as `intersect_sheared` has it (the
    // branch is the same for every block a ray meets).
    match sh.k {
        [1, 2, 0] => lanes::sheared::<1, 2, 0>(b, origin, sh, tmin, tmax),
        [2, 1, 0] => lanes::sheared::<2, 1, 0>(b, origin, sh, tmin, tmax),
        [2, 0, 1] => lanes::sheared::<2, 0, 1>(b, origin, sh, tmin, tmax),
        [0, 2, 1] => lanes::sheared::<0, 2, 1>(b, origin, sh, tmin, tmax),
        [0, 1, 2] => lanes::sheared::<0, 1, 2>(b, origin, sh, tmin, tmax),
        _ => lanes::sheared::<1, 0, 2>(b, origin, sh, tmin, tmax),
    }
}

/// The block test on x86-64: two lanes per SSE2 register (SSE2 is part of
/// the baseline target, so no feature detection), comparison masks read
/// with `movmskpd`.
#[cfg(target_arch = "x86_64")]
mod lanes {
    use super::{BlockHits, LANES, TriBlock};
    use crate::geometry::Shear;
    use core::arch::x86_64::*;
    use glam::DVec3;

    /// [`super::test`] for the axes `KX`, `KY`, `KZ`: `intersect_sheared`'s
    /// steps on each lane, in the same order.
    #[inline(always)]
    pub fn sheared<const KX: usize, const KY: usize, const KZ: usize>(
        b: &TriBlock,
        origin: DVec3,
        sh: &Shear,
        tmin: f64,
        tmax: f64,
    ) -> BlockHits {
        // SAFETY: SSE2 is part of every x86-64 target (the intrinsics are
        // `unsafe` only for their `#[target_feature]`); each store writes
        // two doubles into a two-double array.
        unsafe {
            let o = origin.to_array();
            let [sx, sy, sz] = sh.s;
            let (sx, sy, sz) = (_mm_set1_pd(sx), _mm_set1_pd(sy), _mm_set1_pd(sz));
            let zero = _mm_setzero_pd();
            let mut h = BlockHits {
                ok: 0,
                t: [0.0; LANES],
                v: [0.0; LANES],
                w: [0.0; LANES],
                det: [0.0; LANES],
            };
            // Per pair of lanes: 1. vertices relative to the origin, sheared so
            // the ray runs along +z; 2. edge functions, mixed signs outside.
            let mut z = [[zero; 3]; 2];
            let mut e = [[zero; 3]; 2];
            let mut inside = 0;
            for half in 0..2 {
                let rel = |k: usize, a: usize| {
                    let p = &b.p[k][a];
                    _mm_sub_pd(
                        _mm_set_pd(p[2 * half + 1], p[2 * half]),
                        _mm_set1_pd(o[a]),
                    )
                };
                let (az, bz, cz) = (rel(0, KZ), rel(1, KZ), rel(2, KZ));
                let shear = |k: usize, kz: __m128d| {
                    (
                        _mm_sub_pd(rel(k, KX), _mm_mul_pd(sx, kz)),
                        _mm_sub_pd(rel(k, KY), _mm_mul_pd(sy, kz)),
                    )
                };
                let ((ax, ay), (bx, by), (cx, cy)) = (shear(0, az), shear(1, bz), shear(2, cz));
                let u = _mm_sub_pd(_mm_mul_pd(cx, by), _mm_mul_pd(cy, bx));
                let v = _mm_sub_pd(_mm_mul_pd(ax, cy), _mm_mul_pd(ay, cx));
                let w = _mm_sub_pd(_mm_mul_pd(bx, ay), _mm_mul_pd(by, ax));
                let neg = _mm_or_pd(
                    _mm_or_pd(_mm_cmplt_pd(u, zero), _mm_cmplt_pd(v, zero)),
                    _mm_cmplt_pd(w, zero),
                );
                let pos = _mm_or_pd(
                    _mm_or_pd(_mm_cmpgt_pd(u, zero), _mm_cmpgt_pd(v, zero)),
                    _mm_cmpgt_pd(w, zero),
                );
                inside |= (!_mm_movemask_pd(_mm_and_pd(neg, pos)) & 3) << (2 * half);
                z[half] = [az, bz, cz];
                e[half] = [u, v, w];
            }
            // Most blocks a ray meets have no lane inside: no division then.
            if inside == 0 {
                return h;
            }
            let mut ok = 0;
            for half in 0..2 {
                let [u, v, w] = e[half];
                let [az, bz, cz] = z[half];
                // 3. Distance from the scaled z of the vertices, then the range test.
                let det = _mm_add_pd(_mm_add_pd(u, v), w);
                let num = _mm_add_pd(
                    _mm_add_pd(
                        _mm_mul_pd(u, _mm_mul_pd(sz, az)),
                        _mm_mul_pd(v, _mm_mul_pd(sz, bz)),
                    ),
                    _mm_mul_pd(w, _mm_mul_pd(sz, cz)),
                );
                let t = _mm_div_pd(num, det);
                let good = _mm_and_pd(
                    _mm_and_pd(_mm_cmpneq_pd(det, zero), _mm_cmpgt_pd(t, _mm_set1_pd(tmin))),
                    _mm_cmplt_pd(t, _mm_set1_pd(tmax)),
                );
                ok |= _mm_movemask_pd(good) << (2 * half);
                let store = |to: &mut [f64; LANES], x: __m128d| {
                    let mut pair = [0.0; 2];
                    _mm_storeu_pd(pair.as_mut_ptr(), x);
                    to[2 * half..2 * half + 2].copy_from_slice(&pair);
                };
                store(&mut h.t, t);
                store(&mut h.v, v);
                store(&mut h.w, w);
                store(&mut h.det, det);
            }
            h.ok = ok as u32 & inside as u32;
            h
        }
    }
}

/// The block test elsewhere: one lane at a time.
#[cfg(not(target_arch = "x86_64"))]
mod lanes {
    pub use super::portable::sheared;
}

/// The block test lane by lane in plain `f64`: the other targets' version,
/// and on x86-64 the tests' second opinion.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
mod portable {
    use super::{BlockHits, LANES, TriBlock};
    use crate::geometry::Shear;
    use glam::DVec3;

    /// [`super::test`] for the axes `KX`, `KY`, `KZ`.
    #[inline(always)]
    pub fn sheared<const KX: usize, const KY: usize, const KZ: usize>(
        b: &TriBlock,
        origin: DVec3,
        sh: &Shear,
        tmin: f64,
        tmax: f64,
    ) -> BlockHits {
        let o = origin.to_array();
        let [sx, sy, sz] = sh.s;
        let mut h = BlockHits {
            ok: 0,
            t: [0.0; LANES],
            v: [0.0; LANES],
            w: [0.0; LANES],
            det: [0.0; LANES],
        };
        for l in 0..LANES {
            let rel = |k: usize, a: usize| b.p[k][a][l] - o[a];
            let (az, bz, cz) = (rel(0, KZ), rel(1, KZ), rel(2, KZ));
            let (ax, ay) = (rel(0, KX) - sx * az, rel(0, KY) - sy * az);
            let (bx, by) = (rel(1, KX) - sx * bz, rel(1, KY) - sy * bz);
            let (cx, cy) = (rel(2, KX) - sx * cz, rel(2, KY) - sy * cz);
            let u = cx * by - cy * bx;
            let v = ax * cy - ay * cx;
            let w = bx * ay - by * ax;
            if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
                continue;
            }
            let det = u + v + w;
            let t = (u * (sz * az) + v * (sz * bz) + w * (sz * cz)) / det;
            if det != 0.0 && t > tmin && t < tmax {
                h.ok |= 1 << l;
                (h.t[l], h.v[l], h.w[l], h.det[l]) = (t, v, w, det);
            }
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Ray, intersect_sheared};

    /// The portable lanes for the ray's axis order.
    fn portable_test(b: &TriBlock, o: DVec3, sh: &Shear, tmin: f64, tmax: f64) -> BlockHits {
        use portable::sheared;
        match sh.k {
            [1, 2, 0] => sheared::<1, 2, 0>(b, o, sh, tmin, tmax),
            [2, 1, 0] => sheared::<2, 1, 0>(b, o, sh, tmin, tmax),
            [2, 0, 1] => sheared::<2, 0, 1>(b, o, sh, tmin, tmax),
            [0, 2, 1] => sheared::<0, 2, 1>(b, o, sh, tmin, tmax),
            [0, 1, 2] => sheared::<0, 1, 2>(b, o, sh, tmin, tmax),
            _ => sheared::<1, 0, 2>(b, o, sh, tmin, tmax),
        }
    }

    /// Every lane answers exactly what the single test answers, for rays of
    /// all six axis permutations, hits and misses, edge-on triangles and
    /// empty lanes.
    #[test]
    fn every_lane_equals_the_single_test_bit_for_bit() {
        let tris: Vec<(u32, [DVec3; 3])> = (0..LANES as u32)
            .map(|j| {
                let s = j as f64 * 0.3;
                (
                    j,
                    [
                        DVec3::new(-1.0 + s, -1.0, 2.0 + s),
                        DVec3::new(1.3, -0.9 + s, 2.2),
                        DVec3::new(0.1, 1.1, 1.9 - s),
                    ],
                )
            })
            .collect();
        let mut edge_on = tris.clone();
        edge_on[1].1 = [DVec3::ZERO, DVec3::X, DVec3::new(2.0, 0.0, 0.0)];
        let blocks = [
            TriBlock::new(&tris),
            TriBlock::new(&edge_on),
            TriBlock::new(&tris[..1]),
        ];
        let mut hits = 0;
        for k in 0..600 {
            let a = k as f64 * 0.37;
            // Directions along each axis in turn, both signs.
            let d = DVec3::new(0.3 * a.cos(), 0.25 * a.sin(), 1.0);
            let d = match k % 6 {
                0 => d,
                1 => -d,
                2 => DVec3::new(d.z, d.x, d.y),
                3 => -DVec3::new(d.z, d.x, d.y),
                4 => DVec3::new(d.y, d.z, d.x),
                _ => -DVec3::new(d.y, d.z, d.x),
            };
            let ray = Ray::new(DVec3::new(0.01 * a.sin(), 0.02, 2.0) - d * 3.0, d);
            let sh = Shear::new(ray.dir);
            for b in &blocks {
                // A near far end on every other ray: lanes fail the range test.
                let tmax = if k % 2 == 0 { 1e9 } else { 3.2 };
                let h = test(b, ray.origin, &sh, 0.0, tmax);
                let p = portable_test(b, ray.origin, &sh, 0.0, tmax);
                assert_eq!(h.ok, p.ok, "the portable lanes agree");
                for l in 0..LANES {
                    let verts = [0, 1, 2].map(|k| DVec3::from_array([0, 1, 2].map(|a| b.p[k][a][l])));
                    let single = intersect_sheared(&verts, ray.origin, &sh, 0.0, tmax);
                    let hit = h.ok >> l & 1 == 1;
                    let lane = hit.then(|| (h.t[l], h.uv(l).0, h.uv(l).1));
                    let other = (p.ok >> l & 1 == 1).then(|| (p.t[l], p.uv(l).0, p.uv(l).1));
                    assert_eq!(lane.map(|x| x.0.to_bits()), other.map(|x| x.0.to_bits()));
                    assert_eq!(lane.map(|x| x.0.to_bits()), single.map(|x| x.0.to_bits()));
                    assert_eq!(lane, single);
                    if b.ids[l] == NONE {
                        assert!(!hit, "an empty lane is never hit");
                    }
                    hits += hit as usize;
                }
            }
        }
        assert!(hits > 100, "the rays must hit some lanes ({hits})");
    }
}
