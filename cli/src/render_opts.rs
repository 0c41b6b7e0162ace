//! The render options every command that renders shares (`render`, `submit`,
//! `bench`, `report`), and their mapping onto [`RenderSettings`]. Owns flag
//! names, help text and defaults; must not render.

use octofarm_shared::accel::{Maps, OctreeParams, octree::params};
use octofarm_shared::render::{DEFAULT_AA_MAX_DEPTH, DEFAULT_AA_THRESHOLD};
use octofarm_shared::{AaMode, AccelKind, RenderSettings};

/// Options that decide the pixels of a render.
#[derive(clap::Args, Debug, Clone)]
pub struct RenderOpts {
    /// Image size as WIDTHxHEIGHT (default: the scene's `resolution`).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Deepest ray-tree level; the eye ray is level 1 (the thesis used 10).
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub max_depth: u32,
    /// Do not cast secondary rays whose weight in the pixel is below X
    /// (the thesis' adaptive depth control; 0 = never cut).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "X",
        allow_negative_numbers = true
    )]
    pub cutoff: f64,
    /// Ambient intensity: the ambient term is X x Kd x the surface colour (NFF has no
    /// ambient coefficient, so the diffuse weight Kd stands in for it). 0.2 is this
    /// renderer's choice; SPD's POV-Ray export writes `ambient 0` for most materials.
    #[arg(
        long,
        default_value_t = 0.2,
        value_name = "X",
        allow_negative_numbers = true
    )]
    pub ambient: f64,
    /// Acceleration structure: auto (brute force for tiny scenes, else the
    /// threaded octree), brute (test every object), glassner (octree,
    /// top-down search), threaded (octree with surround pointers).
    #[arg(long, default_value_t = AccelKind::Auto, value_name = "A")]
    pub accel: AccelKind,
    /// Octree: a voxel listing more objects than N splits (the thesis used 8).
    #[arg(long, default_value_t = params::DEFAULT_MAX_OBJECTS, value_name = "N")]
    pub max_objects: usize,
    /// Octree: deepest level a voxel may split to (root = 0).
    #[arg(long, default_value_t = params::DEFAULT_MAX_DEPTH, value_name = "N")]
    pub max_tree_depth: u32,
    /// Threaded octree pointer maps: 1 (Table I), 12 (+ same-size
    /// neighbours), 123 (+ edge and corner hops).
    #[arg(long, default_value_t = Maps::M123, value_name = "M")]
    pub maps: Maps,
    /// Samples per pixel with --aa none: stratified and jittered in a grid of
    /// strata (square when N is a square, else the most square factoring,
    /// N x 1 for a prime); 1 = the pixel centre, unjittered.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub spp: u32,
    /// Antialiasing: none (--spp samples a pixel) or adaptive (Whitted: sample
    /// the pixel's corners, split squares whose corners differ).
    #[arg(long, default_value_t = AaMode::None, value_name = "MODE")]
    pub aa: AaMode,
    /// Adaptive AA: split the pixel where its corner colours (clamped to
    /// 0..1) differ by more than X in some channel; a quarter where they
    /// differ by more than 4X, an eighth-side square by 16X, and so on.
    #[arg(long, default_value_t = DEFAULT_AA_THRESHOLD, value_name = "X", allow_negative_numbers = true)]
    pub aa_threshold: f64,
    /// Adaptive AA: most levels of splitting (3 = down to 8 x 8 squares a pixel; at most 6).
    #[arg(long, default_value_t = DEFAULT_AA_MAX_DEPTH, value_name = "N")]
    pub aa_max_depth: u32,
}

impl RenderOpts {
    /// The settings these options describe (threads left at 0 = all cores).
    pub fn to_settings(&self) -> RenderSettings {
        RenderSettings {
            width: self.size.map(|s| s.0),
            height: self.size.map(|s| s.1),
            max_depth: self.max_depth,
            cutoff: self.cutoff,
            ambient: self.ambient,
            accel: self.accel,
            octree: OctreeParams {
                max_objects: self.max_objects,
                max_depth: self.max_tree_depth,
                maps: self.maps,
            },
            spp: self.spp,
            aa: self.aa,
            aa_threshold: self.aa_threshold,
            aa_max_depth: self.aa_max_depth,
            ..RenderSettings::default()
        }
    }
}

/// Parse `WxH` (e.g. `512x512`).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT such as 512x512, found `{s}`"))?;
    let side = |v: &str| -> Result<u32, String> {
        let n: u32 = v
            .trim()
            .parse()
            .map_err(|_| format!("`{v}` is not a whole number of pixels"))?;
        if n == 0 || n > octofarm_shared::nff::limits::MAX_RESOLUTION {
            return Err(format!(
                "{n} pixels is outside 1..={}",
                octofarm_shared::nff::limits::MAX_RESOLUTION
            ));
        }
        Ok(n)
    };
    Ok((side(w)?, side(h)?))
}
