//! The item buffer (Weghorst, Hooper and Greenberg, "Improved computational
//! methods for ray tracing", 1984): for eye rays, which objects each pixel
//! may see, nearest first. Every object's box is projected by the camera;
//! the pixels whose square, grown by [`MARGIN`], meets the bounding
//! rectangle of its projected corners list the object, in tiles of
//! [`TILE`] x [`TILE`] pixels, each tile's list sorted by the least distance
//! from the eye to the box (`near`). An eye ray through a point of a pixel's
//! square meets no object the pixel does not list (a point of a box is seen
//! at its projection, inside the rectangle, and the ray through an image
//! point sees points within rounding of it), and none nearer than its
//! `near`, so a nearest-hit search over the list may stop at the first
//! entry whose `near` is past its best hit: the hit is the brute-force one.
//! Owns the tiles and their lists (the projection itself is
//! `Camera::project`); must not test objects or trace rays.

use crate::accel::outline::{MARGIN, MAX_EXTENT};
use crate::camera::Camera;
use crate::geometry::Aabb;

/// Side of a tile in pixels.
pub const TILE: u32 = 8;

/// Most entries the lists may hold in all, per pixel of the image, before
/// the buffer is not made (objects that each cover much of the image: a
/// walk is then cheaper than long lists).
pub const MAX_ENTRIES_PER_PIXEL: usize = 4;

/// Most entries the lists may hold in all, whatever the image size (about
/// 100 MB; the SPD scenes at 512 x 512 list 19,000 to 127,000).
pub const MAX_ENTRIES: usize = 1 << 22;

/// One object in a tile's list: its `near`, its index, and the pixels
/// (inclusive columns and rows) that list it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry {
    /// No point of the object's box is nearer the eye than this.
    pub near: f64,
    /// The object's index in the scene.
    pub object: u32,
    cols: [u16; 2],
    rows: [u16; 2],
}

/// Per tile of the image, the objects its pixels may see, nearest first.
#[derive(Debug, Clone, PartialEq)]
pub struct ItemBuffer {
    width: u32,
    height: u32,
    tiles_x: u32,
    /// Per tile (row-major), where its list starts in `entries`; one more
    /// at the end.
    start: Vec<u32>,
    entries: Vec<Entry>,
}

impl ItemBuffer {
    /// The item buffer of `cam` for `boxes`, each an object's index and a
    /// box around every point of it a ray can hit. Objects wholly behind
    /// the eye are listed nowhere. `None` when a box reaches from in front
    /// of the eye to behind it, projects further than [`MAX_EXTENT`] from
    /// the image, the image is wider or taller than 65,535 pixels, or the
    /// lists would hold more than [`MAX_ENTRIES_PER_PIXEL`] entries a pixel
    /// or [`MAX_ENTRIES`] in all.
    pub fn of(cam: &Camera, boxes: impl Iterator<Item = (u32, Aabb)>) -> Option<ItemBuffer> {
        let (w, h) = (cam.width(), cam.height());
        if w == 0 || h == 0 || w > u16::MAX as u32 || h > u16::MAX as u32 {
            return None;
        }
        let limit = MAX_EXTENT + w.max(h) as f64;
        let cap = (MAX_ENTRIES_PER_PIXEL * w as usize * h as usize).min(MAX_ENTRIES);
        let tiles_x = w.div_ceil(TILE);
        let tiles_y = h.div_ceil(TILE);
        // 1. Each object's pixels and near.
        let mut seen: Vec<Entry> = Vec::new();
        let mut listed = 0usize;
        let eye = cam.eye();
        for (object, b) in boxes {
            let corners = b.corners();
            if corners.iter().all(|&p| cam.behind(p)) {
                continue;
            }
            let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
            let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
            for &p in &corners {
                let (x, y) = cam.project(p)?;
                if !(x.abs() < limit && y.abs() < limit) {
                    return None;
                }
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
            // Pixels i whose square [i, i + 1], grown by the margin, meets x0..=x1.
            let span = |lo: f64, hi: f64, n: u32| -> Option<[u16; 2]> {
                let first = (lo - MARGIN - 1.0).ceil().max(0.0);
                let last = (hi + MARGIN).floor().min(n as f64 - 1.0);
                (first <= last).then_some([first as u16, last as u16])
            };
            let (Some(cols), Some(rows)) = (span(x0, x1, w), span(y0, y1, h)) else {
                continue;
            };
            let gap = (b.min - eye).max(eye - b.max).max(glam::DVec3::ZERO);
            let tiles = (u32::from(cols[1]) / TILE - u32::from(cols[0]) / TILE + 1) as usize
                * (u32::from(rows[1]) / TILE - u32::from(rows[0]) / TILE + 1) as usize;
            listed += tiles;
            if listed > cap {
                return None;
            }
            seen.push(Entry {
                near: crate::geometry::float::below(gap.length()),
                object,
                cols,
                rows,
            });
        }
        // 2. Per tile, its entries, nearest first: in the order of one sort
        //    of all objects.
        seen.sort_unstable_by(|a, b| a.near.total_cmp(&b.near).then(a.object.cmp(&b.object)));
        let tiles = (tiles_x * tiles_y) as usize;
        let (start, entries) = crate::accel::packed::packed(
            tiles,
            &seen,
            |e| *e,
            |e, put| {
                for ty in u32::from(e.rows[0]) / TILE..=u32::from(e.rows[1]) / TILE {
                    for tx in u32::from(e.cols[0]) / TILE..=u32::from(e.cols[1]) / TILE {
                        put((ty * tiles_x + tx) as usize);
                    }
                }
            },
        );
        debug_assert_eq!(entries.len(), listed);
        Some(ItemBuffer {
            width: w,
            height: h,
            tiles_x,
            start,
            entries,
        })
    }

    /// The entries pixel `(i, j)` lists, nearest first (none outside the image).
    #[inline]
    pub fn listed(&self, i: u32, j: u32) -> impl Iterator<Item = &Entry> {
        let tile = if i < self.width && j < self.height {
            ((j / TILE) * self.tiles_x + i / TILE) as usize
        } else {
            // Past the last tile: an empty list.
            self.start.len() - 1
        };
        let end = self
            .start
            .get(tile + 1)
            .copied()
            .unwrap_or(self.start[tile]);
        let (i, j) = (i as u16, j as u16);
        self.entries[self.start[tile] as usize..end as usize]
            .iter()
            .filter(move |e| e.cols[0] <= i && i <= e.cols[1] && e.rows[0] <= j && j <= e.rows[1])
    }

    /// Entries in all the tiles' lists.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when no pixel lists anything.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.entries.len() * std::mem::size_of::<Entry>() + self.start.len() * 4
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::View;
    use glam::DVec3;

    fn camera(w: u32, h: u32) -> Camera {
        let view = View {
            from: DVec3::new(0.0, 0.0, 10.0),
            at: DVec3::ZERO,
            up: DVec3::Y,
            angle_deg: 45.0,
            hither: 0.0,
            resolution: (w, h),
        };
        Camera::new(&view, w, h)
    }

    fn cube(c: DVec3, h: f64) -> Aabb {
        Aabb::new(c - h, c + h)
    }

    #[test]
    fn every_pixel_seeing_a_box_lists_it_nearest_first() {
        let cam = camera(64, 48);
        let boxes = [
            (0, cube(DVec3::new(0.0, 0.0, 0.0), 1.0)),
            (1, cube(DVec3::new(0.5, 0.2, 3.0), 0.3)),
            (2, cube(DVec3::new(-2.0, 1.0, -4.0), 0.5)),
            // Behind the eye: listed nowhere.
            (3, cube(DVec3::new(0.0, 0.0, 20.0), 1.0)),
        ];
        let buf = ItemBuffer::of(&cam, boxes.iter().copied()).unwrap();
        // Points of each box seen through image points: the pixel holding
        // the point lists the box, and the lists are sorted by near.
        for (object, b) in &boxes[..3] {
            for k in 0..500 {
                let f = |s: f64| (s * 0.618_033_988_7).fract();
                let p = b.min
                    + (b.max - b.min)
                        * DVec3::new(f(k as f64), f(k as f64 * 1.7), f(k as f64 * 2.3));
                let (x, y) = cam.project(p).unwrap();
                if x < 0.0 || y < 0.0 || x >= 64.0 || y >= 48.0 {
                    continue;
                }
                let (i, j) = (x as u32, y as u32);
                let list: Vec<&Entry> = buf.listed(i, j).collect();
                assert!(
                    list.iter().any(|e| e.object == *object),
                    "{object} at {i},{j}"
                );
                assert!(list.windows(2).all(|w| w[0].near <= w[1].near));
                let e = list.iter().find(|e| e.object == *object).unwrap();
                assert!(e.near <= (p - cam.eye()).length());
            }
        }
        assert!((0..64).all(|i| (0..48).all(|j| buf.listed(i, j).all(|e| e.object != 3))));
        // A pixel far from every box lists nothing.
        assert_eq!(buf.listed(0, 0).count(), 0);
        assert_eq!(buf.listed(64, 0).count(), 0);
    }

    #[test]
    fn a_box_around_the_eye_or_too_many_entries_give_no_buffer() {
        let cam = camera(16, 16);
        assert!(
            ItemBuffer::of(
                &cam,
                [(0, cube(DVec3::new(0.0, 0.0, 10.0), 1.0))].into_iter()
            )
            .is_none()
        );
        // Boxes each covering the whole image: more than the cap a pixel.
        let big =
            (0..(MAX_ENTRIES_PER_PIXEL as u32 * 64 + 1)).map(|k| (k, cube(DVec3::ZERO, 20.0)));
        assert!(ItemBuffer::of(&cam, big).is_none());
        assert!(ItemBuffer::of(&cam, std::iter::empty()).unwrap().is_empty());
    }
}
