//! How far an octree build may go, whatever the scene: the deepest level
//! for the object count, the budgets of nodes and leaf references, the
//! separation rule, and the memory bound they imply (for a caller that
//! must know before it builds). Owns the limits and the bound; must not
//! build (`build` applies them).
//!
//! A voxel splits only when all of these hold:
//! - it lists more than `max_objects` objects (the thesis' rule);
//! - it is above the depth cap, `min(max_depth, 8 + 1.3 log2 n)` (pbrt's
//!   kd-tree cap, so that a large scene may go deeper than a small one but
//!   no scene deeper than its size warrants);
//! - fewer than [`UNSEPARATED_LEVELS`] splits on its path since the last
//!   that separated some of its objects left two children or more listing
//!   all the voxel's objects and the others none (where objects coincide,
//!   nearly coincide or are nested closer than the voxel, splitting
//!   separates nothing however deep it goes);
//! - its children fit in what is left of the budgets, `nodes <=`
//!   [`NODES_PER_OBJECT`]` n + `[`NODES_FLOOR`] and `references <=`
//!   [`REFS_PER_OBJECT`]` n + `[`REFS_FLOOR`], even if each of its objects
//!   went to all 8 children (so that the lists being made stay within them
//!   too), and the overlap tests made so far plus its own stay within
//!   [`TESTS_PER_OBJECT`]` n + `[`TESTS_FLOOR`] (the build's time). Within
//!   a level the voxels listing the most objects go first; a refused split
//!   does not stop smaller ones that fit. This is what stops objects that
//!   share a point or overlap over large areas (each split separates some
//!   of them, and the references multiply).
//!
//! The shipped scenes meet none of these limits except shells-2 (721
//! spheres nested in a spiral, 4,100 references an object without the
//! budgets), whose tree the node budget caps.

use super::params::OctreeParams;

/// Splits that separated nothing (two children or more listing all the
/// voxel's objects, the others none) after which a voxel splits no more,
/// counted along its path until a split separates some objects (a split
/// that leaves them all in one child, the voxel shrinking around them,
/// neither counts nor ends the run): three such splits have cut the volume
/// in which its objects were not told apart to 1/512. The shipped scenes
/// have runs of 1 at most (shells-2), 0 elsewhere.
pub const UNSEPARATED_LEVELS: u32 = 3;

/// Node budget per object in the tree: the shipped scenes use at most 4.1
/// (teapot-6, within the floor), most under 3.
pub const NODES_PER_OBJECT: usize = 4;
/// Nodes every tree may have, however few its objects (at most 32 MB):
/// room for a small scene whose objects need a deep tree, as shells-1's
/// 361 spheres do (75,289 nodes).
pub const NODES_FLOOR: usize = 1 << 17;
/// Leaf-reference budget per object in the tree: the shipped scenes use at
/// most 10.4 (tetra-3, within the floor), 8 or less from 2,000 objects up.
pub const REFS_PER_OBJECT: usize = 12;
/// References every tree may have, however few its objects (2 MB;
/// shells-1 has 352,566).
pub const REFS_FLOOR: usize = 1 << 19;

/// Overlap-test budget per object in the tree (the build's time): the
/// shipped scenes make at most 107 (teapot-6), most under 80.
pub const TESTS_PER_OBJECT: u64 = 160;
/// Overlap tests every build may make, however few its objects (well
/// under a second): shells-1 makes 0.9 million.
pub const TESTS_FLOOR: u64 = 1 << 21;

/// Depth cap `8 + 1.3 log2 n` (pbrt's kd-tree): base levels.
const DEPTH_BASE: f64 = 8.0;
/// Depth cap: levels per doubling of the object count.
const DEPTH_PER_DOUBLING: f64 = 1.3;

/// Bytes a node costs when built: the node (72), its six surround
/// pointers (24), its content bounds (48), its in-cube flag (1), an empty
/// box (48, at most one a node) and its pending entry while its level is
/// built (40), rounded up to 256: the arrays grow by doubling, so up to
/// twice each.
pub const NODE_BYTES: usize = 256;
/// Bytes a leaf reference costs: a `u32`, up to twice by the vectors'
/// doubling, and the same again for the one copy from a level's lists into
/// the final list. The references live at once (finished leaves, the
/// level's lists, the children's lists being made) stay within the budget,
/// as a split is only made when its worst case fits.
pub const REF_BYTES: usize = 16;
/// Bytes per object in the tree besides nodes and references: its bounds
/// (48) and its compact copy for the leaf tests (at most 80), and the
/// hull's and the apart choice's passes, rounded up.
pub const OBJECT_BYTES: usize = 256;

/// The limits one build works under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Limits {
    /// Deepest level a voxel may split to (root = 0).
    pub depth: u32,
    /// Most nodes, the root included.
    pub nodes: usize,
    /// Most object references in all leaves (and in the lists of a level
    /// being built).
    pub refs: usize,
    /// Most object-against-child-box tests choosing children's lists (the
    /// build's work).
    pub tests: u64,
}

impl Limits {
    /// The limits of a tree over `n` objects built with `params`.
    pub fn for_objects(n: usize, params: &OctreeParams) -> Limits {
        Limits {
            depth: params.max_depth.min(depth_cap(n)),
            nodes: NODES_PER_OBJECT
                .saturating_mul(n)
                .saturating_add(NODES_FLOOR),
            refs: REFS_PER_OBJECT.saturating_mul(n).saturating_add(REFS_FLOOR),
            tests: TESTS_PER_OBJECT
                .saturating_mul(n as u64)
                .saturating_add(TESTS_FLOOR),
        }
    }

    /// An upper bound on the heap bytes a build over `n` objects under
    /// these limits holds at once: the finished tree and what building it
    /// needs on the way.
    pub fn bytes(&self, n: usize) -> u64 {
        self.nodes as u64 * NODE_BYTES as u64
            + self.refs as u64 * REF_BYTES as u64
            + n as u64 * OBJECT_BYTES as u64
    }
}

/// `8 + 1.3 log2 n`, rounded down (8 for `n <= 1`).
pub fn depth_cap(n: usize) -> u32 {
    let n = n.max(1) as f64;
    (DEPTH_BASE + DEPTH_PER_DOUBLING * n.log2()).floor() as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_cap_grows_with_log_n_and_never_lifts_max_depth() {
        // Proves: the cap is pbrt's 8 + 1.3 log2 n, and a tree never goes
        // deeper than `max_depth` asks.
        assert_eq!(depth_cap(0), 8);
        assert_eq!(depth_cap(1), 8);
        assert_eq!(depth_cap(2), 9);
        assert_eq!(depth_cap(1024), 21);
        assert_eq!(depth_cap(100_000), 29);
        let p = OctreeParams::default();
        assert_eq!(Limits::for_objects(9, &p).depth, p.max_depth);
        let deep = OctreeParams { max_depth: 20, ..p };
        assert_eq!(Limits::for_objects(9, &deep).depth, 12);
    }

    #[test]
    fn budgets_and_bound_grow_linearly_with_the_object_count() {
        // Proves: doubling a large object count at most doubles the bound
        // (plus the floors), and no count overflows it.
        let p = OctreeParams::default();
        let (a, b) = (
            Limits::for_objects(50_000, &p),
            Limits::for_objects(100_000, &p),
        );
        assert!(b.bytes(100_000) <= 2 * a.bytes(50_000));
        assert!(b.nodes <= 2 * a.nodes && b.refs <= 2 * a.refs);
        assert!(Limits::for_objects(usize::MAX / 2, &p).bytes(1 << 40) > 0);
    }
}
