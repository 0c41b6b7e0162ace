//! Glassner's (1984) "top-down search", the thesis' baseline: the voxel past
//! an exit is found by descending from the root to the leaf holding the
//! point Min_len / 2 past the exit, every time. Must not use surround pointers.

use super::build::Tree;
use super::walk::NextLeaf;
use crate::counters::Counters;
use glam::DVec3;

/// Next leaf by a descent from the root.
pub struct TopDown;

impl NextLeaf for TopDown {
    /// The thesis' baseline finds every ray's first voxel from the root, as
    /// Glassner's paper does.
    const TAKES_HINTS: bool = false;

    #[inline]
    fn next(
        &self,
        tree: &Tree,
        _leaf: u32,
        _exits: u32,
        _positive: [bool; 3],
        q: DVec3,
        c: &mut Counters,
    ) -> u32 {
        c.tree_searches_root += 1;
        tree.descend(0, q, &mut c.descent_steps)
    }
}
