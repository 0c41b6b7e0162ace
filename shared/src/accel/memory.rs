//! What building a scene's accelerator may cost in memory, known before
//! it is built: a bound from the object count, the light count, the image
//! size and the build's limits (`octree::budget`, the item buffer's and the
//! light buffers' caps). A worker compares it with its memory budget and
//! refuses a scene that does not fit instead of building it. Owns the
//! bound; must not build.

use super::light_buffer::{self, CELLS};
use super::octree::Limits;
use super::{AUTO_OCTREE_MIN_OBJECTS, AccelKind, OctreeParams, item_buffer};
use crate::scene::Scene;

/// Bytes a light buffer holds per object while it is made: its entry and
/// its six face rectangles (256), twice for the vector's doubling.
const LIGHT_SEEN_BYTES: u64 = 512;
/// Bytes of one light-buffer entry, kept once and packed once.
const LIGHT_ENTRY_BYTES: u64 = 2 * std::mem::size_of::<light_buffer::Entry>() as u64;
/// Bytes of one item-buffer entry: gathered (up to twice by doubling) and
/// packed.
const ITEM_ENTRY_BYTES: u64 = 3 * std::mem::size_of::<item_buffer::Entry>() as u64;

/// A bound on the bytes of what a render builds over its scene, by part.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Estimate {
    /// The octree, while built and after ([`Limits::bytes`]); 0 for brute force.
    pub tree: u64,
    /// The camera's item buffer.
    pub item_buffer: u64,
    /// The lights' light buffers.
    pub light_buffers: u64,
}

impl Estimate {
    /// A bound on what a render of `scene` at `width` x `height` with
    /// accelerator `kind` (octrees with `params`) builds, before it builds
    /// anything.
    pub fn of(
        scene: &Scene,
        kind: AccelKind,
        params: &OctreeParams,
        width: u32,
        height: u32,
    ) -> Estimate {
        let n = scene.objects.len();
        let octree = match kind {
            AccelKind::Brute => false,
            AccelKind::Auto => n > AUTO_OCTREE_MIN_OBJECTS,
            AccelKind::Glassner | AccelKind::Threaded => true,
        };
        if !octree {
            return Estimate::default();
        }
        let pixels = width as u64 * height as u64;
        let item_entries = (item_buffer::MAX_ENTRIES_PER_PIXEL as u64 * pixels)
            .min(item_buffer::MAX_ENTRIES as u64);
        let tiles = (width.div_ceil(item_buffer::TILE) as u64)
            * (height.div_ceil(item_buffer::TILE) as u64);
        let lights = scene.lights.len() as u64;
        let light_entries =
            (lights * light_buffer::MAX_ENTRIES as u64).min(light_buffer::MAX_ENTRIES_ALL as u64);
        let cells = 6 * (CELLS as u64 * CELLS as u64 + 1);
        Estimate {
            tree: Limits::for_objects(n, params).bytes(n),
            item_buffer: item_entries * ITEM_ENTRY_BYTES + (tiles + 1) * 4,
            light_buffers: if lights == 0 {
                0
            } else {
                light_entries * LIGHT_ENTRY_BYTES
                    + lights * (cells * 4 + n as u64 * 4)
                    + n as u64 * LIGHT_SEEN_BYTES
            },
        }
    }

    /// The sum of the parts.
    pub fn total(&self) -> u64 {
        self.tree + self.item_buffer + self.light_buffers
    }
}
