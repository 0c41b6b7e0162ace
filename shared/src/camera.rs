//! The pinhole camera: primary rays through pixels, in the one convention
//! shared with Embree's harness (forward = normalize(at - from), right =
//! normalize(forward x up), up' = right x forward, `angle` = full horizontal
//! field of view, row 0 at the top). Must not trace rays.

use crate::geometry::Ray;
use crate::scene::View;
use glam::DVec3;

/// Primary-ray generator for an image of `width x height` pixels.
#[derive(Debug, Clone)]
pub struct Camera {
    eye: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    tan_half: f64,
    width: u32,
    height: u32,
    /// Distance along each primary ray before which nothing is seen.
    pub hither: f64,
}

impl Camera {
    /// The camera of `view`, rendering `width x height` pixels.
    pub fn new(view: &View, width: u32, height: u32) -> Self {
        let forward = (view.at - view.from).normalize();
        let right = forward.cross(view.up).normalize();
        let up = right.cross(forward);
        Camera {
            eye: view.from,
            forward,
            right,
            up,
            tan_half: (view.angle_deg.to_radians() * 0.5).tan(),
            width,
            height,
            hither: view.hither,
        }
    }

    /// The eye point.
    pub fn eye(&self) -> DVec3 {
        self.eye
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The ray through image point `(x, y)` in pixel units (`(0, 0)` is the
    /// top-left corner of the image, `(i + 0.5, j + 0.5)` a pixel centre).
    #[inline]
    pub fn ray_through(&self, x: f64, y: f64) -> Ray {
        let (w, h) = (self.width as f64, self.height as f64);
        let sx = (2.0 * x / w - 1.0) * self.tan_half;
        let sy = (1.0 - 2.0 * y / h) * self.tan_half * h / w;
        Ray::new(self.eye, self.forward + self.right * sx + self.up * sy)
    }

    /// Where `p` is seen in the image, in the pixel units of
    /// [`Camera::ray_through`] (its inverse, up to rounding): `None` unless
    /// `p` is in front of the eye (a positive distance along `forward`).
    #[inline]
    pub fn project(&self, p: DVec3) -> Option<(f64, f64)> {
        let v = p - self.eye;
        let z = v.dot(self.forward);
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        let (w, h) = (self.width as f64, self.height as f64);
        let (sx, sy) = (v.dot(self.right) / z, v.dot(self.up) / z);
        let x = (sx / self.tan_half + 1.0) * w / 2.0;
        let y = (1.0 - sy / (self.tan_half * h / w)) * h / 2.0;
        Some((x, y))
    }

    /// True when `p` is behind the eye (a negative distance along
    /// `forward`, by more than a billionth of its distance: far more than
    /// rounding): no pixel's ray reaches it, as every one goes forward.
    #[inline]
    pub fn behind(&self, p: DVec3) -> bool {
        let v = p - self.eye;
        v.dot(self.forward) < -crate::geometry::float::BOUND_SLACK * v.length()
    }

    /// The ray through the centre of pixel `(i, j)`.
    #[inline]
    pub fn pixel_ray(&self, i: u32, j: u32) -> Ray {
        self.ray_through(i as f64 + 0.5, j as f64 + 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_ray_looks_at_target_and_right_is_forward_cross_up() {
        let view = View {
            from: DVec3::new(0.0, 0.0, 5.0),
            at: DVec3::ZERO,
            up: DVec3::Y,
            angle_deg: 90.0,
            hither: 0.0,
            resolution: (2, 2),
        };
        let cam = Camera::new(&view, 2, 2);
        // Pixel (1, 0) is top right: +x (forward -z cross up +y = +x) and +y.
        let r = cam.pixel_ray(1, 0);
        let expect = DVec3::new(0.5, 0.5, -1.0).normalize();
        assert!((r.dir - expect).length() < 1e-15, "{:?}", r.dir);
        let c = cam.ray_through(1.0, 1.0);
        assert!((c.dir - -DVec3::Z).length() < 1e-15);
    }

    #[test]
    fn project_inverts_ray_through_and_refuses_points_behind() {
        let view = View {
            from: DVec3::new(1.0, 2.0, 5.0),
            at: DVec3::new(0.3, -0.2, 0.0),
            up: DVec3::Z,
            angle_deg: 40.0,
            hither: 0.0,
            resolution: (64, 48),
        };
        let cam = Camera::new(&view, 64, 48);
        for (x, y) in [(0.0, 0.0), (10.5, 3.25), (63.9, 47.9), (-20.0, 70.0)] {
            let r = cam.ray_through(x, y);
            let (px, py) = cam.project(r.at(7.5)).unwrap();
            assert!(
                (px - x).abs() < 1e-9 && (py - y).abs() < 1e-9,
                "{x} {y}: {px} {py}"
            );
            assert_eq!(cam.project(r.at(-1.0)), None);
        }
        assert_eq!(cam.project(view.from), None);
    }
}
