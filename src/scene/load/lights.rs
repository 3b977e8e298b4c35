//! `[[lights]]` and `[background]`: where the light of a scene comes from.

use super::{Resolver, v3};
use crate::error::Result;
use crate::scene::format::{self, Triple};
use crate::scene::{Background, Falloff, Light};
use glam::Vec3;
use toml::Spanned;

impl Resolver<'_> {
    /// One `[[lights]]` entry: the keys every light has (colour,
    /// intensity), the keys its type allows, then the type's own keys, each
    /// read and checked by one body whatever the type.
    pub(super) fn light(&mut self, i: usize, l: &Spanned<format::LightDef>) -> Result<()> {
        let ld = l.get_ref();
        let span = l.span();
        let what = format!("lights[{i}]");
        let color = self.colour(
            &Spanned::new(span.clone(), ld.color.unwrap_or(Triple([1.0; 3]))),
            &format!("{what} `color`"),
        )?;
        let intensity = match &ld.intensity {
            Some(x) => {
                let v = *x.get_ref();
                if !(v.is_finite() && v >= 0.0) {
                    return Err(self.cx.err(
                        &x.span(),
                        format!("{what} `intensity` must be >= 0, got {v}"),
                    ));
                }
                v
            }
            None => 1.0,
        };
        let color = color * intensity;
        let kind = ld.kind.get_ref().as_str();
        let allowed: &[&str] = match kind {
            "point" => &["position", "falloff"],
            "directional" => &["direction"],
            "rect" => &["position", "edges", "falloff"],
            "disk" => &["position", "normal", "radius", "falloff"],
            "sphere" => &["position", "radius", "falloff"],
            _ => &[],
        };
        if !allowed.is_empty() {
            let given = [
                ("position", ld.position.is_some()),
                ("direction", ld.direction.is_some()),
                ("falloff", ld.falloff.is_some()),
                ("edges", ld.edges.is_some()),
                ("normal", ld.normal.is_some()),
                ("radius", ld.radius.is_some()),
            ];
            for (key, present) in given {
                if present && !allowed.contains(&key) {
                    return Err(self.cx.err(
                        &span,
                        format!(
                            "{what}: a {kind} light has no `{key}` (its keys: type, color, \
                             intensity, {})",
                            allowed.join(", ")
                        ),
                    ));
                }
            }
        }
        let falloff = match &ld.falloff {
            None => Falloff::InverseSquare,
            Some(f) => match f.get_ref().as_str() {
                "inverse_square" => Falloff::InverseSquare,
                "none" => Falloff::None,
                other => {
                    return Err(self.cx.err(
                        &f.span(),
                        format!(
                            "{what} `falloff` is \"inverse_square\" or \"none\", not \"{other}\""
                        ),
                    ));
                }
            },
        };
        let position = || -> Result<Vec3> {
            ld.position
                .map(v3)
                .filter(|p| p.is_finite())
                .ok_or_else(|| {
                    self.cx.err(
                        &span,
                        format!("{what}: a {kind} light needs a finite `position`"),
                    )
                })
        };
        let radius = || -> Result<f32> {
            match &ld.radius {
                Some(r) => self.positive(r, &format!("{what} `radius`")),
                None => Err(self
                    .cx
                    .err(&span, format!("{what}: a {kind} light needs a `radius`"))),
            }
        };
        // A unit direction (`normal`, `direction`) from a finite non-zero vector.
        let unit = |v: Option<[f32; 3]>, key: &str| -> Result<Vec3> {
            v.map(v3)
                .filter(|d| d.is_finite())
                .and_then(Vec3::try_normalize)
                .ok_or_else(|| {
                    self.cx.err(
                        &span,
                        format!("{what}: a {kind} light needs a non-zero `{key}`"),
                    )
                })
        };
        let light = match kind {
            "point" => Light::Point {
                position: position()?,
                color,
                falloff,
            },
            "directional" => Light::Directional {
                direction: unit(ld.direction, "direction")?,
                color,
            },
            "rect" => {
                let corner = position()?;
                let Some([u, v]) = ld.edges.map(|[a, b]| [v3(a), v3(b)]) else {
                    return Err(self.cx.err(
                        &span,
                        format!("{what}: a rect light needs `edges` (two vectors from its corner)"),
                    ));
                };
                if !(u.is_finite() && v.is_finite()) || u.cross(v).length_squared() == 0.0 {
                    return Err(self.cx.err(
                        &span,
                        format!(
                            "{what}: the `edges` of a rect light must be finite and not parallel"
                        ),
                    ));
                }
                Light::Rect {
                    corner,
                    u,
                    v,
                    color,
                    falloff,
                }
            }
            "disk" => Light::Disk {
                center: position()?,
                normal: unit(ld.normal, "normal")?,
                radius: radius()?,
                color,
                falloff,
            },
            "sphere" => Light::Sphere {
                center: position()?,
                radius: radius()?,
                color,
                falloff,
            },
            other => {
                return Err(self.cx.err(
                    &ld.kind.span(),
                    format!(
                        "{what}: unknown light type \"{other}\" (point, directional, rect, disk, \
                         sphere)"
                    ),
                ));
            }
        };
        self.scene.lights.push(light);
        Ok(())
    }

    /// `[background]`: a colour or a sky gradient.
    pub(super) fn background(&mut self, b: &Spanned<format::BackgroundDef>) -> Result<()> {
        let bd = b.get_ref();
        let span = b.span();
        self.scene.background = match (&bd.color, &bd.sky) {
            (Some(c), None) => Background::Color(
                self.colour(&Spanned::new(span.clone(), *c), "[background] `color`")?,
            ),
            (None, Some(s)) => {
                let sd = s.get_ref();
                let z = self.colour(&Spanned::new(s.span(), sd.zenith), "sky `zenith`")?;
                let h = self.colour(&Spanned::new(s.span(), sd.horizon), "sky `horizon`")?;
                let up = v3(sd.up.unwrap_or([0.0, 1.0, 0.0]));
                let Some(up) = up.try_normalize() else {
                    return Err(self
                        .cx
                        .err(&s.span(), "sky `up` must be a non-zero direction"));
                };
                let exponent = match &sd.exponent {
                    Some(e) => self.positive(e, "sky `exponent`")?,
                    None => 1.0,
                };
                Background::Sky {
                    zenith: z,
                    horizon: h,
                    up,
                    exponent,
                }
            }
            _ => {
                return Err(self
                    .cx
                    .err(&span, "[background] takes `color` or `sky` (one of them)"));
            }
        };
        Ok(())
    }
}
