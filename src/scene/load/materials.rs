//! `[textures]` and `[materials]`: the lecture's material parameters and
//! the textures that multiply them.

use super::{Resolver, v3};
use crate::error::Result;
use crate::scene::format::{self, Triple};
use crate::scene::{Material, Texture};
use glam::Vec3;
use std::collections::BTreeMap;
use toml::Spanned;

impl Resolver<'_> {
    /// A `[textures.NAME]` table.
    pub(super) fn texture(&self, name: &str, t: &Spanned<format::TextureDef>) -> Result<Texture> {
        let td = t.get_ref();
        let what = format!("texture `{name}`");
        if td.kind.get_ref() != "checker" {
            return Err(self.cx.err(
                &td.kind.span(),
                format!(
                    "{what}: unknown texture type \"{}\" (checker)",
                    td.kind.get_ref()
                ),
            ));
        }
        let size = match &td.size {
            Some(s) => self.positive(s, &format!("{what} `size`"))?,
            None => 1.0,
        };
        let colors = match td.colors {
            Some([a, b]) => [
                self.colour(&Spanned::new(t.span(), a), &format!("{what} `colors`"))?,
                self.colour(&Spanned::new(t.span(), b), &format!("{what} `colors`"))?,
            ],
            None => [Vec3::ONE, Vec3::ZERO],
        };
        let mut axes = [true; 3];
        if let Some(a) = &td.axes {
            axes = [false; 3];
            let s = a.get_ref();
            for ch in s.chars() {
                let k = match ch {
                    'x' => 0,
                    'y' => 1,
                    'z' => 2,
                    _ => 3,
                };
                if k == 3 || axes[k] {
                    return Err(self.cx.err(
                        &a.span(),
                        format!("{what} `axes` takes distinct letters x, y, z, got \"{s}\""),
                    ));
                }
                axes[k] = true;
            }
            if s.is_empty() {
                return Err(self.cx.err(&a.span(), format!("{what} `axes` is empty")));
            }
        }
        let offset = v3(td.offset.unwrap_or([0.0; 3]));
        if !offset.is_finite() {
            return Err(self
                .cx
                .err(&t.span(), format!("{what} `offset` must be finite")));
        }
        Ok(Texture::Checker {
            size,
            colors,
            axes,
            offset,
        })
    }

    /// A `[materials.NAME]` table; `textures` maps texture names to indices.
    pub(super) fn material(
        &self,
        name: &str,
        m: &Spanned<format::MaterialDef>,
        textures: &BTreeMap<String, u32>,
    ) -> Result<Material> {
        let md = m.get_ref();
        let what = format!("material `{name}`");
        let mut out = Material::default();
        let col = |c: &Option<Spanned<Triple>>, key: &str, d: Vec3| -> Result<Vec3> {
            c.as_ref()
                .map_or(Ok(d), |c| self.colour(c, &format!("{what} `{key}`")))
        };
        out.ambient = col(&md.ambient, "ambient", out.ambient)?;
        out.diffuse = col(&md.diffuse, "diffuse", out.diffuse)?;
        out.specular = col(&md.specular, "specular", out.specular)?;
        let range =
            |x: &Option<Spanned<f32>>, key: &str, lo: f32, hi: f32, d: f32| -> Result<f32> {
                let Some(x) = x else { return Ok(d) };
                let v = *x.get_ref();
                if !(v >= lo && v <= hi) {
                    return Err(self.cx.err(
                        &x.span(),
                        format!("{what} `{key}` must be in [{lo}, {hi}], got {v}"),
                    ));
                }
                Ok(v)
            };
        out.shininess = range(&md.shininess, "shininess", 0.0, 1e6, out.shininess)?;
        out.mirror = range(&md.mirror, "mirror", 0.0, 1.0, 0.0)?;
        out.transmission = range(&md.transmission, "transmission", 0.0, 1.0, 0.0)?;
        out.ior = range(&md.ior, "ior", 1e-3, 1e3, 1.0)?;
        out.absorption = range(&md.absorption, "absorption", 0.0, f32::MAX, 0.0)?;
        out.gloss = range(&md.gloss, "gloss", 0.0, 1e6, 0.0)?;
        if let Some(t) = &md.texture {
            let Some(&i) = textures.get(t.get_ref()) else {
                let known: Vec<&str> = textures.keys().map(String::as_str).collect();
                return Err(self.cx.err(
                    &t.span(),
                    format!(
                        "{what}: unknown texture `{}` (known: {})",
                        t.get_ref(),
                        if known.is_empty() {
                            "none".to_string()
                        } else {
                            known.join(", ")
                        }
                    ),
                ));
            };
            out.texture = Some(i);
        }
        Ok(out)
    }
}
