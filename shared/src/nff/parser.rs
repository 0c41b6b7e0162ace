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
