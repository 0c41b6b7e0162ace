//! # octofarm-cli: the `octofarm` command
//!
//! Every command of the `octofarm` binary as a library: the binary (`main.rs`) parses flags
//! into a [`Cli`] and calls [`run`]. Farm commands call into `octofarm-master` (service,
//! client calls, scheduler); local renders call `octofarm-shared`; the one-command farm
//! starts in-process `octofarm-worker`s.
//!
//! Module map:
//!
//! | module | owns |
//! |---|---|
//! | [`commands`] | the flag tree ([`Cli`]) and one file per command: `render`, `bench`, `report`, the farm commands (`serve`, `submit`, `jobs`, `watch`, `fetch`, `cancel`, `rm`; `priority`, `pause`, `resume`, `retry`, `resubmit` in `control`), `simulate`, `health` |
//! | [`json`] | the `--json` objects of the farm commands (schema in `docs/json.md`) |
//! | [`render_opts`] | the render options every rendering command shares, mapped onto `RenderSettings` |
//! | [`image_format`] | which image format an `-o FILE` names (`.png`, `.pfm`), refusing others |
//! | [`scene_upload`] | a scene's size against the master's limit, before sending and when refused |
//! | [`stats`] | `--stats` / `--stats-json` output of a local render |
//! | [`local_farm`] | a private master + N in-process workers for `octofarm render --workers N` |
//! | [`simulate`] | discrete-event simulation of the farm over the master's real scheduler |
//! | [`error`] | the crate's one error enum |
//!
//! Must not touch: the renderer's internals (`octofarm-shared`), scheduling
//! (`octofarm-master`), the worker's loop (`octofarm-worker`).

pub mod commands;
pub mod error;
pub mod image_format;
pub mod json;
pub mod local_farm;
pub mod render_opts;
pub mod scene_upload;
pub mod simulate;
pub mod stats;

pub use commands::{Cli, Command, run};
pub use error::CliError;
