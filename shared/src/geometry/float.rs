//! Floating-point tolerances shared across the renderer, and the helpers
//! that apply them (after pbrt's `util/float.h`). Each constant says why it
//! has its size; code elsewhere names these instead of writing literals.
//! Owns the tolerances that are not one module's own; must not hold
//! geometry (shape-specific margins stay with their shape).

/// Relative slack of a distance bound computed in f64: a handful of
/// roundings put the computed value ~1e-16 relative off the exact one, and
/// a billionth clears that by seven orders of magnitude while staying far
/// below anything a render can tell apart.
pub const BOUND_SLACK: f64 = 1e-9;

/// Relative size of a determinant below which three planes are taken as
/// (nearly) parallel and their meeting point as undefined: a smaller
/// determinant leaves the solved point with a relative error the scene's
/// coordinates can no longer carry.
pub const PARALLEL_DET: f64 = 1e-9;

/// `d` lowered by [`BOUND_SLACK`]: a lower bound on a distance (how near an
/// object's box can come) that rounding cannot lift past the true distance.
#[inline]
pub fn below(d: f64) -> f64 {
    d * (1.0 - BOUND_SLACK)
}

/// `d` raised by [`BOUND_SLACK`]: an upper bound on a distance that
/// rounding cannot drop below the true distance.
#[inline]
pub fn above(d: f64) -> f64 {
    d * (1.0 + BOUND_SLACK)
}

/// The next representable value above `t` (so `t' < next_up(t)` accepts `t' == t`).
#[inline]
pub fn next_up(t: f64) -> f64 {
    if t.is_nan() || t == f64::INFINITY {
        t
    } else if t == 0.0 {
        f64::from_bits(1)
    } else if t > 0.0 {
        f64::from_bits(t.to_bits() + 1)
    } else {
        f64::from_bits(t.to_bits() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_up_is_the_next_float() {
        assert!(next_up(1.0) > 1.0);
        assert_eq!(next_up(1.0), 1.0 + f64::EPSILON);
        assert!(next_up(0.0) > 0.0);
        assert!(next_up(-1.0) > -1.0);
        assert_eq!(next_up(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn bounds_bracket_the_value_by_more_than_rounding() {
        // Proves: below/above move a distance by far more than an ulp, in
        // the right direction, and leave zero at zero.
        for d in [1e-300, 1e-9, 1.0, 3.7e5, 1e300] {
            assert!(below(d) < d && d - below(d) > 1e6 * f64::EPSILON * d);
            assert!(above(d) > d && above(d) - d > 1e6 * f64::EPSILON * d);
        }
        assert_eq!(below(0.0), 0.0);
    }
}
