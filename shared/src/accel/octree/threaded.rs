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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::octree::params::OctreeParams;
    use crate::measure::adversarial::{Family, scene};

    /// A tree over 300 overlapping spheres, split several levels deep.
    fn tree(maps: Maps) -> Tree {
        let s = scene(Family::Overlapping, 300, 3);
        let params = OctreeParams {
            max_objects: 4,
            max_depth: 5,
            maps,
        };
        Tree::build(&s, &params, Some(maps))
    }

    /// Per leaf, the points half a smallest-voxel side past the middle of
    /// each face, edge and corner, with the exit axes and their signs.
    fn exits(tree: &Tree) -> Vec<(u32, u32, [bool; 3], DVec3)> {
        let mut out = Vec::new();
        for (i, n) in tree.nodes.iter().enumerate() {
            if !n.is_leaf() {
                continue;
            }
            for k in 1..27u32 {
                // Per axis: 0 = below, 1 = through the middle, 2 = above.
                let d = [k % 3, k / 3 % 3, k / 9];
                if d == [1, 1, 1] {
                    continue;
                }
                let (mut q, mut exits, mut positive) = (n.center(), 0, [false; 3]);
                for a in 0..3 {
                    if d[a] != 1 {
                        exits |= 1 << a;
                        positive[a] = d[a] == 2;
                        let s = if positive[a] { 1.0 } else { -1.0 };
                        q[a] += s * (n.size * 0.5 + tree.step);
                    }
                }
                out.push((i as u32, exits, positive, q));
            }
        }
        out
    }

    #[test]
    fn every_exit_reaches_the_leaf_a_root_descent_finds() {
        // Proves: with each set of maps, the surround-pointer search lands
        // in the leaf that holds the point past a face, edge or corner exit
        // (the leaf Glassner's descent from the root finds), and reports a
        // point outside the cube as such.
        for maps in [Maps::M1, Maps::M12, Maps::M123] {
            let t = tree(maps);
            assert!(t.stats().depth >= 3, "{maps}: too shallow to test");
            let search = Surround { maps };
            let (mut inside_cube, mut outside) = (0, 0);
            for (leaf, exits, positive, q) in exits(&t) {
                let mut c = Counters::default();
                let got = search.next_in_cube(&t, leaf, exits, positive, q, &mut c);
                if !inside(&t.root, q) {
                    assert_eq!(got, None, "{maps}: leaf {leaf} to {q} left the cube");
                    outside += 1;
                    continue;
                }
                let want = t.descend(0, q, &mut 0);
                assert_eq!(
                    got,
                    Some(want),
                    "{maps}: leaf {leaf}, exits {exits:03b}, {q}"
                );
                let mut c = Counters::default();
                assert_eq!(search.next(&t, leaf, exits, positive, q, &mut c), want);
                inside_cube += 1;
            }
            assert!(
                inside_cube > 1000 && outside > 100,
                "{inside_cube} / {outside}"
            );
        }
    }

    #[test]
    fn map_three_hops_where_map_one_searches_from_the_root() {
        // Proves: Map 3 answers edge and corner exits by pointer hops (no
        // search from the root inside the cube), where Map 1 searches from
        // the root for every one of them; face exits hop with either.
        let mut counts = Vec::new();
        for maps in [Maps::M1, Maps::M123] {
            let t = tree(maps);
            let search = Surround { maps };
            let (mut faces, mut others) = (Counters::default(), Counters::default());
            for (leaf, exits, positive, q) in exits(&t) {
                if !inside(&t.root, q) {
                    continue;
                }
                let c = if exits.count_ones() == 1 {
                    &mut faces
                } else {
                    &mut others
                };
                search.next(&t, leaf, exits, positive, q, c);
            }
            counts.push((
                faces.tree_searches_root,
                others.tree_searches_root,
                others.pointer_hops,
            ));
            assert!(
                faces.pointer_hops > 0 && faces.tree_searches_root == 0,
                "{maps}: {faces:?}"
            );
        }
        let (m1, m123) = (counts[0], counts[1]);
        assert!(m1.1 > 1000 && m1.2 == 0, "map 1: {m1:?}");
        assert!(m123.1 == 0 && m123.2 > 1000, "map 123: {m123:?}");
    }
}
