//! The light buffer (Haines and Greenberg, "The light buffer: a shadow
//! testing accelerator", 1986): for the shadow rays of one point light,
//! which objects can lie between a point and the light, nearest the light
//! first. Directions from the light are cut by the six faces of a cube
//! around it; on each face the window the scene is seen in is cut into
//! [`CELLS`] x [`CELLS`] cells, and a cell lists every object whose box,
//! seen from the light, may cover it, sorted by `near` (the least distance
//! from the light to the box). A shadow ray from `o` tests only what the
//! cell of `o - light` lists, up to the first entry whose `near` is past
//! the light's distance: an object it can hit has a point on the segment,
//! which the light sees in that direction (within [`MARGIN`] in cell units:
//! the ray's origin is moved off its surface by at most a few billionths
//! of the scene's magnitude, which tilts the segment by far less; objects
//! whose box comes within [`CLOSE`] of the scene's magnitude of the light
//! are tested by every ray instead). Owns the faces, cells and lists (the
//! boxes come from the accelerator); must not test objects or trace rays.

use crate::geometry::Aabb;
use glam::DVec3;

/// Cells along a side of a face's window, at most (see [`MAX_ENTRIES`]).
pub const CELLS: u32 = 64;

/// How far (in face coordinates, where a face spans -1..1) each object's
/// rectangle is grown: far above the tilt of a shadow ray's segment seen
/// from the light from any point further than [`CLOSE`] away.
pub const MARGIN: f64 = 1e-5;

/// Objects whose box comes within this fraction of the scene's magnitude
/// of the light are tested by every shadow ray (the light sees the
/// segment's far end, a few billionths of the magnitude off its line, at a
/// wide angle only from that close).
pub const CLOSE: f64 = 1e-3;

/// Most entries a light's lists may hold (32 MB): the grid is made coarser
/// (down to an eighth of [`CELLS`]) until they fit; if they never do, the
/// light's shadow rays walk.
pub const MAX_ENTRIES: usize = 1 << 21;

/// Most entries all the lights' lists of a render may hold (128 MB): the
/// lights after that have no buffer.
pub const MAX_ENTRIES_ALL: usize = 1 << 23;

/// One object in a cell's list.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry {
    /// No point of the object's box is nearer the light than this.
    pub near: f64,
    /// The object's index in the scene.
    pub object: u32,
}

/// The cells of one face of the cube around the light: the window of face
/// coordinates they cover, and per cell (row-major) its list.
#[derive(Debug, Clone, PartialEq)]
struct Face {
    /// `[u0, u1, v0, v1]`; empty (`u0 > u1`) when nothing is seen on it.
    window: [f64; 4],
    /// Cells along a side of the window.
    n: u32,
    start: Vec<u32>,
    entries: Vec<Entry>,
}

/// The shadow-ray lists of one point light.
#[derive(Debug, Clone, PartialEq)]
pub struct LightBuffer {
    light: DVec3,
    /// Objects every ray tests: boxes around the light or within `CLOSE`
    /// of the magnitude of it.
    always: Vec<u32>,
    faces: Vec<Face>,
    /// How much further than the light's distance an object's `near` may
    /// be and the object still occlude: twice the largest origin offset.
    slack: f64,
}

/// The face (`2 * axis + negative`) a direction `d` from the light falls
/// on, and its face coordinates; `None` for a zero or non-finite `d`.
#[inline]
fn face_of(d: DVec3) -> Option<(usize, f64, f64)> {
    let a = d.abs();
    let axis = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    let d = d.to_array();
    let w = d[axis].abs();
    if !(w > 0.0 && w.is_finite()) {
        return None;
    }
    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
    Some((2 * axis + (d[axis] < 0.0) as usize, d[b] / w, d[c] / w))
}

impl LightBuffer {
    /// The light buffer of a light at `light` for `boxes` (each an object's
    /// index and a box around every point of it a ray can hit), in a scene
    /// whose objects' coordinates are at most `magnitude` (the largest
    /// [`crate::geometry::Shape::magnitude`]). `None` when the lists would
    /// hold more than `max_entries` entries (at most [`MAX_ENTRIES`]) even
    /// on the coarsest grid, or the light is not finite.
    pub fn of(
        light: DVec3,
        magnitude: f64,
        boxes: impl Iterator<Item = (u32, Aabb)>,
        max_entries: usize,
    ) -> Option<LightBuffer> {
        let max_entries = max_entries.min(MAX_ENTRIES);
        if !light.is_finite() || !magnitude.is_finite() {
            return None;
        }
        let magnitude = magnitude.max(light.abs().max_element());
        let close = CLOSE * magnitude;
        let mut always = Vec::new();
        // 1. Per object: near, and per face the rectangle it may cover.
        let mut seen: Vec<(Entry, [Option<[f64; 4]>; 6])> = Vec::new();
        for (object, b) in boxes {
            let gap = (b.min - light).max(light - b.max).max(DVec3::ZERO);
            let near = gap.length();
            if near.is_nan() || near <= close {
                // Around the light, within `close` of it, or not finite.
                always.push(object);
                continue;
            }
            let corners = b.corners().map(|p| (p - light).to_array());
            let mut rects = [None; 6];
            for (f, rect) in rects.iter_mut().enumerate() {
                let (axis, sign) = (f / 2, if f % 2 == 0 { 1.0 } else { -1.0 });
                let (bx, cx) = ((axis + 1) % 3, (axis + 2) % 3);
                let ahead = corners.iter().filter(|c| sign * c[axis] > 0.0).count();
                *rect = match ahead {
                    0 => None,
                    8 => {
                        let (mut r, mut finite) = (
                            [
                                f64::INFINITY,
                                f64::NEG_INFINITY,
                                f64::INFINITY,
                                f64::NEG_INFINITY,
                            ],
                            true,
                        );
                        for c in &corners {
                            let w = sign * c[axis];
                            let (u, v) = (c[bx] / w, c[cx] / w);
                            finite &= u.is_finite() && v.is_finite();
                            r = [r[0].min(u), r[1].max(u), r[2].min(v), r[3].max(v)];
                        }
                        // Corners too close to the face's plane: the whole face.
                        Some(if finite { r } else { [-1.0, 1.0, -1.0, 1.0] })
                    }
                    // The box reaches across the face's plane: its part of
                    // the face is bounded by the face itself.
                    _ => Some([-1.0, 1.0, -1.0, 1.0]),
                }
                .map(|r| {
                    [
                        (r[0] - MARGIN).max(-1.0 - MARGIN),
                        (r[1] + MARGIN).min(1.0 + MARGIN),
                        (r[2] - MARGIN).max(-1.0 - MARGIN),
                        (r[3] + MARGIN).min(1.0 + MARGIN),
                    ]
                })
                .filter(|r| r[0] <= r[1] && r[2] <= r[3]);
            }
            seen.push((
                Entry {
                    near: crate::geometry::float::below(near),
                    object,
                },
                rects,
            ));
        }
        seen.sort_unstable_by(|a, b| {
            a.0.near
                .total_cmp(&b.0.near)
                .then(a.0.object.cmp(&b.0.object))
        });
        // 2. Per face: the window around its rectangles.
        let windows: Vec<[f64; 4]> = (0..6)
            .map(|f| {
                let mut w = [
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                ];
                for (_, rects) in &seen {
                    if let Some(r) = rects[f] {
                        w = [
                            w[0].min(r[0]),
                            w[1].max(r[1]),
                            w[2].min(r[2]),
                            w[3].max(r[3]),
                        ];
                    }
                }
                w
            })
            .collect();
        // 3. The finest grid whose lists fit in `max_entries`.
        let faces_of = |n: u32| -> Vec<Face> {
            windows
                .iter()
                .map(|&window| Face {
                    window,
                    n,
                    start: Vec::new(),
                    entries: Vec::new(),
                })
                .collect()
        };
        let span = |face: &Face, r: &[f64; 4]| {
            let (i0, j0) = face.cell(r[0], r[2]);
            let (i1, j1) = face.cell(r[1], r[3]);
            (i0, i1, j0, j1)
        };
        let total = |faces: &[Face]| -> usize {
            let mut total = 0usize;
            for (f, face) in faces.iter().enumerate() {
                for (_, rects) in &seen {
                    if let Some(r) = &rects[f] {
                        let (i0, i1, j0, j1) = span(face, r);
                        total += ((i1 - i0 + 1) * (j1 - j0 + 1)) as usize;
                    }
                }
            }
            total
        };
        let mut faces = [CELLS, CELLS / 2, CELLS / 4, CELLS / 8]
            .into_iter()
            .map(faces_of)
            .find(|faces| total(faces) <= max_entries)?;
        // 4. Per face, per cell, its list, in the order of the one sort
        //    above (nearest first).
        for (f, face) in faces.iter_mut().enumerate() {
            let n = face.n;
            let (start, entries) = crate::accel::packed::packed(
                (n * n) as usize,
                &seen,
                |(e, _)| *e,
                |(_, rects), put| {
                    if let Some(r) = &rects[f] {
                        let (i0, i1, j0, j1) = span(face, r);
                        for j in j0..=j1 {
                            for i in i0..=i1 {
                                put((j * n + i) as usize);
                            }
                        }
                    }
                },
            );
            face.start = start;
            face.entries = entries;
        }
        always.sort_unstable();
        Some(LightBuffer {
            light,
            always,
            faces,
            slack: 4e-9 * magnitude,
        })
    }

    /// What a shadow ray from `origin` towards the light, up to the light's
    /// distance `dist`, must test: the objects every ray tests, and the
    /// entries of its cell (nearest first) to test up to the first whose
    /// `near` is past the returned bound. `None` when `origin` is at the
    /// light (no direction: the caller walks).
    #[inline]
    pub fn listed(&self, origin: DVec3, dist: f64) -> Option<(&[u32], &[Entry], f64)> {
        let (f, u, v) = face_of(origin - self.light)?;
        let face = &self.faces[f];
        let w = &face.window;
        let cell: &[Entry] = if u >= w[0] && u <= w[1] && v >= w[2] && v <= w[3] {
            let (i, j) = face.cell(u, v);
            let k = (j * face.n + i) as usize;
            &face.entries[face.start[k] as usize..face.start[k + 1] as usize]
        } else {
            &[]
        };
        Some((
            &self.always,
            cell,
            crate::geometry::float::above(dist) + self.slack,
        ))
    }

    /// Entries in all the cells' lists, and objects every ray tests.
    pub fn len(&self) -> usize {
        self.faces.iter().map(|f| f.entries.len()).sum::<usize>() + self.always.len()
    }

    /// True when no shadow ray has anything to test.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.faces
            .iter()
            .map(|f| f.entries.len() * std::mem::size_of::<Entry>() + f.start.len() * 4)
            .sum::<usize>()
            + self.always.len() * 4
    }
}

impl Face {
    /// The cell holding face point `(u, v)` of the window (clamped to it:
    /// the same formula for rectangles and rays, so a point inside a
    /// rectangle falls in one of the rectangle's cells).
    #[inline]
    fn cell(&self, u: f64, v: f64) -> (u32, u32) {
        let w = &self.window;
        let n = self.n as f64;
        let at = |x: f64, lo: f64, hi: f64| {
            let k = ((x - lo) / (hi - lo) * n).floor();
            if k >= n {
                self.n - 1
            } else if k > 0.0 {
                k as u32
            } else {
                0
            }
        };
        (at(u, w[0], w[1]), at(v, w[2], w[3]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_of_a_box_is_in_a_cell_that_lists_it() {
        // Above every random box below.
        let light = DVec3::new(0.3, 7.0, -1.0);
        let mut boxes = Vec::new();
        for k in 0..60 {
            let f = |s: f64| (s * 0.618_033_988_7).fract() * 10.0 - 5.0;
            let c = DVec3::new(f(k as f64), f(k as f64 * 1.3), f(k as f64 * 2.9));
            boxes.push((k, Aabb::new(c - 0.4, c + 0.4)));
        }
        // One around the light, one reaching across two faces' planes.
        boxes.push((60, Aabb::new(light - 1.0, light + 1.0)));
        boxes.push((
            61,
            Aabb::new(
                light + DVec3::new(2.0, -3.0, -3.0),
                light + DVec3::new(3.0, 3.0, 3.0),
            ),
        ));
        let lb = LightBuffer::of(light, 10.0, boxes.iter().copied(), MAX_ENTRIES).unwrap();
        assert_eq!(lb.always, vec![60]);
        for (object, b) in &boxes[..60] {
            for n in 0..200 {
                let f = |s: f64| (s * 0.754_877_666).fract();
                let p = b.min
                    + (b.max - b.min)
                        * DVec3::new(f(n as f64), f(n as f64 * 1.7), f(n as f64 * 2.3));
                let (always, cell, bound) = lb
                    .listed(p + (p - light) * 0.5, (p - light).length() * 1.5)
                    .unwrap();
                let e = cell.iter().find(|e| e.object == *object).expect("listed");
                assert!(e.near <= (p - light).length() && e.near <= bound);
                assert!(cell.windows(2).all(|w| w[0].near <= w[1].near));
                assert_eq!(always, &[60]);
            }
        }
        // The box across the faces' planes is listed on the +x face.
        let (_, cell, _) = lb.listed(light + DVec3::new(4.0, 0.0, 0.5), 4.0).unwrap();
        assert!(cell.iter().any(|e| e.object == 61));
        assert!(lb.listed(light, 1.0).is_none());
    }
}
