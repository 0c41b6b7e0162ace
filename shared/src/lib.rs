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
//! | [`accel`] | which objects a ray is tested against: brute force, octrees, and what they build for a camera or a light (outline, item buffer, light buffers) |
//! | [`shade`] | Whitted shading: lights, shadows, reflection, refraction |
//! | [`render`] | settings, the [`Renderer`], deterministic parallel rows |
//! | [`sampling`] | antialiasing: stratified jitter, adaptive subdivision, per-pixel seeds |
//! | [`precision`] | whether f64 can resolve what the camera sees (magnitude against distance from the eye) |
//! | [`plan`] | what a scene lets a render leave out, decided exactly at load time |
//! | [`counters`] | statistics in the thesis' terms |
//! | [`image_out`] | PNG and PFM output |
//! | [`measure`] | measuring tools: the primary-ray benchmark ([`bench`]), error against run time ([`report`]) |
//! | [`error`] | the crate's one error type |

pub mod accel;
pub mod camera;
pub mod counters;
pub mod error;
pub mod geometry;
pub mod image_out;
pub mod measure;
pub mod nff;
pub mod plan;
pub mod precision;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod shade;

pub use accel::AccelKind;
pub use counters::Counters;
pub use error::{Error, Result};
pub use measure::{bench, report};
pub use render::{RenderSettings, Renderer, RowBlock};
pub use sampling::AaMode;
pub use scene::Scene;
