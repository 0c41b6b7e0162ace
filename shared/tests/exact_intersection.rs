//! Seeded property tests of the intersection routines against exact
//! rational arithmetic (plus a 2^-200-accurate square root): hit/miss must
//! agree wherever the exact answer is more than a hair (1e-9 relative) from
//! the hit/miss boundary, and hit distances must be within
//! `1e-12 * (t + |o - c| + size)` of the exact root, on spheres of radius
//! 1e-6 to 1e6, triangles, concave polygons and axis-aligned cones.

use glam::DVec3;
use num_bigint::{BigInt, BigUint};
use num_rational::BigRational;
use num_traits::{Signed, ToPrimitive, Zero};
use octofarm_shared::geometry::{Cone, Polygon, Ray, Shape, Sphere, Triangle};

type Q = BigRational;

/// Deterministic splitmix64.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    fn vec(&mut self, s: f64) -> DVec3 {
        DVec3::new(self.range(-s, s), self.range(-s, s), self.range(-s, s))
    }
    fn log_uniform(&mut self, a: f64, b: f64) -> f64 {
        (a.ln() + (b.ln() - a.ln()) * self.unit()).exp()
    }
}

fn q(x: f64) -> Q {
    Q::from_float(x).expect("finite")
}
fn qv(v: DVec3) -> [Q; 3] {
    [q(v.x), q(v.y), q(v.z)]
}
fn dot(a: &[Q; 3], b: &[Q; 3]) -> Q {
    &a[0] * &b[0] + &a[1] * &b[1] + &a[2] * &b[2]
}
fn sub(a: &[Q; 3], b: &[Q; 3]) -> [Q; 3] {
    [&a[0] - &b[0], &a[1] - &b[1], &a[2] - &b[2]]
}
fn f(x: &Q) -> f64 {
    x.to_f64().unwrap()
}

/// sqrt of a non-negative rational, to within 2^-200 relative.
fn sqrt_q(x: &Q) -> Q {
    let (n, d) = (
        x.numer().to_biguint().unwrap(),
        x.denom().to_biguint().unwrap(),
    );
    let scale = BigUint::from(1u8) << 400usize;
    let root = (n * &d * scale).sqrt();
    Q::new(
        BigInt::from(root),
        BigInt::from(d) * (BigInt::from(1u8) << 200usize),
    )
}

/// Exact roots of a t^2 + 2 h t + c = 0 (a > 0), ascending, if real.
fn roots(a: &Q, h: &Q, c: &Q) -> Option<(Q, Q)> {
    let disc = h * h - a * c;
    if disc.is_negative() {
        return None;
    }
    let s = sqrt_q(&disc);
    Some(((-h - &s) / a, (-h + &s) / a))
}

struct Tally {
    checked: usize,
    near_boundary: usize,
    worst: f64,
}

impl Tally {
    fn new() -> Self {
        Tally {
            checked: 0,
            near_boundary: 0,
            worst: 0.0,
        }
    }
    /// Compare the f64 answer with the exact one; `margin` says how far the
    /// exact case is from the hit/miss boundary (relative), `size` the scale.
    fn check(&mut self, what: &str, got: Option<f64>, exact: Option<f64>, margin: f64, size: f64) {
        if margin < 1e-9 {
            self.near_boundary += 1;
            return;
        }
        self.checked += 1;
        match (got, exact) {
            (None, None) => {}
            (Some(t), Some(e)) => {
                let err = (t - e).abs() / (e.abs() + size);
                self.worst = self.worst.max(err);
                assert!(
                    err <= 1e-12,
                    "{what}: t = {t}, exact {e}, relative error {err:e}"
                );
            }
            _ => panic!("{what}: f64 says {got:?}, exact says {exact:?} (margin {margin:e})"),
        }
    }
}

#[test]
fn spheres_of_every_size_agree_with_exact_roots() {
    let mut rng = Rng(7);
    let mut tally = Tally::new();
    for k in 0..4000 {
        let r = rng.log_uniform(1e-6, 1e6);
        let c = rng.vec(r * 10.0) + rng.vec(1.0);
        // Origins near, inside and far; directions aimed at the sphere's neighbourhood.
        let o = c + rng.vec(r * [0.5, 3.0, 1e3][k % 3]);
        let aim = c + rng.vec(r * 1.5);
        if (aim - o).length() == 0.0 {
            continue;
        }
        let ray = Ray::new(o, aim - o);
        let s = Sphere::new(c, r).unwrap();
        let got = s.intersect(&ray, 0.0, f64::INFINITY);
        // Exact: |o + t d - c|^2 = r^2.
        let (oq, dq, cq) = (qv(o), qv(ray.dir), qv(c));
        let fq = sub(&oq, &cq);
        let (a, h, cc) = (dot(&dq, &dq), dot(&fq, &dq), dot(&fq, &fq) - q(r) * q(r));
        let exact = roots(&a, &h, &cc).and_then(|(t0, t1)| {
            [t0, t1]
                .into_iter()
                .find(|t| t.is_positive())
                .map(|t| f(&t))
        });
        // Margin: how far from tangent (discriminant against b^2 + |c|) and from t = 0.
        let disc = f(&(&h * &h - &a * &cc));
        let scale = f(&(&h * &h)).abs() + f(&cc).abs() + 1e-300;
        let margin = (disc.abs() / scale).min(exact.map_or(1.0, |t| t / (r + (o - c).length())));
        tally.check(
            &format!("sphere #{k} r={r:e}"),
            got,
            exact,
            margin,
            (o - c).length() + r,
        );
    }
    println!(
        "spheres: {} checked, {} within 1e-9 of tangency, worst relative error {:e}",
        tally.checked, tally.near_boundary, tally.worst
    );
    assert!(tally.checked > 3500);
}

#[test]
fn triangles_agree_with_exact_barycentrics() {
    let mut rng = Rng(11);
    let mut tally = Tally::new();
    for k in 0..4000 {
        let s = rng.log_uniform(1e-3, 1e4);
        let base = rng.vec(s * 5.0);
        let v = [base + rng.vec(s), base + rng.vec(s), base + rng.vec(s)];
        let Some(tri) = Triangle::new(v, None) else {
            continue;
        };
        let o = base + rng.vec(s * 20.0);
        let aim = base + rng.vec(s * 1.2);
        let ray = Ray::new(o, aim - o);
        let got = tri.intersect(&ray, 0.0, f64::INFINITY).map(|h| h.0);
        // Exact: o + t d = v0 + u e1 + w e2, by Cramer's rule.
        let [v0, v1, v2] = v.map(qv);
        let (e1, e2, dq, sq) = (sub(&v1, &v0), sub(&v2, &v0), qv(ray.dir), sub(&qv(o), &v0));
        let cross = |a: &[Q; 3], b: &[Q; 3]| -> [Q; 3] {
            [
                &a[1] * &b[2] - &a[2] * &b[1],
                &a[2] * &b[0] - &a[0] * &b[2],
                &a[0] * &b[1] - &a[1] * &b[0],
            ]
        };
        let p = cross(&dq, &e2);
        let det = dot(&e1, &p);
        if det.is_zero() {
            continue;
        }
        let u = dot(&sq, &p) / &det;
        let qq = cross(&sq, &e1);
        let w = dot(&dq, &qq) / &det;
        let t = dot(&e2, &qq) / &det;
        let (uf, wf, tf) = (f(&u), f(&w), f(&t));
        let inside = uf >= 0.0 && wf >= 0.0 && uf + wf <= 1.0 && tf > 0.0;
        let exact = inside.then_some(tf);
        let margin = uf
            .abs()
            .min(wf.abs())
            .min((1.0 - uf - wf).abs())
            .min(tf.abs() / s);
        tally.check(
            &format!("triangle #{k}"),
            got,
            exact,
            margin,
            s + (o - base).length(),
        );
    }
    println!(
        "triangles: {} checked, {} near an edge, worst relative error {:e}",
        tally.checked, tally.near_boundary, tally.worst
    );
    assert!(tally.checked > 3500);
}

/// Exact crossing-number test of `(x, y)` against polygon `p` (2D).
fn inside_exact(p: &[(Q, Q)], x: &Q, y: &Q) -> bool {
    let mut inside = false;
    for i in 0..p.len() {
        let (a, b) = (&p[i], &p[(i + 1) % p.len()]);
        if (&a.1 > y) != (&b.1 > y) {
            let xi = &a.0 + (y - &a.1) * (&b.0 - &a.0) / (&b.1 - &a.1);
            if x < &xi {
                inside = !inside;
            }
        }
    }
    inside
}

#[test]
fn concave_polygons_agree_with_exact_crossing_counts() {
    let mut rng = Rng(13);
    let mut tally = Tally::new();
    for k in 0..2000 {
        // A star-shaped (so generally concave) polygon in the plane z = z0.
        let n = 4 + (rng.next() % 12) as usize;
        let (cx, cy, z0) = (
            rng.range(-5.0, 5.0),
            rng.range(-5.0, 5.0),
            rng.range(-5.0, 5.0),
        );
        let pts: Vec<(f64, f64)> = (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * (i as f64 + 0.3 * rng.unit()) / n as f64;
                let rad = rng.range(0.3, 2.0);
                (cx + rad * a.cos(), cy + rad * a.sin())
            })
            .collect();
        let verts: Vec<DVec3> = pts.iter().map(|&(x, y)| DVec3::new(x, y, z0)).collect();
        let Some(Shape::Polygon(poly)) = Polygon::shape(verts, None) else {
            continue;
        };
        let o = DVec3::new(cx, cy, z0) + rng.vec(8.0);
        let aim = DVec3::new(cx + rng.range(-2.2, 2.2), cy + rng.range(-2.2, 2.2), z0);
        let ray = Ray::new(o, aim - o);
        let got = poly.intersect(&ray, 0.0, f64::INFINITY);
        // Exact plane hit and inside test.
        let (oq, dq) = (qv(o), qv(ray.dir));
        if dq[2].is_zero() {
            continue;
        }
        let t = (q(z0) - &oq[2]) / &dq[2];
        let (x, y) = (&oq[0] + &t * &dq[0], &oq[1] + &t * &dq[1]);
        let qp: Vec<(Q, Q)> = pts.iter().map(|&(a, b)| (q(a), q(b))).collect();
        let exact = (t.is_positive() && inside_exact(&qp, &x, &y)).then(|| f(&t));
        // Margin: distance from the hit point to the nearest edge.
        let (xf, yf) = (f(&x), f(&y));
        let mut margin = f64::INFINITY;
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            let (ex, ey) = (b.0 - a.0, b.1 - a.1);
            let s = (((xf - a.0) * ex + (yf - a.1) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
            margin = margin.min(((xf - a.0 - s * ex).powi(2) + (yf - a.1 - s * ey).powi(2)).sqrt());
        }
        tally.check(
            &format!("polygon #{k} ({n} vertices)"),
            got,
            exact,
            margin / 10.0,
            10.0,
        );
    }
    println!(
        "polygons: {} checked, {} near an edge, worst relative error {:e}",
        tally.checked, tally.near_boundary, tally.worst
    );
    assert!(tally.checked > 1500);
}

#[test]
fn axis_aligned_cones_agree_with_exact_roots() {
    let mut rng = Rng(17);
    let mut tally = Tally::new();
    for k in 0..3000 {
        let s = rng.log_uniform(1e-3, 1e3);
        let base = rng.vec(s * 3.0);
        let h = rng.range(0.2, 3.0) * s;
        let (rb, ra) = (
            rng.range(0.1, 1.0) * s,
            if k % 2 == 0 {
                rng.range(0.0, 1.0) * s
            } else {
                0.0
            },
        );
        let ra = if k % 5 == 0 { rb } else { ra };
        let Some(cone) = Cone::new(base, rb, base + DVec3::Z * h, ra) else {
            continue;
        };
        let o = base + rng.vec(s * 6.0);
        let aim = base
            + DVec3::new(
                rng.range(-1.2, 1.2) * s,
                rng.range(-1.2, 1.2) * s,
                rng.range(-0.2, 1.2) * h,
            );
        let ray = Ray::new(o, aim - o);
        let got = cone.intersect(&ray, 0.0, f64::INFINITY);
        // Exact: (x - bx)^2 + (y - by)^2 = (rb + k (z - bz))^2, 0 <= z - bz <= h.
        let (oq, dq, bq) = (qv(o), qv(ray.dir), qv(base));
        let kq = (q(ra) - q(rb)) / q(h);
        let (px, py, pz) = (&oq[0] - &bq[0], &oq[1] - &bq[1], &oq[2] - &bq[2]);
        let r0 = q(rb) + &kq * &pz;
        let a = &dq[0] * &dq[0] + &dq[1] * &dq[1] - &kq * &kq * &dq[2] * &dq[2];
        let hh = &px * &dq[0] + &py * &dq[1] - &kq * &dq[2] * &r0;
        let c = &px * &px + &py * &py - &r0 * &r0;
        if !a.is_positive() {
            continue; // steep rays against wide cones: both nappes; covered by the unit tests
        }
        let mut margin = 1.0f64;
        let exact = roots(&a, &hh, &c).and_then(|(t0, t1)| {
            [t0, t1].into_iter().find_map(|t| {
                let z = f(&(&pz + &t * &dq[2]));
                let rad = f(&(&r0 + &kq * &t * &dq[2]));
                margin = margin
                    .min((z / h).abs())
                    .min(((h - z) / h).abs())
                    .min((f(&t) / s).abs());
                (t.is_positive() && (0.0..=h).contains(&z) && rad >= 0.0).then(|| f(&t))
            })
        });
        let disc = f(&(&hh * &hh - &a * &c));
        let scale = f(&(&hh * &hh)).abs() + f(&(&a * &c)).abs() + 1e-300;
        margin = margin.min(disc.abs() / scale);
        tally.check(
            &format!("cone #{k}"),
            got,
            exact,
            margin,
            s + (o - base).length(),
        );
    }
    println!(
        "cones: {} checked, {} near a boundary, worst relative error {:e}",
        tally.checked, tally.near_boundary, tally.worst
    );
    assert!(tally.checked > 1500);
}
