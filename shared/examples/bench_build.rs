//! Build bounds benchmark: build time and peak heap of octree builds over
//! the adversarial families (`octofarm_shared::measure::adversarial`), by
//! family and object count, for the threaded and Glassner octrees; then
//! small adversarial scenes rendered with the octree against brute force,
//! interleaved. Prints the Markdown tables of docs/robustness.md, "Build
//! bounds":
//!
//! ```text
//! cargo run --release -p octofarm-shared --example bench_build [-- MAX_N]
//! ```
//!
//! Peak heap is counted by the global allocator below: the most bytes
//! allocated at once during the build, above what was allocated before it
//! (the scene), and the scene's own bytes.

use octofarm_shared::accel::octree::{Maps, Tree};
use octofarm_shared::accel::{AccelKind, OctreeParams};
use octofarm_shared::measure::adversarial::{FAMILIES, Family, scene};
use octofarm_shared::{RenderSettings, Renderer};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The system allocator, counting the bytes allocated now and at most.
struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn add(bytes: usize) {
    let now = NOW.fetch_add(bytes, Ordering::Relaxed) + bytes;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every call is passed unchanged to `System`, which upholds the
// `GlobalAlloc` contract; the counters only add and subtract sizes.
// The workspace denies `unsafe_code`; counting heap bytes needs a `GlobalAlloc`, an unsafe trait.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as above, the caller's layout goes to `System` as given.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            add(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` / `realloc` above with `layout`.
        unsafe { System.dealloc(ptr, layout) };
        NOW.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: `ptr` came from this allocator with `layout`.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            NOW.fetch_sub(layout.size(), Ordering::Relaxed);
            add(new_size);
        }
        p
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// One build: seconds, peak heap above the scene, scene bytes, nodes,
/// references, the bound on the build's bytes.
fn build(family: Family, n: usize, maps: Option<Maps>) -> (f64, usize, usize, usize, usize, u64) {
    let s = scene(family, n, 1);
    let before = NOW.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let started = Instant::now();
    let tree = Tree::build(&s, &OctreeParams::default(), maps);
    let secs = started.elapsed().as_secs_f64();
    let peak = PEAK.load(Ordering::Relaxed) - before;
    let st = tree.stats();
    (
        secs,
        peak,
        before,
        st.nodes,
        st.references,
        st.limits.bytes(n),
    )
}

/// Median seconds of `rounds` interleaved renders of each accelerator.
fn render_times(family: Family, n: usize, kinds: &[AccelKind], rounds: usize) -> Vec<f64> {
    let s = scene(family, n, 1);
    let renderers: Vec<Renderer> = kinds
        .iter()
        .map(|&accel| {
            let settings = RenderSettings {
                accel,
                width: Some(256),
                height: Some(256),
                ..Default::default()
            };
            Renderer::new(s.clone(), &settings).expect("renders")
        })
        .collect();
    let mut times = vec![Vec::new(); kinds.len()];
    for _ in 0..rounds {
        for (k, r) in renderers.iter().enumerate() {
            let started = Instant::now();
            std::hint::black_box(r.render_rows(0..r.height()));
            times[k].push(started.elapsed().as_secs_f64());
        }
    }
    times
        .into_iter()
        .map(|mut t| {
            t.sort_by(f64::total_cmp);
            t[t.len() / 2]
        })
        .collect()
}

fn main() {
    let max_n: usize = std::env::args()
        .nth(1)
        .map_or(100_000, |a| a.parse().expect("MAX_N is a count"));
    let counts: Vec<usize> = [100, 1_000, 10_000, 100_000]
        .into_iter()
        .filter(|&n| n <= max_n)
        .collect();
    println!(
        "| family | n | threaded build (s) | threaded peak (B/object) | glassner build (s) | glassner peak (B/object) | bound (B/object) | nodes / n | references / n | scene (B/object) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &family in FAMILIES {
        for &n in &counts {
            let (t1, p1, scene_bytes, nodes, refs, bound) = build(family, n, Some(Maps::M123));
            let (t2, p2, _, _, _, _) = build(family, n, None);
            let per = |b: usize| b as f64 / n as f64;
            println!(
                "| {family} | {n} | {t1:.3} | {:.0} | {t2:.3} | {:.0} | {:.0} | {:.2} | {:.2} | {:.0} |",
                per(p1),
                per(p2),
                bound as f64 / n as f64,
                per(nodes),
                per(refs),
                per(scene_bytes),
            );
        }
    }
    println!();
    println!("| scene (256x256) | brute (s) | threaded (s) | threaded / brute |");
    println!("|---|---:|---:|---:|");
    for (family, n) in [
        (Family::DuplicateSpheres, 20),
        (Family::DuplicateTriangles, 20),
        (Family::Near(1e-7), 20),
        (Family::Concentric, 20),
    ] {
        let t = render_times(family, n, &[AccelKind::Brute, AccelKind::Threaded], 7);
        println!(
            "| {n} {family} | {:.4} | {:.4} | {:.2} |",
            t[0],
            t[1],
            t[1] / t[0]
        );
    }
}
