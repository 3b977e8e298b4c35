//! `[camera]`: the eye, the view, the thin lens and the shutter.

use super::{Resolver, v3};
use crate::error::Result;
use crate::scene::format;
use crate::scene::{CameraDesc, LensShape};
use toml::Spanned;

impl Resolver<'_> {
    /// `[camera]`.
    pub(super) fn camera(&mut self, c: &Spanned<format::CameraDef>) -> Result<()> {
        let span = c.span();
        let cd = c.get_ref();
        let err = |m: String| self.cx.err(&span, format!("[camera]: {m}"));
        let eye = v3(cd.eye);
        let (forward, dist) = match (cd.look_at, cd.direction) {
            (Some(_), Some(_)) => {
                return Err(err("give `look_at` or `direction`, not both".into()));
            }
            (None, None) => return Err(err("missing `look_at` or `direction`".into())),
            (Some(t), None) => (v3(t) - eye, (v3(t) - eye).length()),
            (None, Some(d)) => (v3(d), 1.0),
        };
        let up = v3(cd.up.unwrap_or([0.0, 1.0, 0.0]));
        if !eye.is_finite() || !forward.is_finite() || !up.is_finite() {
            return Err(err(
                "`eye`, `look_at`, `direction` and `up` must be finite".into()
            ));
        }
        let Some(forward) = forward.try_normalize() else {
            return Err(err(
                "the view direction is zero (`look_at` equals `eye`?)".into()
            ));
        };
        let Some(up) = (up - forward * up.dot(forward)).try_normalize() else {
            return Err(err("`up` is zero or parallel to the view direction".into()));
        };
        let mut cam = CameraDesc {
            eye,
            forward,
            up,
            fov: 45.0,
            aperture: 0.0,
            lens: LensShape::Disk,
            focus_distance: dist,
            shutter: [0.0, 0.0],
        };
        if let Some(f) = &cd.fov {
            let v = *f.get_ref();
            if !(v > 0.0 && v < 180.0) {
                return Err(self.cx.err(
                    &f.span(),
                    format!("[camera] `fov` (degrees) must be in (0, 180), got {v}"),
                ));
            }
            cam.fov = v;
        }
        if let Some(a) = &cd.aperture {
            let v = *a.get_ref();
            if !(v.is_finite() && v >= 0.0) {
                return Err(self.cx.err(
                    &a.span(),
                    format!("[camera] `aperture` must be >= 0, got {v}"),
                ));
            }
            cam.aperture = v;
        }
        if let Some(l) = &cd.lens {
            cam.lens = match l.get_ref().as_str() {
                "disk" => LensShape::Disk,
                "square" => LensShape::Square,
                other => {
                    return Err(self.cx.err(
                        &l.span(),
                        format!("[camera] `lens` is \"disk\" or \"square\", not \"{other}\""),
                    ));
                }
            };
        }
        if let Some(d) = &cd.focus_distance {
            cam.focus_distance = self.positive(d, "[camera] `focus_distance`")?;
        }
        if let Some(sh) = &cd.shutter {
            let [a, b] = *sh.get_ref();
            if !(a.is_finite() && b.is_finite() && a <= b) {
                return Err(self.cx.err(
                    &sh.span(),
                    format!(
                        "[camera] `shutter` is [open, close] with open <= close, got [{a}, {b}]"
                    ),
                ));
            }
            cam.shutter = [a, b];
        }
        self.scene.camera = cam;
        Ok(())
    }
}
