//! Measuring tools: what the renderer costs and how far its shortcuts are
//! from the reference. Owns timing, sweeps and error metrics; must not
//! change what a render computes.
//!
//! | module | owns |
//! |---|---|
//! | [`adversarial`] | seeded scenes that are hard for an octree to build (the build-bound tests and benchmark) |
//! | [`bench`] | the primary-ray benchmark (`octofarm bench`) |
//! | [`report`] | error against run time (`octofarm report`): reference, sweeps, RMSE / PSNR, Pareto front |

pub mod adversarial;
pub mod bench;
pub mod report;
