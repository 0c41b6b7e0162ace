//! Geometry: rays, boxes and the closed set of shapes (sphere, polygon,
//! triangle, cone). Owns ray/shape intersection and surface normals; must not
//! shade, know materials, or choose which objects a ray is tested against.
//! [`float`] holds the tolerances the renderer shares and `next_up`.

mod aabb;
mod cone;
pub mod float;
mod polygon;
mod ray;
mod shape;
mod sphere;
mod triangle;

pub use aabb::{Aabb, nonempty, slab_narrow};
pub use cone::Cone;
pub use polygon::{Polygon, Window, intersect_polygon, intersect_quad, window};
pub use ray::{Ray, offset_origin};
pub use shape::{Shape, ShapeKind, SurfaceHit};
pub use sphere::{Sphere, intersect_sphere};
pub use triangle::{Shear, Triangle, intersect_sheared};
