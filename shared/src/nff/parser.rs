//! The NFF grammar: entities `v b l f s c p pp` read from the token stream,
//! checked, and turned into a [`Scene`]. Owns syntax errors (with file, line,
//! column and what was expected) and degenerate-geometry warnings; must not
//! render or decide render settings.

use super::lexer::{Lexer, Token};
use super::limits;
use crate::error::{Error, Location, Result};
use crate::geometry::{Cone, Polygon, Shape, Sphere};
use crate::scene::{Light, Material, Object, Scene, View};
use glam::DVec3;

/// Parse NFF text. `file` names the source in error messages.
pub fn parse_str(text: &str, file: &str) -> Result<Scene> {
    Parser {
        lexer: Lexer::new(text),
        file,
        degenerate: Degenerate::default(),
    }
    .scene()
}

/// Degenerate objects skipped, reported as one warning line per kind.
#[derive(Default)]
struct Degenerate {
    polygons: (usize, Option<Location>),
    spheres: (usize, Option<Location>),
    cones: (usize, Option<Location>),
}

struct Parser<'a> {
    lexer: Lexer<'a>,
    file: &'a str,
    degenerate: Degenerate,
}

impl<'a> Parser<'a> {
    fn at(&self, t: &Token) -> Location {
        Location {
            file: self.file.to_string(),
            line: t.line,
            column: t.column,
        }
    }

    fn error<T>(&self, t: &Token, message: impl Into<String>) -> Result<T> {
        Err(Error::Parse {
            at: self.at(t),
            message: message.into(),
        })
    }

    fn eof<T>(&self, expected: &str, entity: &Token) -> Result<T> {
        let (line, column) = self.lexer.end_position();
        Err(Error::Parse {
            at: Location {
                file: self.file.to_string(),
                line,
                column,
            },
            message: format!(
                "unexpected end of file: expected {expected} for `{}` started at line {}, column {}",
                entity.text, entity.line, entity.column
            ),
        })
    }

    fn token(&mut self, expected: &str, entity: &Token) -> Result<Token<'a>> {
        match self.lexer.next() {
            Some(t) => Ok(t),
            None => self.eof(expected, entity),
        }
    }

    fn number(&mut self, what: &str, entity: &Token) -> Result<f64> {
        let t = self.token(what, entity)?;
        match t.text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => self.error(
                &t,
                format!("expected a finite number for {what}, found `{}`", t.text),
            ),
            Err(_) => self.error(
                &t,
                format!("expected a number for {what}, found `{}`", t.text),
            ),
        }
    }

    fn vec3(&mut self, what: &str, entity: &Token) -> Result<DVec3> {
        let x = self.number(&format!("{what} x"), entity)?;
        let y = self.number(&format!("{what} y"), entity)?;
        let z = self.number(&format!("{what} z"), entity)?;
        Ok(DVec3::new(x, y, z))
    }

    fn count(&mut self, what: &str, entity: &Token, max: usize) -> Result<(usize, Token<'a>)> {
        let t = self.token(what, entity)?;
        match t.text.parse::<u64>() {
            Ok(n) if n as usize > max => {
                self.error(&t, format!("{what} is {n}, over the limit of {max}"))
            }
            Ok(n) => Ok((n as usize, t)),
            Err(_) => self.error(
                &t,
                format!("expected a whole number for {what}, found `{}`", t.text),
            ),
        }
    }

    fn next_is_number(&mut self) -> bool {
        self.lexer
            .peek()
            .is_some_and(|t| t.text.parse::<f64>().is_ok())
    }

    fn scene(mut self) -> Result<Scene> {
        let mut view: Option<View> = None;
        let mut background = DVec3::ZERO;
        let mut lights = Vec::new();
        let mut materials: Vec<Material> = Vec::new();
        let mut objects: Vec<Object> = Vec::new();
        let mut warnings = Vec::new();
        let mut first_default_material: Option<Location> = None;

        while let Some(t) = self.lexer.next() {
            let needs_object_slot = matches!(t.text, "s" | "c" | "p" | "pp");
            if needs_object_slot && objects.len() >= limits::MAX_OBJECTS {
                return self.error(&t, format!("more than {} objects", limits::MAX_OBJECTS));
            }
            if needs_object_slot && materials.is_empty() {
                materials.push(Material::default());
                first_default_material = Some(self.at(&t));
            }
            let material = materials.len().saturating_sub(1) as u32;
            match t.text {
                "v" => {
                    if view.is_some() {
                        return self.error(&t, "a second `v` view: a scene has exactly one");
                    }
                    view = Some(self.view(&t)?);
                }
                "b" => background = self.vec3("background colour", &t)?,
                "l" => {
                    if lights.len() >= limits::MAX_LIGHTS {
                        return self.error(&t, format!("more than {} lights", limits::MAX_LIGHTS));
                    }
                    let position = self.vec3("light position", &t)?;
                    let color = if self.next_is_number() {
                        Some(self.vec3("light colour", &t)?)
                    } else {
                        None
                    };
                    lights.push(Light { position, color });
                }
                "f" => materials.push(self.material(&t)?),
                "s" => {
                    let center = self.vec3("sphere centre", &t)?;
                    let radius = self.number("sphere radius", &t)?;
                    match Sphere::new(center, radius.abs()) {
                        Some(s) => objects.push(Object {
                            shape: Shape::Sphere(s),
                            material,
                        }),
                        None => {
                            let at = self.at(&t);
                            note(&mut self.degenerate.spheres, at)
                        }
                    }
                }
                "c" => {
                    let base = self.vec3("cone base centre", &t)?;
                    let base_r = self.number("cone base radius", &t)?;
                    let apex = self.vec3("cone apex centre", &t)?;
                    let apex_r = self.number("cone apex radius", &t)?;
                    match Cone::new(base, base_r.abs(), apex, apex_r.abs()) {
                        Some(c) => objects.push(Object {
                            shape: Shape::Cone(c),
                            material,
                        }),
                        None => {
                            let at = self.at(&t);
                            note(&mut self.degenerate.cones, at)
                        }
                    }
                }
                "p" | "pp" => {
                    let patch = t.text == "pp";
                    let (n, nt) = self.count("vertex count", &t, limits::MAX_POLYGON_VERTICES)?;
                    if n < 3 {
                        return self.error(
                            &nt,
                            format!("a polygon needs at least 3 vertices, found {n}"),
                        );
                    }
                    let mut vertices = Vec::new();
                    let mut normals = Vec::new();
                    for k in 0..n {
                        vertices.push(self.vec3(&format!("vertex {}", k + 1), &t)?);
                        if patch {
                            normals.push(self.vec3(&format!("vertex {} normal", k + 1), &t)?);
                        }
                    }
                    let normals = patch.then_some(normals);
                    match Polygon::shape(vertices, normals) {
                        Some(shape) => objects.push(Object { shape, material }),
                        None => {
                            let at = self.at(&t);
                            note(&mut self.degenerate.polygons, at)
                        }
                    }
                }
                other => {
                    let msg = if other.parse::<f64>().is_ok() {
                        format!(
                            "unexpected number `{other}`: expected an entity keyword (v b l f s c p pp)"
                        )
                    } else {
                        format!(
                            "unknown keyword `{other}`: expected one of v b l f s c p pp or a # comment"
                        )
                    };
                    return self.error(&t, msg);
                }
            }
        }

        let Some(view) = view else {
            return Err(Error::Scene {
                file: self.file.to_string(),
                message: "no `v` view entity: a scene needs a camera".into(),
            });
        };
        if let Some(at) = first_default_material {
            warnings.push(format!(
                "{at}: object before any `f` material: using white diffuse"
            ));
        }
        for (kind, (n, at)) in [
            (
                "polygons (zero area or collinear)",
                &self.degenerate.polygons,
            ),
            ("spheres (zero radius)", &self.degenerate.spheres),
            ("cones (zero length or zero radii)", &self.degenerate.cones),
        ] {
            if let Some(at) = at {
                warnings.push(format!(
                    "{at}: skipped {n} degenerate {kind}, the first here"
                ));
            }
        }
        Ok(Scene {
            name: self.file.to_string(),
            view,
            background,
            lights,
            materials,
            objects,
            warnings,
        })
    }

    fn view(&mut self, v: &Token) -> Result<View> {
        let mut from = None;
        let mut at = None;
        let mut up = None;
        let mut angle = None;
        let mut hither = None;
        let mut resolution = None;
        while let Some(t) = self.lexer.peek() {
            match t.text {
                "from" | "at" | "up" | "angle" | "hither" | "resolution" => {
                    self.lexer.next();
                }
                _ => break,
            }
            match t.text {
                "from" => from = Some(self.vec3("`from`", v)?),
                "at" => at = Some(self.vec3("`at`", v)?),
                "up" => up = Some(self.vec3("`up`", v)?),
                "angle" => {
                    let a = self.number("`angle` (degrees)", v)?;
                    if !(a > 0.0 && a < 180.0) {
                        return self.error(
                            &t,
                            format!("`angle` must be between 0 and 180 degrees, found {a}"),
                        );
                    }
                    angle = Some(a);
                }
                "hither" => hither = Some(self.number("`hither`", v)?.max(0.0)),
                _ => {
                    let (w, wt) = self.count("resolution width", v, u32::MAX as usize)?;
                    let (h, ht) = self.count("resolution height", v, u32::MAX as usize)?;
                    for (n, tok) in [(w, wt), (h, ht)] {
                        if n == 0 {
                            return self
                                .error(&tok, "resolution must be at least 1 pixel per side");
                        }
                        if n > limits::MAX_RESOLUTION as usize {
                            return self.error(
                                &tok,
                                format!(
                                    "resolution {n} is over the limit of {} pixels per side",
                                    limits::MAX_RESOLUTION
                                ),
                            );
                        }
                    }
                    resolution = Some((w as u32, h as u32));
                }
            }
        }
        let missing = |name: &str| -> Error {
            Error::Parse {
                at: Location {
                    file: self.file.to_string(),
                    line: v.line,
                    column: v.column,
                },
                message: format!("`v` view is missing `{name}`"),
            }
        };
        let from = from.ok_or_else(|| missing("from"))?;
        let at = at.ok_or_else(|| missing("at"))?;
        let up = up.ok_or_else(|| missing("up"))?;
        let angle_deg = angle.ok_or_else(|| missing("angle"))?;
        let resolution = resolution.ok_or_else(|| missing("resolution"))?;
        let forward = at - from;
        if forward.length_squared() == 0.0 {
            return self.error(v, "`v` view has `from` equal to `at`: no viewing direction");
        }
        if forward.cross(up).length_squared()
            <= 1e-24 * forward.length_squared() * up.length_squared()
        {
            return self.error(
                v,
                "`v` view has `up` parallel to the viewing direction (or zero)",
            );
        }
        Ok(View {
            from,
            at,
            up,
            angle_deg,
            hither: hither.unwrap_or(0.0),
            resolution,
        })
    }

    fn material(&mut self, f: &Token) -> Result<Material> {
        let color = self.vec3("material colour", f)?;
        let kd = self.number("Kd", f)?;
        let ks = self.number("Ks", f)?;
        let shine = self.number("Shine", f)?;
        let t = self.number("T (transmittance)", f)?;
        let ior = self.number("index of refraction", f)?;
        if t > 0.0 && ior <= 0.0 {
            return self.error(f, format!("a transmitting material (T = {t}) needs an index of refraction > 0, found {ior}"));
        }
        Ok(Material {
            color,
            kd,
            ks,
            shine: shine.max(0.0),
            t,
            ior,
        })
    }
}

fn note(slot: &mut (usize, Option<Location>), at: Location) {
    slot.0 += 1;
    slot.1.get_or_insert(at);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A complete view, 4 lines; entities under test follow it from line 5 on.
    const VIEW: &str = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0 angle 45 resolution 8 6\n";

    fn parse(text: &str) -> Scene {
        parse_str(text, "t.nff").unwrap_or_else(|e| panic!("{e}"))
    }

    /// The error's line, column and message; panics unless it is a parse error.
    fn parse_err(text: &str) -> (u32, u32, String) {
        match parse_str(text, "t.nff") {
            Err(Error::Parse { at, message }) => {
                assert_eq!(at.file, "t.nff");
                (at.line, at.column, message)
            }
            Err(e) => panic!("not a parse error: {e}"),
            Ok(_) => panic!("parsed: {text:?}"),
        }
    }

    fn with_view(entities: &str) -> String {
        format!("{VIEW}{entities}")
    }

    #[test]
    fn view_reads_every_field_in_any_order_and_defaults_hither_to_zero() {
        let s = parse("v resolution 640 480 angle 30 up 0 0 1 at 1 2 3 from 4 5 6\n");
        let v = &s.view;
        assert_eq!(v.from, DVec3::new(4.0, 5.0, 6.0));
        assert_eq!(v.at, DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(v.up, DVec3::Z);
        assert_eq!(v.angle_deg, 30.0);
        assert_eq!(v.hither, 0.0);
        assert_eq!(v.resolution, (640, 480));
        assert!(s.objects.is_empty() && s.lights.is_empty() && s.warnings.is_empty());
        assert_eq!(s.background, DVec3::ZERO);
        let s = parse(&VIEW.replace("angle 45", "angle 45 hither 0.25"));
        assert_eq!(s.view.hither, 0.25);
        // A negative hither is clamped to 0 (eye rays start at the eye).
        let s = parse(&VIEW.replace("angle 45", "hither -3 angle 45"));
        assert_eq!(s.view.hither, 0.0);
    }

    #[test]
    fn background_and_lights_with_and_without_colour() {
        let s = parse(&with_view(
            "b 0.1 0.2 0.3\nl 1 2 3\nl -1 -2 -3 0.5 0.25 1\nl 0 0 9\n",
        ));
        assert_eq!(s.background, DVec3::new(0.1, 0.2, 0.3));
        assert_eq!(s.lights.len(), 3);
        assert_eq!(s.lights[0].position, DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(s.lights[0].color, None);
        assert_eq!(s.lights[1].position, DVec3::new(-1.0, -2.0, -3.0));
        assert_eq!(s.lights[1].color, Some(DVec3::new(0.5, 0.25, 1.0)));
        assert_eq!(s.lights[2].color, None);
    }

    #[test]
    fn materials_apply_to_the_objects_after_them() {
        let s = parse(&with_view(
            "f 1 0 0 0.7 0.3 20 0 1\ns 0 0 0 1\nf 0 0 1 0.1 0.2 -5 0.5 1.5\ns 3 0 0 1\ns 6 0 0 1\n",
        ));
        assert_eq!(s.materials.len(), 2);
        let red = &s.materials[0];
        assert_eq!(red.color, DVec3::X);
        assert_eq!(
            (red.kd, red.ks, red.shine, red.t, red.ior),
            (0.7, 0.3, 20.0, 0.0, 1.0)
        );
        let glass = &s.materials[1];
        // A negative Shine is clamped to 0.
        assert_eq!(
            (glass.kd, glass.ks, glass.shine, glass.t, glass.ior),
            (0.1, 0.2, 0.0, 0.5, 1.5)
        );
        let used: Vec<u32> = s.objects.iter().map(|o| o.material).collect();
        assert_eq!(used, [0, 1, 1]);
        assert!(s.warnings.is_empty());
    }

    #[test]
    fn objects_before_any_material_get_white_diffuse_and_one_warning() {
        let s = parse(&with_view(
            "s 0 0 0 1\ns 2 0 0 1\nf 1 0 0 1 0 1 0 1\ns 4 0 0 1\n",
        ));
        assert_eq!(s.materials.len(), 2);
        assert_eq!(s.materials[0], Material::default());
        let used: Vec<u32> = s.objects.iter().map(|o| o.material).collect();
        assert_eq!(used, [0, 0, 1]);
        assert_eq!(
            s.warnings,
            ["t.nff:5:1: object before any `f` material: using white diffuse"]
        );
    }

    #[test]
    fn spheres_and_cones_keep_their_numbers_and_take_absolute_radii() {
        let s = parse(&with_view(
            "s 1 2 3 -0.5\nc 0 0 0 1  0 2 0 -0.25\nc 0 0 0 1 0 0 3 1\n",
        ));
        assert_eq!(s.objects.len(), 3);
        let Shape::Sphere(sp) = &s.objects[0].shape else {
            panic!("not a sphere: {:?}", s.objects[0].shape)
        };
        assert_eq!((sp.center, sp.radius), (DVec3::new(1.0, 2.0, 3.0), 0.5));
        let Shape::Cone(c) = &s.objects[1].shape else {
            panic!("not a cone: {:?}", s.objects[1].shape)
        };
        assert_eq!((c.base, c.base_radius), (DVec3::ZERO, 1.0));
        assert_eq!((c.apex, c.apex_radius), (DVec3::new(0.0, 2.0, 0.0), 0.25));
        // Equal radii: a cylinder.
        let Shape::Cone(cyl) = &s.objects[2].shape else {
            panic!("not a cone: {:?}", s.objects[2].shape)
        };
        assert_eq!((cyl.base_radius, cyl.apex_radius), (1.0, 1.0));
    }

    #[test]
    fn polygons_of_three_vertices_are_triangles_and_patches_keep_unit_normals() {
        let s = parse(&with_view(
            "p 3  0 0 0  1 0 0  0 1 0\n\
             p 4  0 0 0  1 0 0  1 1 0  0 1 0\n\
             pp 3  0 0 0 0 0 2  1 0 0 0 0 1  0 1 0 0 3 0\n\
             pp 4  0 0 0 0 0 1  1 0 0 0 0 1  1 1 0 0 0 1  0 1 0 0 0 0\n",
        ));
        assert_eq!(s.objects.len(), 4);
        let Shape::Triangle(t) = &s.objects[0].shape else {
            panic!("p 3 is not a triangle: {:?}", s.objects[0].shape)
        };
        assert_eq!(t.vertices(), [DVec3::ZERO, DVec3::X, DVec3::Y]);
        assert_eq!(t.normal, DVec3::Z);
        assert_eq!(t.vertex_normals, None);
        let Shape::Polygon(q) = &s.objects[1].shape else {
            panic!("p 4 is not a polygon: {:?}", s.objects[1].shape)
        };
        assert_eq!(
            q.vertices,
            [DVec3::ZERO, DVec3::X, DVec3::ONE.with_z(0.0), DVec3::Y]
        );
        assert_eq!(q.vertex_normals, None);
        let Shape::Triangle(pt) = &s.objects[2].shape else {
            panic!("pp 3 is not a triangle: {:?}", s.objects[2].shape)
        };
        assert_eq!(pt.vertex_normals, Some([DVec3::Z, DVec3::Z, DVec3::Y]));
        let Shape::Polygon(pq) = &s.objects[3].shape else {
            panic!("pp 4 is not a polygon: {:?}", s.objects[3].shape)
        };
        // A zero normal falls back to the face normal.
        assert_eq!(pq.vertex_normals.as_deref(), Some(&[DVec3::Z; 4][..]));
    }

    #[test]
    fn comments_run_to_the_end_of_the_line_anywhere_in_an_entity() {
        let s = parse(&format!(
            "# a scene\n{VIEW}s 0 0 # the centre, then\n 0 1# the radius\n#l 9 9 9\nl 1 1 1\n"
        ));
        assert_eq!(s.objects.len(), 1);
        let Shape::Sphere(sp) = &s.objects[0].shape else {
            panic!("not a sphere")
        };
        assert_eq!((sp.center, sp.radius), (DVec3::ZERO, 1.0));
        assert_eq!(s.lights.len(), 1);
        assert_eq!(s.lights[0].position, DVec3::ONE);
    }

    #[test]
    fn degenerate_objects_are_skipped_with_one_warning_per_kind_at_the_first() {
        let s = parse(&with_view(
            "f 1 1 1 1 0 1 0 1\n\
             s 0 0 0 0\n\
             s 1 1 1 1\n\
             s 5 5 5 0\n\
             p 3  0 0 0  1 1 1  2 2 2\n\
             p 4  0 0 0  1 0 0  2 0 0  3 0 0\n\
             c 0 0 0 1  0 0 0 1\n\
             c 0 0 0 0  0 1 0 0\n",
        ));
        assert_eq!(s.objects.len(), 1);
        assert_eq!(
            s.warnings,
            [
                "t.nff:9:1: skipped 2 degenerate polygons (zero area or collinear), the first here",
                "t.nff:6:1: skipped 2 degenerate spheres (zero radius), the first here",
                "t.nff:11:1: skipped 2 degenerate cones (zero length or zero radii), the first here",
            ]
        );
    }

    #[test]
    fn a_missing_number_names_what_was_expected_where_the_next_token_is() {
        let (line, column, msg) = parse_err(&with_view("s 0 0\nl 1 2 3\n"));
        assert_eq!((line, column), (6, 1));
        assert_eq!(msg, "expected a number for sphere centre z, found `l`");
        let (line, column, msg) = parse_err(&with_view("f 1 1 1 1 0 1 zero 1\n"));
        assert_eq!((line, column), (5, 15));
        assert_eq!(msg, "expected a number for T (transmittance), found `zero`");
        let (line, column, msg) = parse_err("v from 0 0 5 at 0 0 x\n");
        assert_eq!((line, column), (1, 21));
        assert_eq!(msg, "expected a number for `at` z, found `x`");
    }

    #[test]
    fn end_of_file_inside_an_entity_names_the_entity_and_where_it_started() {
        let (line, column, msg) = parse_err(&with_view("l 0 0 0\n  c 0 0 0 1 0 1"));
        // Just past the last character: line 6, after `  c 0 0 0 1 0 1`.
        assert_eq!((line, column), (6, 16));
        assert_eq!(
            msg,
            "unexpected end of file: expected cone apex centre z for `c` started at line 6, column 3"
        );
        // A light's optional colour, once begun, must be whole.
        let (_, _, msg) = parse_err(&with_view("l 0 0 0 1 1"));
        assert!(
            msg.starts_with("unexpected end of file: expected light colour z for `l`"),
            "{msg}"
        );
        let (_, _, msg) = parse_err(&with_view("pp 3 0 0 0 0 0 1 1 0 0"));
        assert!(
            msg.starts_with("unexpected end of file: expected vertex 2 normal x"),
            "{msg}"
        );
    }

    #[test]
    fn non_finite_numbers_are_refused_at_their_token() {
        for (bad, what) in [
            ("inf", "sphere radius"),
            ("-inf", "sphere radius"),
            ("NaN", "sphere radius"),
            ("1e400", "sphere radius"),
        ] {
            let (line, column, msg) = parse_err(&with_view(&format!("s 0 0 0 {bad}\n")));
            assert_eq!((line, column), (5, 9), "{bad}");
            assert_eq!(
                msg,
                format!("expected a finite number for {what}, found `{bad}`")
            );
        }
        let (line, column, msg) = parse_err(&with_view("b 0 nan 0\n"));
        assert_eq!((line, column), (5, 5));
        assert_eq!(
            msg,
            "expected a finite number for background colour y, found `nan`"
        );
    }

    #[test]
    fn unknown_keywords_and_stray_numbers_are_refused() {
        let (line, column, msg) = parse_err(&with_view("s 0 0 0 1\n  sphere 0 0 0 1\n"));
        assert_eq!((line, column), (6, 3));
        assert_eq!(
            msg,
            "unknown keyword `sphere`: expected one of v b l f s c p pp or a # comment"
        );
        // One number too many after a sphere.
        let (line, column, msg) = parse_err(&with_view("s 0 0 0 1 2\n"));
        assert_eq!((line, column), (5, 11));
        assert_eq!(
            msg,
            "unexpected number `2`: expected an entity keyword (v b l f s c p pp)"
        );
        // Keywords are case-sensitive.
        let (_, _, msg) = parse_err(&with_view("S 0 0 0 1\n"));
        assert!(msg.starts_with("unknown keyword `S`"), "{msg}");
    }

    #[test]
    fn polygon_vertex_counts_must_be_whole_at_least_three_and_within_the_limit() {
        for (count, msg) in [
            ("2", "a polygon needs at least 3 vertices, found 2"),
            ("0", "a polygon needs at least 3 vertices, found 0"),
            ("-3", "expected a whole number for vertex count, found `-3`"),
            (
                "3.0",
                "expected a whole number for vertex count, found `3.0`",
            ),
            (
                "three",
                "expected a whole number for vertex count, found `three`",
            ),
        ] {
            let (line, column, got) = parse_err(&with_view(&format!("p {count} 0 0 0 1 0 0\n")));
            assert_eq!((line, column), (5, 3), "p {count}");
            assert_eq!(got, msg);
        }
        // Refused at the count, before any vertex is read or stored.
        let over = limits::MAX_POLYGON_VERTICES + 1;
        let (line, column, msg) = parse_err(&with_view(&format!("pp {over}\n")));
        assert_eq!((line, column), (5, 4));
        assert_eq!(
            msg,
            format!(
                "vertex count is {over}, over the limit of {}",
                limits::MAX_POLYGON_VERTICES
            )
        );
        // Fewer vertices than the count: the next entity is not a number.
        let (line, column, msg) = parse_err(&with_view("p 4 0 0 0 1 0 0 1 1 0\ns 0 0 0 1\n"));
        assert_eq!((line, column), (6, 1));
        assert_eq!(msg, "expected a number for vertex 4 x, found `s`");
    }

    #[test]
    fn a_transmitting_material_needs_a_positive_index_of_refraction() {
        let (line, column, msg) = parse_err(&with_view("f 1 1 1 0 0 1 0.5 0\n"));
        assert_eq!((line, column), (5, 1));
        assert_eq!(
            msg,
            "a transmitting material (T = 0.5) needs an index of refraction > 0, found 0"
        );
        // Opaque materials may carry any ior (SPD writes 0).
        let s = parse(&with_view("f 1 1 1 1 0 1 0 0\nf 1 1 1 1 0 1 0 -1\n"));
        assert_eq!(s.materials[0].ior, 0.0);
        assert_eq!(s.materials[1].ior, -1.0);
    }

    #[test]
    fn a_scene_has_exactly_one_complete_usable_view() {
        let e = parse_str("s 0 0 0 1\n", "t.nff").unwrap_err();
        assert!(
            matches!(&e, Error::Scene { file, message }
                if file == "t.nff" && message == "no `v` view entity: a scene needs a camera"),
            "{e}"
        );
        let (line, column, msg) = parse_err(&format!("{VIEW}l 1 1 1\n v\n"));
        assert_eq!((line, column), (6, 2));
        assert_eq!(msg, "a second `v` view: a scene has exactly one");
        for field in [
            "from 0 0 5",
            "at 0 0 0",
            "up 0 1 0",
            "angle 45",
            "resolution 8 6",
        ] {
            let name = field.split(' ').next().unwrap();
            let text = format!("s 0 0 0 1\n v\n{}\n", VIEW[2..].replace(field, ""));
            let (line, column, msg) = parse_err(&text);
            assert_eq!((line, column), (2, 2), "without {name}");
            assert_eq!(msg, format!("`v` view is missing `{name}`"));
        }
        let (line, column, msg) = parse_err(&VIEW.replace("at 0 0 0", "at 0 0 5"));
        assert_eq!((line, column), (1, 1));
        assert_eq!(
            msg,
            "`v` view has `from` equal to `at`: no viewing direction"
        );
        for up in ["up 0 0 1", "up 0 0 -2", "up 0 0 0"] {
            let (_, _, msg) = parse_err(&VIEW.replace("up 0 1 0", up));
            assert_eq!(
                msg, "`v` view has `up` parallel to the viewing direction (or zero)",
                "{up}"
            );
        }
    }

    #[test]
    fn view_angle_and_resolution_are_range_checked_at_their_keyword_or_number() {
        for angle in ["0", "180", "-10", "400"] {
            let (line, column, msg) =
                parse_err(&VIEW.replace("angle 45", &format!("angle {angle}")));
            assert_eq!((line, column), (4, 10), "angle {angle}");
            assert_eq!(
                msg,
                format!("`angle` must be between 0 and 180 degrees, found {angle}")
            );
        }
        let (line, column, msg) = parse_err(&VIEW.replace("resolution 8 6", "resolution 8 0"));
        assert_eq!((line, column), (4, 32));
        assert_eq!(msg, "resolution must be at least 1 pixel per side");
        let over = limits::MAX_RESOLUTION + 1;
        let (line, column, msg) =
            parse_err(&VIEW.replace("resolution 8 6", &format!("resolution {over} 6")));
        assert_eq!((line, column), (4, 30));
        assert_eq!(
            msg,
            format!(
                "resolution {over} is over the limit of {} pixels per side",
                limits::MAX_RESOLUTION
            )
        );
        let s = parse(&VIEW.replace(
            "resolution 8 6",
            &format!("resolution {} 1", limits::MAX_RESOLUTION),
        ));
        assert_eq!(s.view.resolution, (limits::MAX_RESOLUTION, 1));
        let (_, _, msg) = parse_err(&VIEW.replace("resolution 8 6", "resolution 8 -6"));
        assert_eq!(
            msg,
            "expected a whole number for resolution height, found `-6`"
        );
    }

    #[test]
    fn lights_are_limited_in_number() {
        let at_limit = "l 0 0 0\n".repeat(limits::MAX_LIGHTS);
        let s = parse(&with_view(&at_limit));
        assert_eq!(s.lights.len(), limits::MAX_LIGHTS);
        let (line, column, msg) = parse_err(&with_view(&format!("{at_limit}l 1 1 1\n")));
        assert_eq!((line, column), (5 + limits::MAX_LIGHTS as u32, 1));
        assert_eq!(msg, format!("more than {} lights", limits::MAX_LIGHTS));
    }
}
