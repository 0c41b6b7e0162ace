//! Error metrics between two float images and the Pareto front of
//! (time, error) points. Owns only arithmetic; must not render or format.

/// Error of an image against a reference, on linear colour clamped to `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorStats {
    /// Root mean square difference over every channel of every pixel.
    pub rmse: f64,
    /// Largest absolute difference of any channel of any pixel.
    pub max: f64,
}

impl ErrorStats {
    /// The error of `image` against `reference` (same size).
    pub fn between(image: &[[f32; 3]], reference: &[[f32; 3]]) -> ErrorStats {
        assert_eq!(image.len(), reference.len(), "images of different sizes");
        let (mut sum, mut max) = (0.0f64, 0.0f64);
        for (a, b) in image.iter().zip(reference) {
            for ch in 0..3 {
                let d = f64::from(a[ch].clamp(0.0, 1.0)) - f64::from(b[ch].clamp(0.0, 1.0));
                sum += d * d;
                max = max.max(d.abs());
            }
        }
        let n = (image.len() * 3).max(1) as f64;
        ErrorStats {
            rmse: (sum / n).sqrt(),
            max,
        }
    }

    /// Peak signal-to-noise ratio in dB for a peak of 1 (infinite when identical).
    pub fn psnr(&self) -> f64 {
        20.0 * (1.0 / self.rmse).log10()
    }
}

/// For each `(time, error)` point, whether it is on the Pareto front: no
/// other point is at least as fast and at least as accurate, and better in one.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<bool> {
    points
        .iter()
        .map(|&(t, e)| {
            !points
                .iter()
                .any(|&(t2, e2)| t2 <= t && e2 <= e && (t2 < t || e2 < e))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmse_psnr_and_max_of_a_known_difference() {
        let a = vec![[0.5f32, 0.5, 0.5]; 4];
        let mut b = a.clone();
        b[0] = [0.6, 0.5, 2.0]; // 2.0 clamps to 1.0
        let e = ErrorStats::between(&b, &a);
        let expect = ((0.1f64.powi(2) + 0.25) / 12.0).sqrt();
        assert!((e.rmse - expect).abs() < 1e-6, "{e:?}");
        assert!((e.max - 0.5).abs() < 1e-6);
        assert!(ErrorStats::between(&a, &a).psnr().is_infinite());
    }

    #[test]
    fn pareto_keeps_only_undominated_points() {
        let pts = [(1.0, 0.5), (2.0, 0.1), (3.0, 0.2), (0.5, 1.0), (2.0, 0.1)];
        assert_eq!(pareto_front(&pts), vec![true, true, false, true, true]);
    }
}
