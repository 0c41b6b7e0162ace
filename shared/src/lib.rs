//! # octofarm-shared: the renderer every worker runs
//!
//! A Whitted-style ray tracer for NFF scenes, after a ~1990 thesis on
//! threaded octrees. Module map:
//!
//! | module | owns |
//! |---|---|
//! | [`nff`] | NFF text -> [`Scene`]: tokens, grammar, errors with file:line:column, limits |
//! | [`scene`] | the scene model: view, lights, materials, objects |
//! | [`geometry`] | rays, boxes, shapes (sphere, triangle, polygon, cone) and their intersection |
//! | [`camera`] | primary rays through pixels |
//! | [`outline`] | where in the image a convex body can be seen: the pixels a primary ray may meet it through |
//! | [`accel`] | which objects a ray is tested against (brute force, octrees) |
//! | [`shade`] | Whitted shading: lights, shadows, reflection, refraction |
//! | [`render`] | settings, the [`Renderer`], deterministic parallel rows |
//! | [`sampling`] | antialiasing: stratified jitter, adaptive subdivision, per-pixel seeds |
//! | [`plan`] | what a scene lets a render leave out, decided exactly at load time |
//! | [`report`] | error against run time: reference, sweeps, RMSE / PSNR, Pareto front |
//! | [`counters`] | statistics in the thesis' terms |
//! | [`image_out`] | PNG and PFM output |
//! | [`bench`] | the primary-ray benchmark |
//! | [`error`] | the crate's one error type |

pub mod accel;
pub mod bench;
pub mod camera;
pub mod counters;
pub mod error;
pub mod geometry;
pub mod image_out;
pub mod item_buffer;
pub mod light_buffer;
pub mod nff;
pub mod outline;
pub mod packed;
pub mod plan;
pub mod render;
pub mod report;
pub mod sampling;
pub mod scene;
pub mod shade;

pub use accel::AccelKind;
pub use counters::Counters;
pub use error::{Error, Result};
pub use render::{RenderSettings, Renderer, RowBlock};
pub use sampling::AaMode;
pub use scene::Scene;
