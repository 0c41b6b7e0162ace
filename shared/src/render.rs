//! Rendering rows of an image: the settings of a render, the [`Renderer`]
//! that holds a scene with its built accelerator, and deterministic, parallel
//! rendering of any run of scanlines (a farm task or a whole image). Owns
//! pixel order and parallelism; must not parse, shade (see `shade`) or write files.

use crate::accel::item_buffer::ItemBuffer;
use crate::accel::light_buffer::{LightBuffer, MAX_ENTRIES_ALL};
use crate::accel::outline::Span;
use crate::accel::{Accel, AccelKind, OctreeParams, Query, Sight};
use crate::camera::Camera;
use crate::counters::Counters;
use crate::error::{Error, Result};
use crate::nff::limits::MAX_RESOLUTION;
use crate::plan::Plan;
use crate::sampling::{AaMode, MAX_AA_DEPTH, MAX_SPP, Sampler, Scratch};
use crate::scene::Scene;
use crate::shade::{ShadeParams, Tracer};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::time::{Duration, Instant};

/// Everything that decides the pixels of a render besides the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RenderSettings {
    /// Image width; `None` takes the scene's `resolution`.
    pub width: Option<u32>,
    /// Image height; `None` takes the scene's `resolution`.
    pub height: Option<u32>,
    /// Deepest ray-tree level (the eye ray is level 1). The thesis used 10.
    pub max_depth: u32,
    /// Weight under which secondary rays are not cast (0 = no cutoff).
    pub cutoff: f64,
    /// Ambient intensity: the term is `ambient * Kd * colour` (NFF has no ambient
    /// coefficient). 0.2 is this renderer's own default; SPD's POV-Ray export writes
    /// `ambient 0` for most materials, which `ambient = 0` reproduces.
    pub ambient: f64,
    /// Which accelerator to build.
    pub accel: AccelKind,
    /// How octrees are built and walked (`glassner`, `threaded`, `auto`).
    pub octree: OctreeParams,
    /// Render threads (0 = every core). Does not change any pixel.
    pub threads: usize,
    /// Samples per pixel for `aa = none`: stratified, jittered (1 = the centre).
    pub spp: u32,
    /// Antialiasing mode.
    pub aa: AaMode,
    /// Adaptive AA: split a square of level `k` (the pixel is level 0) whose
    /// corners, clamped to `[0, 1]`, differ by more than `aa_threshold * 4^k`
    /// in some channel (the spread times the square's share of the pixel).
    pub aa_threshold: f64,
    /// Adaptive AA: levels of splitting allowed (3 = down to 8 x 8 squares a pixel).
    pub aa_max_depth: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: None,
            height: None,
            max_depth: 10,
            cutoff: 0.0,
            ambient: 0.2,
            accel: AccelKind::Auto,
            octree: OctreeParams::default(),
            threads: 0,
            spp: 1,
            aa: AaMode::None,
            aa_threshold: DEFAULT_AA_THRESHOLD,
            aa_max_depth: DEFAULT_AA_MAX_DEPTH,
        }
    }
}

/// Default `--aa-threshold`: 0.05 of full scale at the pixel (0.2 at its
/// quarters), the largest that reaches the RMSE of 16 spp on both `balls-3`
/// and `gears-2` in the sweeps of `docs/error-vs-time.md`.
pub const DEFAULT_AA_THRESHOLD: f64 = 0.05;
/// Default `--aa-max-depth`: 2 levels, down to 4 x 4 squares a pixel (the
/// sweeps: depth 3 costs twice as much for little less error).
pub const DEFAULT_AA_MAX_DEPTH: u32 = 2;

/// Largest `max_depth` accepted (deeper trees only recurse on numerical noise).
pub const MAX_DEPTH_LIMIT: u32 = 64;

impl RenderSettings {
    /// The image size these settings give for a scene of `resolution`: width and height
    /// as set, else the scene's, keeping its aspect when only one side is set.
    pub fn output_size(&self, resolution: (u32, u32)) -> (u32, u32) {
        let (sw, sh) = (
            u64::from(resolution.0.max(1)),
            u64::from(resolution.1.max(1)),
        );
        match (self.width, self.height) {
            (Some(w), Some(h)) => (w, h),
            (Some(w), None) => (w, ((u64::from(w) * sh) / sw).max(1) as u32),
            (None, Some(h)) => (((u64::from(h) * sw) / sh).max(1) as u32, h),
            (None, None) => (sw as u32, sh as u32),
        }
    }

    /// Check the settings against their limits.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if let Some(v) = v
                && !(1..=MAX_RESOLUTION).contains(&v)
            {
                return Err(Error::Settings(format!(
                    "{name} {v} is outside 1..={MAX_RESOLUTION}"
                )));
            }
        }
        if !(1..=MAX_DEPTH_LIMIT).contains(&self.max_depth) {
            return Err(Error::Settings(format!(
                "max depth {} is outside 1..={MAX_DEPTH_LIMIT}",
                self.max_depth
            )));
        }
        if !(self.cutoff.is_finite() && (0.0..=1.0).contains(&self.cutoff)) {
            return Err(Error::Settings(format!(
                "cutoff {} is outside 0..=1",
                self.cutoff
            )));
        }
        if !(self.ambient.is_finite() && self.ambient >= 0.0) {
            return Err(Error::Settings(format!(
                "ambient {} must be a finite number >= 0",
                self.ambient
            )));
        }
        self.octree.validate().map_err(Error::Settings)?;
        if !(1..=MAX_SPP).contains(&self.spp) {
            return Err(Error::Settings(format!(
                "spp {} is outside 1..={MAX_SPP}",
                self.spp
            )));
        }
        if !(self.aa_threshold.is_finite() && (0.0..=1.0).contains(&self.aa_threshold)) {
            return Err(Error::Settings(format!(
                "aa threshold {} is outside 0..=1",
                self.aa_threshold
            )));
        }
        if self.aa_max_depth > MAX_AA_DEPTH {
            return Err(Error::Settings(format!(
                "aa max depth {} is outside 0..={MAX_AA_DEPTH}",
                self.aa_max_depth
            )));
        }
        if self.aa == AaMode::Adaptive && self.spp != 1 {
            return Err(Error::Settings(format!(
                "--spp {} and --aa adaptive do not combine (adaptive chooses its own samples)",
                self.spp
            )));
        }
        Ok(())
    }
}

/// Pixels of a run of rows and what rendering them counted.
#[derive(Debug, Clone, Default)]
pub struct RowBlock {
    /// Linear RGB, row-major, `rows * width` pixels.
    pub pixels: Vec<[f32; 3]>,
    /// Counters of rendering these rows.
    pub counters: Counters,
}

/// A scene ready to render: its camera and built accelerator.
pub struct Renderer {
    scene: Scene,
    accel: Accel,
    camera: Camera,
    params: ShadeParams,
    build_time: Duration,
    sampler: Sampler,
    plan: Plan,
    /// Measurement only: the contribution oracle's floor (0 = off).
    oracle: f64,
    /// Per image row, where its eye rays can see the tree's objects
    /// ([`Accel::outline`]'s pieces); `None` when every eye ray walks.
    seen: Option<Vec<Vec<Span>>>,
    /// Per pixel, the tree's objects its eye rays may see, nearest first
    /// ([`Accel::items`]); when there is one, eye rays use it, not `seen`.
    items: Option<ItemBuffer>,
    /// Per light the plan keeps (in order), its light buffer
    /// ([`Accel::light_buffer`]); empty when a material transmits (shadow
    /// rays then look for every surface they cross) or when measuring
    /// without ([`Renderer::without_items`]).
    light_buffers: Vec<Option<LightBuffer>>,
}

/// The plan's line for eye rays that use the item buffer.
const ITEMS_LEFT_OUT: &str = "octree walks of eye rays: each tests only the objects its pixel \
     lists, nearest first, up to its hit (item buffer)";

/// The plan's line for shadow rays that use the light buffers.
const LIGHTS_LEFT_OUT: &str = "octree walks of shadow rays: each tests only the objects its \
     direction from the light lists, nearest the light first (light buffer)";

/// The plan's line for eye rays that use the outline.
const OUTLINE_LEFT_OUT: &str = "octree walks of eye rays through pixels that see no part of \
     the tree, and the rest's walk before the nearest part they see (outline)";

/// Per image row of `camera`, the pieces of `accel`'s outline
/// ([`Accel::outline`]); `None` when it has none.
fn outline_rows(accel: &Accel, camera: &Camera) -> Option<Vec<Vec<Span>>> {
    let o = accel.outline(camera)?;
    Some(
        (0..camera.height())
            .map(|j| o.spans(j..j + 1, camera.width()))
            .collect(),
    )
}

/// Pixel columns of a tile, the unit of parallel work (a one-row farm task
/// still splits into `width / 32` tiles).
const TILE_COLS: u32 = 32;
/// Pixel rows of a tile: adaptive AA shares corners down a tile's rows, so
/// taller tiles trace fewer rays (on `balls-3` at 256 x 256, 16 -> 64 rows
/// saves 1.4 % of all rays); 32 keeps a 256 x 256 image at 64 tiles.
/// Callers rendering an image in bands should cut them at multiples of this.
pub const TILE_ROWS: u32 = 32;

impl Renderer {
    /// Check `settings` and build the accelerator over `scene`, leaving out
    /// what the scene does not need ([`Plan::for_scene`]).
    pub fn new(scene: Scene, settings: &RenderSettings) -> Result<Self> {
        let plan = Plan::for_scene(&scene);
        Self::with_plan(scene, settings, plan)
    }

    /// [`Renderer::new`] when what it builds over the scene fits in
    /// `max_bytes` by the bound of
    /// [`Estimate`](crate::accel::memory::Estimate), which is known before
    /// anything is built; else [`Error::Memory`](crate::Error::Memory),
    /// having built nothing.
    pub fn new_within(scene: Scene, settings: &RenderSettings, max_bytes: u64) -> Result<Self> {
        settings.validate()?;
        let (width, height) = settings.output_size(scene.view.resolution);
        let bound = crate::accel::memory::Estimate::of(
            &scene,
            settings.accel,
            &settings.octree,
            width,
            height,
        )
        .total();
        if bound > max_bytes {
            return Err(crate::Error::Memory {
                objects: scene.objects.len(),
                needed: bound,
                budget: max_bytes,
            });
        }
        Self::new(scene, settings)
    }

    /// [`Renderer::new`] with a given plan ([`Plan::everything`] leaves nothing out).
    pub fn with_plan(scene: Scene, settings: &RenderSettings, mut plan: Plan) -> Result<Self> {
        settings.validate()?;
        let (width, height) = settings.output_size(scene.view.resolution);
        // Camera-relative coordinates: a scene far from the origin keeps the
        // precision of one near it (the input's own rounding aside).
        let mut scene = scene;
        scene.translate(-scene.view.from);
        crate::precision::check(&scene)?;
        let camera = Camera::new(&scene.view, width, height);
        let started = Instant::now();
        let accel = Accel::build(&scene, settings.accel, &settings.octree);
        // Where each image row sees what the tree holds, with the build
        // (it is per camera, as the build is per scene).
        let items = accel.items(&scene.objects, &camera);
        let seen = if items.is_some() {
            None
        } else {
            outline_rows(&accel, &camera)
        };
        let light_buffers: Vec<Option<LightBuffer>> = if scene.transmits() {
            Vec::new()
        } else {
            let mut budget = MAX_ENTRIES_ALL;
            scene
                .lights
                .iter()
                .enumerate()
                .filter(|(k, _)| !plan.lights_left_out.contains(k))
                .map(|(_, l)| {
                    let lb = accel.light_buffer(&scene.objects, l.position, budget);
                    budget = budget.saturating_sub(lb.as_ref().map_or(0, LightBuffer::len));
                    lb
                })
                .collect()
        };
        let build_time = started.elapsed();
        let params = ShadeParams {
            max_depth: settings.max_depth,
            cutoff: settings.cutoff,
            ambient: settings.ambient,
        };
        let sampler = Sampler {
            aa: settings.aa,
            spp: settings.spp,
            threshold: settings.aa_threshold,
            max_depth: settings.aa_max_depth,
        };
        if settings.accel == AccelKind::Auto && matches!(accel, Accel::Brute(_)) {
            plan.left_out.push(format!(
                "octree (--accel auto: {} objects, too few to gain from one)",
                scene.objects.len()
            ));
        }
        if items.is_some() {
            plan.left_out.push(ITEMS_LEFT_OUT.to_string());
        }
        if seen.is_some() {
            plan.left_out.push(OUTLINE_LEFT_OUT.to_string());
        }
        if light_buffers.iter().any(Option::is_some) {
            plan.left_out.push(LIGHTS_LEFT_OUT.to_string());
        }
        if settings.aa == AaMode::Adaptive {
            plan.left_out.push(format!(
                "extra samples where corners differ by <= {} (adaptive AA)",
                settings.aa_threshold
            ));
        }
        Ok(Renderer {
            scene,
            accel,
            camera,
            params,
            build_time,
            sampler,
            plan,
            oracle: 0.0,
            seen,
            items,
            light_buffers,
        })
    }

    /// This renderer as the contribution oracle of `floor` (a measurement
    /// for `report`, never a render setting: it traces every ray and then
    /// throws away the secondary rays whose actual contribution to the pixel
    /// is under `floor`; see [`Tracer::with_oracle`]).
    pub fn set_oracle(&mut self, floor: f64) {
        self.oracle = floor;
    }

    /// This renderer with its eye rays walking the octree (from the
    /// outline, when there is one) instead of using the item buffer, and
    /// its shadow rays walking instead of using the light buffers: the
    /// same image (a measurement and a test of the walk, never a render
    /// setting).
    pub fn without_items(&mut self) {
        if !self.light_buffers.is_empty() {
            self.light_buffers.clear();
            self.plan.left_out.retain(|l| l != LIGHTS_LEFT_OUT);
        }
        if self.items.take().is_some() {
            self.plan.left_out.retain(|l| l != ITEMS_LEFT_OUT);
            self.seen = outline_rows(&self.accel, &self.camera);
            if self.seen.is_some() {
                self.plan.left_out.push(OUTLINE_LEFT_OUT.to_string());
            }
        }
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.camera.width()
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.camera.height()
    }

    /// The scene, in camera-relative coordinates (the eye at the origin).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The built accelerator.
    pub fn accel(&self) -> &Accel {
        &self.accel
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// What this render leaves out, one line each (for `--stats`).
    pub fn left_out(&self) -> &[String] {
        &self.plan.left_out
    }

    /// Time the accelerator took to build, with the eye rays' item buffer
    /// or outline (see [`Accel::items`], [`Accel::outline`]).
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// The accelerator's build figures ([`Accel::build_stats`]) and the
    /// item buffer's, when there is one.
    pub fn build_stats(&self) -> Vec<(&'static str, String)> {
        let mut out = self.accel.build_stats();
        let lights: Vec<&LightBuffer> = self.light_buffers.iter().flatten().collect();
        if !lights.is_empty() {
            let entries: usize = lights.iter().map(|l| l.len()).sum();
            let bytes: usize = lights.iter().map(|l| l.memory_bytes()).sum();
            out.push(("light buffers", lights.len().to_string()));
            out.push(("light buffer entries", entries.to_string()));
            out.push(("light buffer memory (bytes)", bytes.to_string()));
        }
        if let Some(items) = &self.items {
            out.push(("item buffer entries", items.len().to_string()));
            out.push((
                "item buffer memory (bytes)",
                items.memory_bytes().to_string(),
            ));
        }
        out
    }

    /// Render rows `rows` (clipped to the image) in the current rayon pool.
    /// Each pixel depends only on its coordinates, so the result is the same
    /// for any thread count and any split of the image into row runs.
    pub fn render_rows(&self, rows: Range<u32>) -> RowBlock {
        let rows = rows.start.min(self.height())..rows.end.min(self.height());
        self.render_tiles(rows, 0..self.width())
    }

    /// Render pixels `xs` of row `y` (a row segment; clipped to the image), like
    /// [`Renderer::render_rows`]: the same pixels whatever the split.
    pub fn render_segment(&self, y: u32, xs: Range<u32>) -> RowBlock {
        let xs = xs.start.min(self.width())..xs.end.min(self.width());
        self.render_tiles(y..y + 1, xs)
    }

    /// Render the rectangle `rows x xs` (already clipped) as tiles of
    /// [`TILE_COLS`] x [`TILE_ROWS`] pixels, one tile per unit of parallel work.
    /// Inside a tile pixels go row by row, left to right, so adaptive AA
    /// reuses the corners a pixel shares with its left and upper neighbours;
    /// that changes ray counts only, never a pixel (each lattice point's colour
    /// is a function of its position alone).
    fn render_tiles(&self, rows: Range<u32>, xs: Range<u32>) -> RowBlock {
        let w = xs.len();
        let mut pixels = vec![[0f32; 3]; rows.len() * w];
        let tiles: Vec<(u32, u32)> = rows
            .clone()
            .step_by(TILE_ROWS as usize)
            .flat_map(|y| xs.clone().step_by(TILE_COLS as usize).map(move |x| (x, y)))
            .collect();
        let done: Vec<(Vec<[f32; 3]>, Counters)> = tiles
            .par_iter()
            .map(|&(x0, y0)| {
                let x1 = (x0 + TILE_COLS).min(xs.end);
                let y1 = (y0 + TILE_ROWS).min(rows.end);
                let mut c = Counters::default();
                let mut scratch = Scratch::for_tile(x0, x1 - x0);
                let mut px = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
                // One tracer a tile: its shadow cache and hints are this thread's.
                let mut tracer = Tracer::new(&self.scene, &self.accel, self.params)
                    .with_plan(&self.plan)
                    .with_oracle(self.oracle)
                    .with_light_buffers(&self.light_buffers);
                for j in y0..y1 {
                    // Each row starts with an empty shadow cache and no start
                    // hint, so the counters do not depend on how the rows
                    // were split into tasks.
                    tracer.start_row();
                    let pieces = self.seen.as_ref().map(|s| &s[j as usize][..]);
                    let mut at = pieces.map_or(0, |p| p.partition_point(|s| s.cols.end <= x0));
                    for i in x0..x1 {
                        let sight = match (pieces, &self.items) {
                            (None, Some(items)) => Sight::Listed(items, i, j),
                            (None, None) => Sight::Anywhere,
                            (Some(p), _) => {
                                while at < p.len() && p[at].cols.end <= i {
                                    at += 1;
                                }
                                match p.get(at) {
                                    Some(s) if s.cols.start <= i => Sight::Beyond(s.near),
                                    _ => Sight::Apart,
                                }
                            }
                        };
                        px.push(self.pixel(&tracer, i, j, sight, &mut scratch, &mut c));
                    }
                }
                (px, c)
            })
            .collect();
        let mut counters = Counters::default();
        for (&(x0, y0), (px, c)) in tiles.iter().zip(&done) {
            counters.merge(c);
            let tw = ((x0 + TILE_COLS).min(xs.end) - x0) as usize;
            for (r, line) in px.chunks(tw).enumerate() {
                let at = (y0 - rows.start) as usize + r;
                let from = at * w + (x0 - xs.start) as usize;
                pixels[from..from + tw].copy_from_slice(line);
            }
        }
        RowBlock { pixels, counters }
    }

    /// Colour of pixel `(i, j)`, which sees the tree as `sight` says (for
    /// sample points in the closed pixel square, within the outline's
    /// margin of its centre; any other point walks from the eye).
    fn pixel(
        &self,
        tracer: &Tracer,
        i: u32,
        j: u32,
        sight: Sight<'_>,
        scratch: &mut Scratch,
        c: &mut Counters,
    ) -> [f32; 3] {
        let (cx, cy) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
        let col = self.sampler.pixel(i, j, scratch, c, |x, y, c| {
            let ray = self.camera.ray_through(x, y);
            c.rays_primary += 1;
            let inside = (x - cx).abs() <= 0.5 && (y - cy).abs() <= 0.5;
            let sight = if inside { sight } else { Sight::Anywhere };
            tracer.trace_eye(&ray, self.camera.hither, sight, c)
        });
        [col.x as f32, col.y as f32, col.z as f32]
    }

    /// Primary-hit distance of every pixel in `rows` (0 for a miss), for depth images.
    pub fn depth_rows(&self, rows: Range<u32>) -> Vec<f32> {
        let w = self.width();
        let objects = &self.scene.objects;
        (rows.start * w..rows.end.min(self.height()) * w)
            .into_par_iter()
            .map(|index| {
                let ray = self.camera.pixel_ray(index % w, index / w);
                let mut c = Counters::default();
                let q = Query::new(self.camera.hither, f64::INFINITY);
                self.accel
                    .intersect(objects, &ray, &q, &mut c)
                    .0
                    .map_or(0.0, |h| h.t as f32)
            })
            .collect()
    }
}
