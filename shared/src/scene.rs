//! The scene model: view, lights, materials and objects, as the NFF file
//! describes them once parsed. Owns only data and its invariants; must not
//! parse text (see `nff`) or know how rays are traced (see `shade`, `accel`).

use crate::geometry::{Aabb, Shape};
use glam::DVec3;

/// The NFF `v` entity: a pinhole camera.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Eye position.
    pub from: DVec3,
    /// Point that lands in the image centre.
    pub at: DVec3,
    /// Up direction (need not be orthogonal to the view direction).
    pub up: DVec3,
    /// Full horizontal field of view, degrees.
    pub angle_deg: f64,
    /// Near distance along each primary ray (t_min of eye rays).
    pub hither: f64,
    /// Image size in pixels (width, height), as the file asks.
    pub resolution: (u32, u32),
}

/// The NFF `l` entity: a point light.
#[derive(Debug, Clone, PartialEq)]
pub struct Light {
    /// Position.
    pub position: DVec3,
    /// Colour as given in the file; `None` when the file gives none
    /// (the renderer then uses 1/sqrt(#lights) per channel).
    pub color: Option<DVec3>,
}

/// The NFF `f` entity: a surface material.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Surface colour, 0..1 per channel.
    pub color: DVec3,
    /// Diffuse weight (also used as the ambient weight: NFF has no Ka).
    pub kd: f64,
    /// Specular weight: the mirror ray's weight and the Phong highlight's.
    pub ks: f64,
    /// Phong exponent; SPD writes 100000 for "no highlight".
    pub shine: f64,
    /// Transmittance: the refracted ray's weight.
    pub t: f64,
    /// Index of refraction; meaningful only where `t > 0`.
    pub ior: f64,
}

impl Default for Material {
    /// White, fully diffuse: used for objects that come before any `f`.
    fn default() -> Self {
        Material {
            color: DVec3::ONE,
            kd: 1.0,
            ks: 0.0,
            shine: 1.0,
            t: 0.0,
            ior: 1.0,
        }
    }
}

/// One renderable object: a shape and the index of its material.
#[derive(Debug, Clone)]
pub struct Object {
    /// The geometry.
    pub shape: Shape,
    /// Index into [`Scene::materials`].
    pub material: u32,
}

/// A whole parsed scene.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The file name it came from (for messages).
    pub name: String,
    /// The camera.
    pub view: View,
    /// Colour of rays that hit nothing.
    pub background: DVec3,
    /// Point lights.
    pub lights: Vec<Light>,
    /// Materials, in file order.
    pub materials: Vec<Material>,
    /// Objects, in file order.
    pub objects: Vec<Object>,
    /// Warnings from loading (degenerate geometry skipped and the like), one line each.
    pub warnings: Vec<String>,
}

impl Scene {
    /// Bounding box of every object (empty box for an empty scene).
    pub fn bounds(&self) -> Aabb {
        self.objects
            .iter()
            .fold(Aabb::EMPTY, |b, o| b.union(&o.shape.bounds()))
    }

    /// Move everything (view, lights, objects) by `by`; the image does not change.
    pub fn translate(&mut self, by: DVec3) {
        if by == DVec3::ZERO {
            return;
        }
        self.view.from += by;
        self.view.at += by;
        for l in &mut self.lights {
            l.position += by;
        }
        for o in &mut self.objects {
            o.shape = o.shape.translated(by);
        }
    }

    /// The material of object `i`.
    pub fn material_of(&self, i: u32) -> &Material {
        &self.materials[self.objects[i as usize].material as usize]
    }

    /// True when some material transmits (T > 0): shadow rays then look
    /// for every surface they cross, not for any one.
    pub fn transmits(&self) -> bool {
        self.materials.iter().any(|m| m.t > 0.0)
    }
}
