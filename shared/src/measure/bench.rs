//! The primary-ray benchmark (`octofarm bench`): cast one eye ray per pixel,
//! no shading, and report throughput, hits and a checksum comparable with
//! `../shared/tools/embree-bench`. Where the accelerator gives an item
//! buffer for the camera ([`Accel::items`](crate::accel::Accel::items),
//! made once per repetition, inside the timing), every ray tests only what
//! its pixel lists, nearest first, with no walk, as renders do; unless
//! `walk`, or without a buffer, the rays walk the accelerator. Pixels are
//! then cast as 2x2 quads
//! ([`Accel::intersect4`]: the octree walks each quad as a packet; the hits
//! are exactly the single rays'), odd edges one ray at a time, or every
//! pixel one ray at a time (`single`, as the renderer casts them). Rays
//! through pixels outside the outline of the scene's bounds
//! ([`Accel::outline`](crate::accel::Accel::outline)) are left without a
//! walk, unless `walk_all`: they miss everything in the tree. Owns timing;
//! must not shade.

use crate::accel::item_buffer::ItemBuffer;
use crate::accel::outline::{Outline, Span};
use crate::accel::{Hit, NONE, Query, Sight};
use crate::counters::Counters;
use crate::render::Renderer;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// What one benchmark run measured.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    /// Scene file name.
    pub scene: String,
    /// Accelerator that was built.
    pub accel: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Threads used.
    pub threads: usize,
    /// Rays per repetition (width * height).
    pub rays: u64,
    /// Rays that hit something.
    pub hits: u64,
    /// Sum of hit distances over hit pixels.
    pub checksum: f64,
    /// Accelerator build time, seconds.
    pub build_s: f64,
    /// Fastest repetition, seconds.
    pub best_s: f64,
    /// Median repetition, seconds.
    pub median_s: f64,
    /// Millions of rays per second at the best repetition.
    pub mrays_per_s: f64,
    /// True when every ray was cast alone (no 2x2 packets).
    pub single: bool,
    /// True when every ray walked the accelerator, also those outside the
    /// outline of the scene's bounds.
    pub walk_all: bool,
    /// True when the rays walked the accelerator instead of using the item
    /// buffer (also when the accelerator or camera gives none).
    pub walked: bool,
    /// Counters of one repetition.
    pub counters: Counters,
}

/// How [`bench_primary`] casts its rays.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BenchMode {
    /// Every ray alone (the renderer's walk), not as 2x2 packets.
    pub single: bool,
    /// Every ray walks, also those the outline of the scene's bounds says
    /// miss it (measures what the outline saves; the hits are the same).
    pub walk_all: bool,
    /// Every ray the outline keeps walks the octree, instead of testing the
    /// objects its pixel lists in the item buffer (measures what the item
    /// buffer saves; the hits are the same).
    pub walk: bool,
}

/// Cast every primary ray `repeat` times in the current rayon pool, as 2x2
/// packets or one ray at a time, skipping the walk outside the outline of
/// the scene's bounds unless `mode.walk_all` (the outline is found once per
/// repetition, inside the timing).
pub fn bench_primary(r: &Renderer, repeat: usize, mode: BenchMode) -> BenchResult {
    let (w, h) = (r.width(), r.height());
    let mut times = Vec::new();
    let mut last = (0u64, 0f64, Counters::default());
    let mut walked = true;
    for _ in 0..repeat.max(1) {
        let started = Instant::now();
        let items = if mode.walk_all || mode.walk {
            None
        } else {
            r.accel().items(&r.scene().objects, r.camera())
        };
        let outline = if mode.walk_all || items.is_some() {
            None
        } else {
            r.accel().outline(r.camera())
        };
        walked = items.is_none();
        // Rows are summed in order, each in pixel order, so the checksum is
        // the same for any thread count (and as with one ray at a time).
        let per_row: Vec<(u64, f64, Counters)> = match &items {
            Some(items) => (0..h)
                .into_par_iter()
                .map(|j| listed_row(r, j, items))
                .collect(),
            None => (0..h.div_ceil(2))
                .into_par_iter()
                .flat_map_iter(|pair| row_pair(r, 2 * pair, mode.single, outline.as_ref()))
                .collect(),
        };
        times.push(started.elapsed().as_secs_f64());
        let mut total = (0u64, 0f64, Counters::default());
        for (hits, sum, c) in per_row {
            total.0 += hits;
            total.1 += sum;
            total.2.merge(&c);
        }
        total.2.rays_primary = w as u64 * h as u64;
        total.2.hits = total.0;
        last = total;
    }
    times.sort_by(f64::total_cmp);
    let best = times[0];
    let median = times[times.len() / 2];
    let rays = w as u64 * h as u64;
    BenchResult {
        scene: r.scene().name.clone(),
        accel: r.accel().name().to_string(),
        width: w,
        height: h,
        threads: rayon::current_num_threads(),
        rays,
        hits: last.0,
        checksum: last.1,
        build_s: r.build_time().as_secs_f64(),
        best_s: best,
        median_s: median,
        mrays_per_s: rays as f64 / best / 1e6,
        single: mode.single,
        walk_all: mode.walk_all,
        walked,
        counters: last.2,
    }
}

/// Row `j` from the item buffer `items`: hits, sum of hit distances in
/// pixel order, and counters.
fn listed_row(r: &Renderer, j: u32, items: &ItemBuffer) -> (u64, f64, Counters) {
    let objects = &r.scene().objects;
    let cam = r.camera();
    let q = Query::new(cam.hither, f64::INFINITY);
    let mut out = (0u64, 0f64, Counters::default());
    for i in 0..r.width() {
        let ray = cam.pixel_ray(i, j);
        let sight = Sight::Listed(items, i, j);
        let (hit, _) = r
            .accel()
            .intersect_eye(objects, &ray, &q, sight, &mut out.2);
        if let Some(hit) = hit {
            out.0 += 1;
            out.1 += hit.t;
        }
    }
    out
}

/// Rows `j` and `j + 1` (when there is one): hits, sum of hit distances in
/// pixel order, and counters (all in the first row's entry). Only the
/// columns `outline` keeps walk (all without one); the others test the
/// objects outside the tree, if there are any.
fn row_pair(
    r: &Renderer,
    j: u32,
    single_rays: bool,
    outline: Option<&Outline>,
) -> Vec<(u64, f64, Counters)> {
    let (w, h) = (r.width(), r.height());
    let objects = &r.scene().objects;
    let cam = r.camera();
    let rows = if j + 1 < h { 2 } else { 1 };
    let mut out = vec![(0u64, 0f64, Counters::default()); rows];
    let mut c = Counters::default();
    let mut add = |row: usize, hit: Option<Hit>| {
        if let Some(hit) = hit {
            out[row].0 += 1;
            out[row].1 += hit.t;
        }
    };
    // Every walk tries the last eye ray's start leaf first (as the
    // renderer's eye rays do; the hits are the same).
    let query = Query::new(cam.hither, f64::INFINITY);
    let range = query.range;
    let spans = outline.map_or_else(
        || {
            vec![Span {
                cols: 0..w,
                near: range.0,
            }]
        },
        |o| o.spans(j..j + rows as u32, w),
    );
    let outside_tested = r.accel().tests_outside();
    let outside = |i: u32, row: usize, c: &mut Counters| {
        if !outside_tested {
            c.rays_outside_outline += 1;
            return None;
        }
        let ray = cam.pixel_ray(i, j + row as u32);
        r.accel()
            .intersect_eye(objects, &ray, &query, Sight::Apart, c)
            .0
    };
    // Each row's pixels in order: before, in and after each span.
    let mut hint = NONE;
    let single = |i: u32, j: u32, near: f64, hint: &mut u32, c: &mut Counters| {
        let ray = cam.pixel_ray(i, j);
        let q = query.from_leaf(*hint);
        let (hit, leaves) = r
            .accel()
            .intersect_eye(objects, &ray, &q, Sight::Beyond(near), c);
        if leaves.start != NONE {
            *hint = leaves.start;
        }
        hit
    };
    let mut done = 0;
    for Span { cols, near } in spans {
        for row in 0..rows {
            for i in done..cols.start {
                let hit = outside(i, row, &mut c);
                add(row, hit);
            }
        }
        let mut i = cols.start;
        if rows == 2 && !single_rays {
            while i + 1 < cols.end {
                let rays = [
                    cam.pixel_ray(i, j),
                    cam.pixel_ray(i + 1, j),
                    cam.pixel_ray(i, j + 1),
                    cam.pixel_ray(i + 1, j + 1),
                ];
                let q = query.from_leaf(hint);
                let ([a, b, d, e], last) = r.accel().intersect4(objects, &rays, &q, near, &mut c);
                hint = last;
                add(0, a);
                add(0, b);
                add(1, d);
                add(1, e);
                i += 2;
            }
        }
        for row in 0..rows {
            for i in i..cols.end {
                let hit = single(i, j + row as u32, near, &mut hint, &mut c);
                add(row, hit);
            }
        }
        done = cols.end;
    }
    for row in 0..rows {
        for i in done..w {
            let hit = outside(i, row, &mut c);
            add(row, hit);
        }
    }
    out[0].2 = c;
    out
}
