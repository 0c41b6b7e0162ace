//! The voxel walk both octree searches share: clip the ray to the scene's
//! bounds ([`Tree::hull`], inside the cube), find
//! the first leaf (the caller's hint leaf when it surely holds the start
//! point, see [`Leaves`], else a search from the root), and per leaf: test
//! its objects (mailboxed; none when the ray misses the bounds of their
//! surfaces in the leaf, [`Tree::content`]), compute the
//! exit point from the three candidate planes, classify the exit (face, edge,
//! corner), step past it by Min_len / 2 along the exit normal(s), and ask the
//! search ([`NextLeaf`]) for the leaf holding that point.
//!
//! Exactness against brute force: a hit beyond the current leaf's exit does
//! not end the walk; it stays a candidate until the walk has passed its `t`.
//! Objects are tested with `tmax` just above the best `t` so an equal-`t` hit
//! of a lower index (in a later voxel) still wins, as it does in brute force.
//! A leaf's tests are skipped only when the ray misses its content bounds
//! anywhere in `tmin` up to that `tmax`: every hit point of its objects in
//! the leaf is inside them, so the object is found in a leaf holding its hit
//! point (the walk passes through every such leaf before it may stop).
//! Must not shade or build.

use super::apart;
use super::build::{EmptyBox, NONE, Node, Tree};
use super::mailbox;
use crate::accel::prims::PreparedRay;
use crate::accel::{Hit, Query};
use crate::counters::Counters;
use crate::geometry::Ray;
use crate::geometry::float::next_up;
use crate::scene::Object;
use glam::DVec3;

/// Leaves a walk may visit per leaf a straight line can cross (3 * 2^depth)
/// before it is abandoned for brute force (counted in `octree_fallbacks`).
/// Never reached by a sound walk; it only bounds the damage of a numerical
/// surprise.
const STEP_FACTOR: u64 = 4;

/// Where the walk goes after a leaf.
pub trait NextLeaf {
    /// Whether a walk with this search may start in a hint leaf (see
    /// [`Tree::surely_holds`]) instead of searching from the root.
    const TAKES_HINTS: bool = true;

    /// The leaf holding `q`, a point just past `leaf`'s exit; `exits` has bit
    /// `a` set for every axis `a` the ray exits across (1 bit: face, 2: edge,
    /// 3: corner); `positive[a]` is the sign of the ray direction.
    fn next(
        &self,
        tree: &Tree,
        leaf: u32,
        exits: u32,
        positive: [bool; 3],
        q: DVec3,
        c: &mut Counters,
    ) -> u32;

    /// [`NextLeaf::next`] with the cube test first: `None` when `q` is
    /// outside the cube (nothing counted then). A search may skip the cube
    /// test when it finds a node inside the cube that holds `q` (the
    /// threaded search, for face hops: `Tree::in_root`). The packet walk's
    /// lanes use it; the single-ray walk keeps its cube test in
    /// [`Walker::advance`], where it costs less.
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
        if !inside(&tree.root, q) {
            return None;
        }
        Some(self.next(tree, leaf, exits, positive, q, c))
    }
}

/// What every walk over one tree shares: the tree, the search that finds
/// the next leaf, and the scene's objects (the tree lists their indices).
pub struct Scope<'a, N> {
    /// The tree.
    pub tree: &'a Tree,
    /// How the walk finds the next leaf.
    pub search: &'a N,
    /// The scene's objects.
    pub objects: &'a [Object],
}

/// A ray prepared for plane tests: components as arrays (a runtime
/// `DVec3[a]` is a branchy match per access), reciprocal direction (NaN on a
/// zero component: a NaN distance never wins the `<` scan, as an infinite one
/// would not), and which components move at all. The signs are not stored:
/// the walk is compiled once per direction octant (`PX`, `PY`, `PZ`), so every
/// plane choice, step direction and surround face is a constant.
struct Prepared {
    origin: [f64; 3],
    dir: [f64; 3],
    inv: [f64; 3],
    moving: [bool; 3],
}

/// Call `$f::<$n, PX, PY, PZ>($arg, ...)` for the octant of direction `$d`.
macro_rules! by_octant {
    ($d:expr, $f:ident, $n:ty, $($arg:expr),*) => {
        match ($d.x > 0.0, $d.y > 0.0, $d.z > 0.0) {
            (false, false, false) => $f::<$n, false, false, false>($($arg),*),
            (true, false, false) => $f::<$n, true, false, false>($($arg),*),
            (false, true, false) => $f::<$n, false, true, false>($($arg),*),
            (true, true, false) => $f::<$n, true, true, false>($($arg),*),
            (false, false, true) => $f::<$n, false, false, true>($($arg),*),
            (true, false, true) => $f::<$n, true, false, true>($($arg),*),
            (false, true, true) => $f::<$n, false, true, true>($($arg),*),
            (true, true, true) => $f::<$n, true, true, true>($($arg),*),
        }
    };
}

/// A walk in progress through the cube up to `t1`, for a direction whose
/// components are positive where `PX`, `PY`, `PZ` say: the current leaf and
/// the distance at which the ray entered it.
pub(super) struct Walker<const PX: bool, const PY: bool, const PZ: bool> {
    prep: Prepared,
    t: f64,
    t1: f64,
    pub(super) leaf: u32,
    steps_left: u64,
}

/// What [`Walker::advance`] found.
pub(super) enum Step {
    /// The ray went on into a next leaf.
    Next,
    /// The ray left the cube (or passed `t1`).
    Done,
    /// The walk took more steps than a sound one can (abandon it).
    GaveUp,
}

impl<const PX: bool, const PY: bool, const PZ: bool> Walker<PX, PY, PZ> {
    /// Start inside the cube at `t0`: the first leaf, `hint` when search `N`
    /// takes hints and it certainly holds the start point (see
    /// [`Tree::surely_holds`]: then the search from the root would find it
    /// too), else from the root.
    #[inline(always)]
    pub(super) fn new<N: NextLeaf>(
        tree: &Tree,
        ray: &Ray,
        inv: [f64; 3],
        (t0, t1): (f64, f64),
        hint: u32,
        c: &mut Counters,
    ) -> Self {
        let d = ray.dir.to_array();
        let prep = Prepared {
            origin: ray.origin.to_array(),
            dir: d,
            inv,
            moving: d.map(|x| x != 0.0),
        };
        let p = ray.at(t0);
        let leaf = if N::TAKES_HINTS && hint != NONE && tree.surely_holds(hint, p) {
            c.start_hints += 1;
            hint
        } else {
            c.tree_searches_start += 1;
            tree.descend(0, p, &mut c.descent_steps)
        };
        Walker {
            prep,
            t: t0,
            t1,
            leaf,
            steps_left: STEP_FACTOR * 3 * (2u64 << tree.stats().depth) + 64,
        }
    }

    /// The current leaf's exit: distance, exit axes, the point past it.
    #[inline(always)]
    pub(super) fn exit(&self, tree: &Tree, node: &Node) -> (f64, u32, DVec3) {
        exit::<PX, PY, PZ>(
            tree,
            node.min.to_array(),
            node.max().to_array(),
            &self.prep,
            self.t,
        )
    }

    /// False when the ray misses the box `b` everywhere in `tmin..=tmax` (a
    /// leaf's content, see [`Tree::content`]: then it hits none of the
    /// leaf's objects in the leaf). The slab distances come from the ray's
    /// origin, not from the walk: a hit point on the ray just before the
    /// leaf (an edge exit steps past a sliver of the leaf beside it) is in
    /// the box too. A zero direction component gives NaN distances, which
    /// narrow nothing.
    #[inline(always)]
    pub(super) fn meets(&self, b: &[DVec3; 2], (tmin, tmax): (f64, f64)) -> bool {
        let (lo, hi) = (b[0].to_array(), b[1].to_array());
        let positive = [PX, PY, PZ];
        let (mut t0, mut t1) = (tmin, tmax);
        for a in 0..3 {
            let (near, far) = if positive[a] {
                (lo[a], hi[a])
            } else {
                (hi[a], lo[a])
            };
            let tn = (near - self.prep.origin[a]) * self.prep.inv[a];
            let tf = (far - self.prep.origin[a]) * self.prep.inv[a];
            if tn > t0 {
                t0 = tn;
            }
            if tf < t1 {
                t1 = tf;
            }
        }
        t0 <= t1
    }

    /// The exit of the empty box the current leaf is in.
    #[inline(always)]
    fn exit_box(&self, tree: &Tree, b: &EmptyBox) -> (f64, u32, DVec3) {
        exit::<PX, PY, PZ>(tree, b.min, b.max, &self.prep, self.t)
    }

    /// Go on past an empty box's exit (from [`Walker::exit_box`]): the leaf
    /// holding the point past it, from the root.
    #[inline(always)]
    fn jump(&mut self, tree: &Tree, (t_exit, _, q): (f64, u32, DVec3), c: &mut Counters) -> Step {
        if t_exit >= self.t1 || !inside(&tree.root, q) {
            return Step::Done;
        }
        if self.steps_left == 0 {
            return Step::GaveUp;
        }
        self.steps_left -= 1;
        c.empty_skips += 1;
        self.leaf = tree.descend(0, q, &mut c.descent_steps);
        self.t = t_exit;
        Step::Next
    }

    /// Go on past the current leaf's exit (from [`Walker::exit`]).
    #[inline(always)]
    pub(super) fn advance<N: NextLeaf>(
        &mut self,
        tree: &Tree,
        search: &N,
        (t_exit, exits, q): (f64, u32, DVec3),
        c: &mut Counters,
    ) -> Step {
        if t_exit >= self.t1 || !inside(&tree.root, q) {
            return Step::Done;
        }
        if self.steps_left == 0 {
            return Step::GaveUp;
        }
        self.steps_left -= 1;
        count_exit(exits, c);
        self.leaf = search.next(tree, self.leaf, exits, [PX, PY, PZ], q, c);
        self.t = t_exit;
        Step::Next
    }

    /// [`Walker::advance`] for a packet's lane: the cube test left to the
    /// search ([`NextLeaf::next_in_cube`]), which skips it for most face
    /// hops. Same leaves, same counters, except one more counted step in a
    /// walk that gives up (never seen: the tests assert no fallbacks).
    #[inline(always)]
    pub(super) fn advance_lane<N: NextLeaf>(
        &mut self,
        tree: &Tree,
        search: &N,
        (t_exit, exits, q): (f64, u32, DVec3),
        c: &mut Counters,
    ) -> Step {
        if t_exit >= self.t1 {
            return Step::Done;
        }
        let Some(next) = search.next_in_cube(tree, self.leaf, exits, [PX, PY, PZ], q, c) else {
            return Step::Done;
        };
        if self.steps_left == 0 {
            return Step::GaveUp;
        }
        self.steps_left -= 1;
        count_exit(exits, c);
        self.leaf = next;
        self.t = t_exit;
        Step::Next
    }
}

/// The objects listed by leaf `leaf` that a walk is to look at: all of
/// them, or none when `meets` (asked only of a leaf that lists objects)
/// says the walk's ray, or every ray of a packet, misses their bounds in the
/// leaf ([`Tree::content`]; counted `rays` times in `content_misses`).
#[inline(always)]
pub(super) fn to_test<'t>(
    tree: &'t Tree,
    leaf: u32,
    rays: u64,
    meets: impl FnOnce(&[DVec3; 2]) -> bool,
    c: &mut Counters,
) -> &'t [u32] {
    let listed = tree.leaf_objects(&tree.nodes[leaf as usize]);
    if listed.is_empty() || meets(&tree.content[leaf as usize]) {
        listed
    } else {
        c.content_misses += rays;
        &[]
    }
}

/// Count an exit as a face, edge or corner exit, by bit tricks:
/// `count_ones` is a ~15-instruction software popcount on the baseline
/// x86-64 target.
#[inline(always)]
fn count_exit(exits: u32, c: &mut Counters) {
    if exits & (exits - 1) == 0 {
        c.exits_face += 1;
    } else if exits == 7 {
        c.exits_corner += 1;
    } else {
        c.exits_edge += 1;
    }
}

/// Exit of the box `min`..`max` (a leaf or an empty box) for a ray inside it
/// from `t`: the nearest of the three
/// candidate planes (chosen by direction sign; one subtraction and one
/// multiplication each), the axes whose exit plane the exit point is on (or
/// past, within the tolerance), and the point `Min_len / 2` past the exit
/// along those axes' normals.
#[inline(always)]
fn exit<const PX: bool, const PY: bool, const PZ: bool>(
    tree: &Tree,
    min: [f64; 3],
    max: [f64; 3],
    prep: &Prepared,
    t: f64,
) -> (f64, u32, DVec3) {
    let positive = [PX, PY, PZ];
    // 1. The three candidate planes and their distances (a zero direction
    //    component gives NaN, which never wins).
    let plane = |a: usize| if positive[a] { max[a] } else { min[a] };
    let dist = |a: usize| (plane(a) - prep.origin[a]) * prep.inv[a];
    let (t0, t1, t2) = (dist(0), dist(1), dist(2));
    // The first strictly smallest wins, as a scan with `<` from +inf picks
    // (a NaN, from a zero or subnormal direction, never wins).
    let (mut t_exit, mut nearest) = (f64::INFINITY, 0);
    if t0 < t_exit {
        t_exit = t0;
    }
    if t1 < t_exit {
        (t_exit, nearest) = (t1, 1);
    }
    if t2 < t_exit {
        (t_exit, nearest) = (t2, 2);
    }
    // 2. Never behind the walk (a rounding error can put the ray a hair outside).
    //    Neither is NaN (`t_exit` starts at +inf and only takes values that
    //    won a `<`), so a plain select is `f64::max` without its NaN fix-up.
    let t_exit = if t > t_exit { t } else { t_exit };
    let p = [
        prep.origin[0] + prep.dir[0] * t_exit,
        prep.origin[1] + prep.dir[1] * t_exit,
        prep.origin[2] + prep.dir[2] * t_exit,
    ];
    // 3. Every axis whose exit plane the point is on is crossed; step past them.
    //    The other coordinates stay on the voxel's face (clamped as
    //    `DVec3::clamp` does: a rounding error must not put the point outside
    //    the voxel, or the cube), nudged a quarter tolerance the way the ray
    //    goes: a point exactly on a neighbour's split plane then lands on the
    //    side the ray continues into (the `>` of the descent would otherwise
    //    pick one side for every direction, and a ray through a voxel edge
    //    could step back and forth).
    let tau = tree.tol * 0.25;
    let step = |a: usize| -> (u32, f64) {
        let lo = if p[a] > min[a] { p[a] } else { min[a] };
        let clamped = if lo < max[a] { lo } else { max[a] };
        if !prep.moving[a] {
            return (0, clamped);
        }
        let pl = plane(a);
        let beyond = if positive[a] { p[a] - pl } else { pl - p[a] };
        if a == nearest || beyond >= -tau {
            let q = if positive[a] {
                pl + tree.step
            } else {
                pl - tree.step
            };
            (1 << a, q)
        } else {
            (0, clamped + if positive[a] { tau } else { -tau })
        }
    };
    let ((e0, q0), (e1, q1), (e2, q2)) = (step(0), step(1), step(2));
    (t_exit, 1 << nearest | e0 | e1 | e2, DVec3::new(q0, q1, q2))
}

/// The reciprocal direction, once per ray for the cube clip and the walk:
/// `1 / d`, NaN for a zero component (which the clip does not read, and
/// which never wins the walk's `<` scan).
#[inline(always)]
pub(super) fn reciprocal(ray: &Ray) -> [f64; 3] {
    ray.dir
        .to_array()
        .map(|x| if x != 0.0 { 1.0 / x } else { f64::NAN })
}

/// True when `q` is in the closed box.
#[inline]
pub fn inside(b: &crate::geometry::Aabb, q: DVec3) -> bool {
    q.cmpge(b.min).all() && q.cmple(b.max).all()
}

/// The leaves a walk started and ended in (each [`NONE`] when there was no
/// walk): fed back as the start hint of the next walk from near there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Leaves {
    /// The first leaf.
    pub start: u32,
    /// The leaf the walk stopped in (where a hit was found).
    pub end: u32,
}

impl Leaves {
    /// No walk.
    pub const NONE: Leaves = Leaves {
        start: NONE,
        end: NONE,
    };
}

/// Nearest hit in `q.range`: exactly the brute-force answer (whatever
/// `q.hint`, a leaf to try first as the start leaf), for a ray that hits
/// nothing in the tree up to `from` (`q.range.0` when nothing is known; the
/// walk starts there). The objects kept apart from the tree first, then the
/// walk up to their nearest hit.
pub fn nearest<N: NextLeaf>(
    s: &Scope<'_, N>,
    ray: &Ray,
    q: &Query,
    from: f64,
    c: &mut Counters,
) -> (Option<Hit>, Leaves) {
    let (tmin, tmax) = q.range;
    let walk_from = tmin.max(from);
    let tree = s.tree;
    if tree.apart.is_empty() {
        return nearest_in_tree(s, ray, (walk_from, tmax), q.hint, c);
    }
    let outside = apart::nearest(&tree.apart, s.objects, ray, tmin, tmax, c);
    // Up to and including the apart hit's `t`: a tree object as near with a
    // lower index still wins.
    let until = outside.map_or(tmax, |h| next_up(h.t).min(tmax));
    let (hit, leaves) = nearest_in_tree(s, ray, (walk_from, until), q.hint, c);
    (apart::nearer(hit, outside), leaves)
}

/// [`nearest`] among the objects in the tree (a walk that gives up falls
/// back to brute force over all of them).
pub(super) fn nearest_in_tree<N: NextLeaf>(
    s: &Scope<'_, N>,
    ray: &Ray,
    (tmin, tmax): (f64, f64),
    hint: u32,
    c: &mut Counters,
) -> (Option<Hit>, Leaves) {
    let tree = s.tree;
    // Rays that miss the scene's bounds hit nothing; the walk runs only
    // between where they enter and leave them.
    let inv = reciprocal(ray);
    let Some((t0, t1)) = tree.hull.clip(ray, inv, tmin, tmax) else {
        return (None, Leaves::NONE);
    };
    let range = (tmin, tmax, t0, t1, hint);
    let (tree, search, objects) = (s.tree, s.search, s.objects);
    match by_octant!(
        ray.dir, nearest_in, N, tree, search, objects, ray, inv, range, c
    ) {
        Some(found) => found,
        None => {
            c.octree_fallbacks += 1;
            let hit = crate::accel::Brute.intersect(s.objects, ray, tmin, tmax, c);
            (hit, Leaves::NONE)
        }
    }
}

/// [`nearest`] for one direction octant, inside the cube from `t0` to `t1`,
/// trying leaf `hint` first; `None` when the walk gave up. The scope comes
/// as three arguments, not a [`Scope`]: the walk's loop then keeps them in
/// registers (through one, gears-4 renders took 2 % more instructions).
#[inline(never)]
fn nearest_in<N: NextLeaf, const PX: bool, const PY: bool, const PZ: bool>(
    tree: &Tree,
    search: &N,
    objects: &[Object],
    ray: &Ray,
    inv: [f64; 3],
    (tmin, tmax, t0, t1, hint): (f64, f64, f64, f64, u32),
    c: &mut Counters,
) -> Option<(Option<Hit>, Leaves)> {
    let pr = PreparedRay::new(ray, tree.prims.has_triangles());
    mailbox::with(objects.len(), |mb| {
        let mut w = Walker::<PX, PY, PZ>::new::<N>(tree, ray, inv, (t0, t1), hint, c);
        let start = w.leaf;
        let mut st = Nearest::new(tmax);
        let s = Scope {
            tree,
            search,
            objects,
        };
        let found = walk_alone(&s, &pr, (tmin, tmax), &mut w, &mut st, mb, c);
        found.then_some((st.best, Leaves { start, end: w.leaf }))
    })
}

/// A nearest-hit search's state: the best hit so far and the distance up to
/// which objects are tested (just past the best `t`, so an equal `t` of a
/// lower index is still seen).
pub(super) struct Nearest {
    pub(super) best: Option<Hit>,
    pub(super) far: f64,
}

impl Nearest {
    /// No hit yet; objects tested up to `tmax`.
    #[inline(always)]
    pub(super) const fn new(tmax: f64) -> Self {
        Nearest {
            best: None,
            far: tmax,
        }
    }

    /// Test object `j` (not yet tested by this ray) and keep it when it is
    /// nearer, or as near with a lower index.
    #[inline(always)]
    pub(super) fn consider(
        &mut self,
        tree: &Tree,
        objects: &[Object],
        j: u32,
        pr: &PreparedRay,
        (tmin, tmax): (f64, f64),
        c: &mut Counters,
    ) {
        if let Some(s) = tree.prims.test(objects, j, pr, tmin, self.far, c) {
            let better = match self.best {
                None => true,
                Some(b) => b.is_beaten_by(s.t, j),
            };
            if better {
                self.best = Some(Hit {
                    t: s.t,
                    object: j,
                    surface: s,
                });
                self.far = next_up(s.t).min(tmax);
            }
        }
    }

    /// True when the best hit is before a leaf's exit at `t_exit` (by more
    /// than the tree's tolerance: a hit this close to the exit may still be
    /// beaten, or tied by a lower index, in the next leaf).
    #[inline(always)]
    pub(super) fn settled(&self, tree: &Tree, t_exit: f64) -> bool {
        matches!(self.best, Some(b) if b.t + tree.tol <= t_exit)
    }
}

/// The single-ray nearest-hit walk from the walker's current leaf to the
/// end: true when it finished (the answer in `st`), false when it gave up.
#[inline(always)]
pub(super) fn walk_alone<N: NextLeaf, const PX: bool, const PY: bool, const PZ: bool>(
    s: &Scope<'_, N>,
    pr: &PreparedRay,
    range: (f64, f64),
    w: &mut Walker<PX, PY, PZ>,
    st: &mut Nearest,
    mb: &mut mailbox::Mailbox,
    c: &mut Counters,
) -> bool {
    let (tree, search, objects) = (s.tree, s.search, s.objects);
    loop {
        c.voxel_visits += 1;
        let node = &tree.nodes[w.leaf as usize];
        // 1. The leaf's objects not yet tested by this ray. (Empty boxes are
        //    not crossed here: for nearest-hit rays, which mostly stop in a
        //    few leaves, the extra branch and the searches from the root cost
        //    more wall time than the hops they save, though fewer
        //    instructions; see docs/benchmarks.md.)
        for &j in to_test(tree, w.leaf, 1, |b| w.meets(b, (range.0, st.far)), c) {
            if mb.seen(j) {
                c.mailbox_skips += 1;
                continue;
            }
            st.consider(tree, objects, j, pr, range, c);
        }
        // 2. Done when the best hit is before this leaf's exit.
        let exit = w.exit(tree, node);
        if st.settled(tree, exit.0) {
            return true;
        }
        // 3. The next leaf.
        match w.advance(tree, search, exit, c) {
            Step::Next => {}
            Step::Done => return true,
            Step::GaveUp => return false,
        }
    }
}

/// The first object found hit in `q.range` (the walk stops at it; which
/// one is found first depends on the walk, whether one is not), trying
/// leaf `q.hint` first as the start leaf.
pub fn any<N: NextLeaf>(s: &Scope<'_, N>, ray: &Ray, q: &Query, c: &mut Counters) -> Option<u32> {
    let (tree, (tmin, tmax)) = (s.tree, q.range);
    if !tree.apart.is_empty()
        && let Some(j) = apart::any(&tree.apart, s.objects, ray, tmin, tmax, c)
    {
        return Some(j);
    }
    let inv = reciprocal(ray);
    let (t0, t1) = tree.hull.clip(ray, inv, tmin, tmax)?;
    let range = (tmin, tmax, t0, t1, q.hint);
    let (tree, search, objects) = (s.tree, s.search, s.objects);
    match by_octant!(
        ray.dir, any_in, N, tree, search, objects, ray, inv, range, c
    ) {
        Some(hit) => hit,
        None => {
            c.octree_fallbacks += 1;
            crate::accel::Brute.occluder(s.objects, ray, tmin, tmax, c)
        }
    }
}

/// [`any`] for one direction octant, trying leaf `hint` first; `None` when
/// the walk gave up (the scope as three arguments, as in [`nearest_in`]).
#[inline(never)]
fn any_in<N: NextLeaf, const PX: bool, const PY: bool, const PZ: bool>(
    tree: &Tree,
    search: &N,
    objects: &[Object],
    ray: &Ray,
    inv: [f64; 3],
    (tmin, tmax, t0, t1, hint): (f64, f64, f64, f64, u32),
    c: &mut Counters,
) -> Option<Option<u32>> {
    let pr = PreparedRay::new(ray, tree.prims.has_triangles());
    mailbox::with(objects.len(), |mb| {
        let mut w = Walker::<PX, PY, PZ>::new::<N>(tree, ray, inv, (t0, t1), hint, c);
        loop {
            c.voxel_visits += 1;
            let node = &tree.nodes[w.leaf as usize];
            // 1. An empty leaf in a larger empty box: cross the box at once
            //    (shadow rays walk long stretches of empty space to a light).
            if node.skip != NONE {
                let exit = w.exit_box(tree, &tree.empty_boxes[node.skip as usize]);
                match w.jump(tree, exit, c) {
                    Step::Next => continue,
                    Step::Done => return Some(None),
                    Step::GaveUp => return None,
                }
            }
            // 2. Any of the leaf's objects not yet tested by this ray.
            for &j in to_test(tree, w.leaf, 1, |b| w.meets(b, (tmin, tmax)), c) {
                if mb.seen(j) {
                    c.mailbox_skips += 1;
                    continue;
                }
                if tree.prims.test(objects, j, &pr, tmin, tmax, c).is_some() {
                    return Some(Some(j));
                }
            }
            // 3. The next leaf.
            let exit = w.exit(tree, node);
            match w.advance(tree, search, exit, c) {
                Step::Next => {}
                Step::Done => return Some(None),
                Step::GaveUp => return None,
            }
        }
    })
}
