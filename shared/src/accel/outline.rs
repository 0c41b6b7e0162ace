//! Where in the image the scene can be seen, for eye rays: the outlines of
//! convex bodies (the convex hull of each body's corners as the camera
//! projects them, in pixel units) inside the outline of a convex bound, and,
//! for a band of pixel rows, the columns whose pixel centres lie within
//! [`MARGIN`] of them, in pieces that each carry the least distance from the
//! eye to a body seen there. An eye ray through any other pixel of the band
//! misses every body, and one through a piece meets none before its `near`:
//! a point of a body is seen at its projection, inside its outline and the
//! bound's, and the ray through a pixel centre sees points within rounding
//! of that centre. Eye rays (the benchmark's and the renderer's) use it to
//! leave out the octree walk where they look past the scene and to start it
//! later where they do not (`accel::Accel::outline`). Owns the outlines (the projection
//! itself is `Camera::project`), the spans and their pieces; must not trace
//! rays.

use crate::camera::Camera;
use glam::DVec3;
use std::ops::Range;

/// Pixels closer than this to an outline keep their walk. The projection
/// and a pixel ray differ by rounding only (under a millionth of a pixel
/// for corners within [`MAX_EXTENT`]), so one pixel is a margin of many
/// orders.
pub const MARGIN: f64 = 1.0;

/// Corners projected further than this from the image (in pixels) give no
/// outline: there the projection's rounding, which grows with the
/// coordinates, would no longer be far below [`MARGIN`].
pub const MAX_EXTENT: f64 = 1e7;

/// Convex outlines in pixel units, one a body (counter-clockwise as `y`
/// grows down; one or two points when a body projects onto a point or a
/// line), found by pixel row, and the outline of a convex bound around them
/// all.
#[derive(Debug, Clone, PartialEq)]
pub struct Outline {
    bound: Part,
    parts: Vec<Part>,
    /// Per pixel row of the image: the parts a band holding that row may
    /// meet (their rows grown by [`MARGIN`]), ascending.
    by_row: Vec<Vec<u32>>,
}

/// One body's outline.
#[derive(Debug, Clone, PartialEq)]
struct Part {
    poly: Vec<(f64, f64)>,
    y_min: f64,
    y_max: f64,
    /// The distance from the eye to the box around the corners, less a
    /// billionth (rounding): no point of the body is nearer.
    near: f64,
}

impl Outline {
    /// Where `cam` sees what lies in the convex hull of the points `bound`
    /// and in the convex hull of one of `bodies` (each given by its
    /// corners): a body wholly behind the eye is seen nowhere. `None` when
    /// the bound, or a body, reaches from in front of the eye to behind it
    /// (it may surround the eye), or projects further than [`MAX_EXTENT`]
    /// from the image.
    pub fn of(cam: &Camera, bound: &[DVec3], bodies: &[Vec<DVec3>]) -> Option<Outline> {
        let bound = Part::of(cam, bound)?.unwrap_or(Part {
            poly: Vec::new(),
            y_min: f64::INFINITY,
            y_max: f64::NEG_INFINITY,
            near: 0.0,
        });
        let mut parts = Vec::with_capacity(bodies.len());
        for corners in bodies {
            parts.extend(Part::of(cam, corners)?);
        }
        let h = cam.height();
        let mut by_row = vec![Vec::new(); h as usize];
        for (k, part) in parts.iter().enumerate() {
            // Rows j whose band j + 0.5 -+ MARGIN meets y_min..=y_max.
            let first = (part.y_min - 0.5 - MARGIN).ceil().clamp(0.0, h as f64) as u32;
            let last = (part.y_max - 0.5 + MARGIN).floor().min(h as f64 - 1.0);
            if last < first as f64 {
                continue;
            }
            for row in &mut by_row[first as usize..=last as usize] {
                row.push(k as u32);
            }
        }
        Some(Outline {
            bound,
            parts,
            by_row,
        })
    }

    /// How many bodies are seen (in front of the eye).
    pub fn len(&self) -> usize {
        self.parts.len()
    }

    /// True when no body is seen.
    pub fn is_empty(&self) -> bool {
        self.parts.is_empty()
    }

    /// The columns `i` of an image `width` pixels wide whose pixel centre
    /// `(i + 0.5, j + 0.5)`, for some row `j` of `rows`, lies within
    /// [`MARGIN`] of the bound's outline and of a body's (a square of that
    /// half-width around the centre meets each), as ascending, disjoint
    /// pieces, each with the least distance from the eye of a body seen
    /// there: every other pixel of those rows sees nothing of the bodies
    /// inside the bound, and a pixel of a piece sees nothing of them nearer
    /// than its `near`.
    pub fn spans(&self, rows: Range<u32>, width: u32) -> Vec<Span> {
        let rows = rows.start..rows.end.min(self.by_row.len() as u32);
        if rows.is_empty() {
            return Vec::new();
        }
        let y0 = rows.start as f64 + 0.5 - MARGIN;
        let y1 = (rows.end - 1) as f64 + 0.5 + MARGIN;
        let within = self.bound.columns(y0, y1, width);
        if within.is_empty() {
            return Vec::new();
        }
        // The parts of the band's rows, each once (the lists are ascending).
        let mut seen: Vec<u32> = self.by_row[rows.start as usize].clone();
        for j in rows.start + 1..rows.end {
            seen = merged(&seen, &self.by_row[j as usize]);
        }
        let mut each: Vec<Span> = Vec::with_capacity(seen.len());
        for k in seen {
            let part = &self.parts[k as usize];
            let cols = part.columns(y0, y1, width);
            let cols = cols.start.max(within.start)..cols.end.min(within.end);
            if !cols.is_empty() {
                each.push(Span {
                    cols,
                    near: part.near,
                });
            }
        }
        pieces(each)
    }
}

/// A run of pixel columns and the least distance from the eye at which a
/// pixel ray through them may meet a body (see [`Outline::spans`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Span {
    /// The columns.
    pub cols: Range<u32>,
    /// No body is nearer the eye than this, along any of their rays.
    pub near: f64,
}

/// The union of two ascending lists, ascending, each value once.
fn merged(a: &[u32], b: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut k) = (0, 0);
    while i < a.len() || k < b.len() {
        let next = match (a.get(i), b.get(k)) {
            (Some(&x), Some(&y)) if x == y => {
                i += 1;
                k += 1;
                x
            }
            (Some(&x), Some(&y)) if x < y => {
                i += 1;
                x
            }
            (Some(&x), None) => {
                i += 1;
                x
            }
            (_, Some(&y)) => {
                k += 1;
                y
            }
            (None, None) => unreachable!("the loop ends first"),
        };
        out.push(next);
    }
    out
}

/// The union of `spans` cut where the least `near` of those covering a
/// column changes: ascending, disjoint pieces (touching ones have different
/// `near`).
fn pieces(mut spans: Vec<Span>) -> Vec<Span> {
    let mut cuts: Vec<u32> = spans
        .iter()
        .flat_map(|s| [s.cols.start, s.cols.end])
        .collect();
    cuts.sort_unstable();
    cuts.dedup();
    spans.sort_unstable_by_key(|s| s.cols.start);
    let mut out: Vec<Span> = Vec::new();
    let mut active: Vec<usize> = Vec::new();
    let mut next = 0;
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        while next < spans.len() && spans[next].cols.start <= a {
            active.push(next);
            next += 1;
        }
        active.retain(|&k| spans[k].cols.end > a);
        let Some(near) = active.iter().map(|&k| spans[k].near).min_by(f64::total_cmp) else {
            continue;
        };
        match out.last_mut() {
            Some(last) if last.cols.end == a && last.near == near => last.cols.end = b,
            _ => out.push(Span { cols: a..b, near }),
        }
    }
    out
}

impl Part {
    /// The outline of the convex hull of `corners`: `Some(None)` when they
    /// are all behind the eye (or there are none), `None` when they cannot
    /// be projected (see [`Outline::of`]).
    fn of(cam: &Camera, corners: &[DVec3]) -> Option<Option<Part>> {
        let limit = MAX_EXTENT + cam.width().max(cam.height()) as f64;
        if corners.iter().all(|&p| cam.behind(p)) {
            return Some(None);
        }
        let mut poly = Vec::with_capacity(corners.len());
        for &p in corners {
            let (x, y) = cam.project(p)?;
            if !(x.abs() < limit && y.abs() < limit) {
                return None;
            }
            poly.push((x, y));
        }
        let poly = convex_hull(poly);
        let (y_min, y_max) = poly
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.1), b.max(p.1))
            });
        let (lo, hi) = corners
            .iter()
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(a, b), &p| {
                (a.min(p), b.max(p))
            });
        let eye = cam.eye();
        let gap = (lo - eye).max(eye - hi).max(DVec3::ZERO);
        Some(Some(Part {
            poly,
            y_min,
            y_max,
            near: crate::geometry::float::below(gap.length()),
        }))
    }

    /// The columns whose centre is within [`MARGIN`] of the outline's part
    /// in the band `y0..=y1` (already grown by the margin).
    fn columns(&self, y0: f64, y1: f64, width: u32) -> Range<u32> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let n = self.poly.len();
        for k in 0..n {
            let (p, q) = (self.poly[k], self.poly[(k + 1) % n]);
            // The part of edge p..q inside the band.
            let (t0, t1) = if p.1 == q.1 {
                if p.1 < y0 || p.1 > y1 {
                    continue;
                }
                (0.0, 1.0)
            } else {
                let (ta, tb) = ((y0 - p.1) / (q.1 - p.1), (y1 - p.1) / (q.1 - p.1));
                (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
            };
            if t0 > t1 {
                continue;
            }
            for t in [t0, t1] {
                let x = p.0 + (q.0 - p.0) * t;
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        if lo > hi {
            return 0..0;
        }
        // Centres i + 0.5 in lo - MARGIN ..= hi + MARGIN.
        let w = width as f64;
        let first = (lo - MARGIN - 0.5).ceil().clamp(0.0, w);
        let end = ((hi + MARGIN - 0.5).floor() + 1.0).clamp(first, w);
        first as u32..end as u32
    }
}

/// The convex hull of `pts` (Andrew's monotone chain), without repeated or
/// collinear points.
fn convex_hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let mut each = |p: (f64, f64)| {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        };
        if pass == 0 {
            pts.iter().for_each(|&p| each(p));
        } else {
            pts.iter().rev().for_each(|&p| each(p));
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::View;

    /// The eight corners of the cube of half-side `h` around `c`.
    fn cube(c: DVec3, h: f64) -> Vec<DVec3> {
        crate::geometry::Aabb::new(c - h, c + h).corners().to_vec()
    }

    fn camera() -> Camera {
        let view = View {
            from: DVec3::new(0.0, 0.0, 10.0),
            at: DVec3::ZERO,
            up: DVec3::Y,
            angle_deg: 45.0,
            hither: 0.0,
            resolution: (100, 80),
        };
        Camera::new(&view, 100, 80)
    }

    #[test]
    fn merged_lists_keep_each_value_once_in_order() {
        assert_eq!(
            merged(&[1, 3, 5, 9], &[2, 3, 9, 10]),
            vec![1, 2, 3, 5, 9, 10]
        );
        assert_eq!(merged(&[], &[4]), vec![4]);
        assert_eq!(merged(&[4], &[]), vec![4]);
    }

    #[test]
    fn the_hull_of_a_square_and_its_inside_points_is_the_square() {
        let pts = vec![
            (0.0, 0.0),
            (2.0, 0.0),
            (1.0, 1.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (1.0, 0.0),
        ];
        let mut h = convex_hull(pts);
        h.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(h, vec![(0.0, 0.0), (0.0, 2.0), (2.0, 0.0), (2.0, 2.0)]);
    }

    #[test]
    fn columns_hold_every_pixel_whose_ray_meets_the_body() {
        let cam = camera();
        // A small box off the image centre.
        let (lo, hi) = (DVec3::new(0.5, -1.0, -1.0), DVec3::new(1.5, 0.2, 1.0));
        let b = crate::geometry::Aabb::new(lo, hi);
        let corners = b.corners().to_vec();
        let outline = Outline::of(&cam, &corners, std::slice::from_ref(&corners)).unwrap();
        let (mut seen, mut culled) = (0, 0);
        for j in 0..80 {
            let spans = outline.spans(j..j + 1, 100);
            assert!(spans.len() <= 1);
            let cols = spans.first().map_or(0..0, |s| s.cols.clone());
            for i in 0..100 {
                let ray = cam.pixel_ray(i, j);
                let meets = b.clip(&ray, 0.0, f64::INFINITY).is_some();
                if meets {
                    seen += 1;
                    assert!(
                        cols.contains(&i),
                        "pixel ({i}, {j}) sees the box, columns {cols:?}"
                    );
                } else if !cols.contains(&i) {
                    culled += 1;
                }
            }
        }
        // Not vacuous: some pixels see it, and most of the rest are culled.
        assert!(seen > 50, "{seen}");
        assert!(culled > 6000, "{culled}");
        // A band of two rows holds both rows' columns.
        let two = outline.spans(40..42, 100)[0].cols.clone();
        for j in 40..42 {
            let one = outline.spans(j..j + 1, 100)[0].cols.clone();
            assert!(two.start <= one.start && one.end <= two.end);
        }
        // Its near is the distance to the box, a lower bound of every hit.
        let near = outline.spans(40..41, 100)[0].near;
        assert!((near - (0.25f64 + 81.0).sqrt()).abs() < 1e-6, "{near}");
    }

    #[test]
    fn no_outline_for_a_body_around_the_eye_and_none_seen_behind_it() {
        let cam = camera();
        let across = vec![DVec3::ZERO, DVec3::new(0.0, 0.0, 11.0)];
        let big = cube(DVec3::ZERO, 3.0);
        assert_eq!(Outline::of(&cam, &big, std::slice::from_ref(&across)), None);
        assert_eq!(Outline::of(&cam, &across, std::slice::from_ref(&big)), None);
        let behind = vec![DVec3::new(0.0, 0.0, 11.0), DVec3::new(1.0, 0.0, 12.0)];
        let seen = Outline::of(&cam, &big, std::slice::from_ref(&behind)).unwrap();
        assert!(seen.is_empty());
        assert!(seen.spans(0..80, 100).is_empty());
        // A bound behind the eye: nothing is seen.
        let none = Outline::of(&cam, &behind, std::slice::from_ref(&big)).unwrap();
        assert!(none.spans(0..80, 100).is_empty());
        // Rows above and below a point see nothing of it; its own row does.
        let point = Outline::of(&cam, &big, &[vec![DVec3::ZERO], behind]).unwrap();
        assert_eq!(point.len(), 1);
        assert_eq!(point.spans(0..1, 100), vec![]);
        let cols: Vec<_> = point
            .spans(40..41, 100)
            .into_iter()
            .map(|s| s.cols)
            .collect();
        assert_eq!(cols, vec![49..51]);
    }

    #[test]
    fn spans_of_several_bodies_are_sorted_and_cut_where_the_nearest_changes() {
        let cam = camera();
        let at = |x: f64, z: f64| vec![DVec3::new(x, 0.0, z)];
        let big = cube(DVec3::ZERO, 3.0);
        // Points seen at columns 49..51 (x 0, 10 from the eye), further
        // right, and one a column right of the first, nearer (z 1: 50..52).
        let o = Outline::of(&cam, &big, &[at(2.0, 0.0), at(0.0, 0.0), at(0.08, 1.0)]).unwrap();
        let spans = o.spans(40..41, 100);
        let cols: Vec<_> = spans.iter().map(|s| s.cols.clone()).collect();
        assert_eq!(cols.len(), 3, "{spans:?}");
        // 49 sees the far point only; 50 both (the nearer wins); 51 the
        // near one (one piece with 50).
        assert_eq!(cols[..2], [49..50, 50..52]);
        assert!(cols[1].end < cols[2].start);
        assert!((spans[0].near - 10.0).abs() < 1e-6, "{spans:?}");
        assert!((spans[1].near - 9.0).abs() < 1e-3, "{spans:?}");
        // Touching pieces of the same near are one.
        let same = pieces(vec![
            Span {
                cols: 0..4,
                near: 2.0,
            },
            Span {
                cols: 4..6,
                near: 2.0,
            },
            Span {
                cols: 2..8,
                near: 3.0,
            },
            Span {
                cols: 10..12,
                near: 1.0,
            },
        ]);
        let want = vec![
            Span {
                cols: 0..6,
                near: 2.0,
            },
            Span {
                cols: 6..8,
                near: 3.0,
            },
            Span {
                cols: 10..12,
                near: 1.0,
            },
        ];
        assert_eq!(same, want);
        // The bound cuts the spans: one about x = 0 only keeps the first.
        let near = cube(DVec3::ZERO, 0.1);
        let o = Outline::of(&cam, &near, &[at(2.0, 0.0), at(0.0, 0.0)]).unwrap();
        let kept = vec![Span {
            cols: 49..51,
            near: spans[0].near,
        }];
        assert_eq!(o.spans(40..41, 100), kept);
    }
}
