//! The thesis' threaded octree walk: the voxel past an exit is reached by the
//! surround pointer of the exit face. The node reached is the same size as
//! the leaf (Map 2) or bigger; when it is split, the search descends from it,
//! not from the root. Edge and corner exits hop once per exit axis (Map 3:
//! across the first face, then across the second from the node reached, and
//! so on); without Map 3 they search from the root, as the thesis' "Map 1"
//! and "Map 2" runs did. Must not build pointers (see `build`).

use super::build::{NONE, Tree, face};
use super::params::Maps;
use super::walk::{NextLeaf, inside};
use crate::counters::Counters;
use glam::DVec3;

/// Next leaf by surround pointers.
pub struct Surround {
    /// Which maps are on.
    pub maps: Maps,
}

impl NextLeaf for Surround {
    #[inline(always)]
    fn next(
        &self,
        tree: &Tree,
        leaf: u32,
        exits: u32,
        positive: [bool; 3],
        q: DVec3,
        c: &mut Counters,
    ) -> u32 {
        self.search(tree, leaf, exits, positive, q, c)
    }

    #[inline(always)]
    fn next_in_cube(
        &self,
        tree: &Tree,
        leaf: u32,
        exits: u32,
        positive: [bool; 3],
        q: DVec3,
        c: &mut Counters,
    ) -> Option<u32> {
        // 1. A face exit: the hop of `search`'s step 1; a node inside the
        //    cube (`in_root`, checked at the build) that holds the point puts
        //    it in the cube: no cube test.
        if exits & (exits - 1) == 0 {
            let qa = q.to_array();
            let a = exits.trailing_zeros() as usize;
            let node = &tree.nodes[leaf as usize];
            let lo = node.min.to_array()[a];
            let beyond = !(qa[a] >= lo && qa[a] <= lo + node.size);
            let n = if beyond {
                tree.surround[leaf as usize][face(a, positive[a])]
            } else {
                leaf
            };
            if n != NONE && tree.nodes[n as usize].holds(qa) && tree.in_root[n as usize] {
                c.pointer_hops += beyond as u64;
                return Some(leaf_from(tree, n, q, c));
            }
        }
        // 2. Anything else: the cube test, then the full search.
        if !inside(&tree.root, q) {
            return None;
        }
        Some(self.search(tree, leaf, exits, positive, q, c))
    }
}

/// The leaf holding `q` from node `n`, which holds it: `n` itself, or a
/// descent from it when it is split.
#[inline(always)]
fn leaf_from(tree: &Tree, n: u32, q: DVec3, c: &mut Counters) -> u32 {
    if !tree.nodes[n as usize].is_leaf() {
        c.tree_searches_neighbour += 1;
        return tree.descend(n, q, &mut c.descent_steps);
    }
    n
}

impl Surround {
    /// The leaf holding `q`, which is in the cube, by pointer hops from
    /// `leaf` (see [`NextLeaf::next`]).
    #[inline(always)]
    fn search(
        &self,
        tree: &Tree,
        leaf: u32,
        exits: u32,
        positive: [bool; 3],
        q: DVec3,
        c: &mut Counters,
    ) -> u32 {
        let qa = q.to_array();
        let mut n = leaf;
        if exits & (exits - 1) == 0 {
            // 1. A face exit (nearly every exit): one hop, when the point is
            //    beyond the face (it is, unless Min_len / 2 rounds away
            //    against the coordinates).
            let a = exits.trailing_zeros() as usize;
            let node = &tree.nodes[n as usize];
            let lo = node.min.to_array()[a];
            if !(qa[a] >= lo && qa[a] <= lo + node.size) {
                n = tree.surround[n as usize][face(a, positive[a])];
                c.pointer_hops += 1;
            }
        } else {
            // 2. Without Map 3, an edge or corner exit is a search from the root.
            if !self.maps.three() {
                c.tree_searches_root += 1;
                return tree.descend(0, q, &mut c.descent_steps);
            }
            // 3. One hop per exit axis whose face the point is still beyond.
            for a in 0..3 {
                if exits & (1 << a) == 0 {
                    continue;
                }
                let node = &tree.nodes[n as usize];
                let lo = node.min.to_array()[a];
                let hi = lo + node.size;
                if qa[a] >= lo && qa[a] <= hi {
                    continue;
                }
                n = tree.surround[n as usize][face(a, positive[a])];
                c.pointer_hops += 1;
                if n == NONE {
                    break;
                }
            }
        }
        // 4. A pointer chain that does not hold the point (only after rounding
        //    trouble) falls back to the root.
        if n == NONE || !tree.nodes[n as usize].holds(qa) {
            c.tree_searches_root += 1;
            return tree.descend(0, q, &mut c.descent_steps);
        }
        // 5. A split neighbour: descend from it.
        leaf_from(tree, n, q, c)
    }
}
