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
}
