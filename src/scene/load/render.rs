//! `[render]` and `[film]`: image size, samples, sampler, filter, adaptive
//! sampling, and the 8-bit encoding.

use super::Resolver;
use crate::error::Result;
use crate::scene::format;
use crate::scene::limits::check_limits;
use crate::scene::settings::{
    AdaptiveOptions, Allocation, Encoding, Filter, FilterKind, Interpolation, SamplerKind, TILE,
};
use toml::Spanned;

impl Resolver<'_> {
    /// `[render]`.
    pub(super) fn render(&mut self, r: &Spanned<format::RenderDef>) -> Result<()> {
        let r = r.get_ref();
        let s = &mut self.scene.settings;
        let num = |v: &Option<Spanned<u64>>, d: u32| v.as_ref().map_or(d as u64, |x| *x.get_ref());
        let (w, h) = (num(&r.width, s.width), num(&r.height, s.height));
        let (spp, depth) = (num(&r.spp, s.spp), num(&r.max_depth, s.max_depth));
        if let Err(e) = check_limits(w, h, spp, depth) {
            let span = [&r.width, &r.height, &r.spp, &r.max_depth]
                .iter()
                .find_map(|x| x.as_ref().map(|x| x.span()))
                .unwrap_or(0..0);
            return Err(self.cx.err(&span, format!("[render]: {e}")));
        }
        (s.width, s.height, s.spp, s.max_depth) = (w as u32, h as u32, spp as u32, depth as u32);
        if let Some(a) = &r.ambient {
            self.scene.settings.ambient = self.colour(a, "[render] `ambient`")?;
        }
        if let Some(n) = &r.ior {
            let v = *n.get_ref();
            if !(v.is_finite() && v > 0.0) {
                return Err(self.cx.err(
                    &n.span(),
                    format!("[render] `ior` must be positive, got {v}"),
                ));
            }
            self.scene.settings.ior = v;
        }
        if let Some(f) = &r.spatial_splits {
            let v = *f.get_ref();
            if !(0.0..=crate::accel::build::SPATIAL_MAX).contains(&v) {
                return Err(self.cx.err(
                    &f.span(),
                    format!(
                        "[render] `spatial_splits` is a share 0..={}, got {v}",
                        crate::accel::build::SPATIAL_MAX
                    ),
                ));
            }
            self.scene.settings.spatial_splits = v;
        }
        let st = &mut self.scene.settings;
        if let Some(k) = &r.sampler {
            st.sampler = SamplerKind::parse(k.get_ref()).ok_or_else(|| {
                self.cx.err(
                    &k.span(),
                    format!(
                        "[render] `sampler` is \"hammersley\", \"grid\", \"random\", \"poisson\", \
                         \"jitter\", \"adaptive\" or \"sobol\", not \"{}\"",
                        k.get_ref()
                    ),
                )
            })?;
        }
        if let Some(seed) = r.seed {
            st.seed = seed;
        }
        let kind = match &r.filter {
            Some(f) => FilterKind::parse(f.get_ref()).ok_or_else(|| {
                self.cx.err(
                    &f.span(),
                    format!(
                        "[render] `filter` is \"box\", \"tent\" or \"gaussian\", not \"{}\"",
                        f.get_ref()
                    ),
                )
            })?,
            None => FilterKind::Box,
        };
        let radius = r.filter_radius.as_ref().map(|x| *x.get_ref());
        st.filter = Filter::new(kind, radius).map_err(|e| {
            let span = r.filter_radius.as_ref().map_or(0..0, |x| x.span());
            self.cx.err(&span, format!("[render]: {e}"))
        })?;
        if let Some(a) = &r.adaptive {
            let ad = a.get_ref();
            let d = AdaptiveOptions::default();
            let interpolation = match ad.interpolation.as_deref() {
                None => Interpolation::Bilinear,
                Some(name) => Interpolation::parse(name).ok_or_else(|| {
                    self.cx.err(
                        &a.span(),
                        format!(
                            "[render] adaptive `interpolation` is \"bilinear\", \"constant\" \
                             or \"povray\", not \"{name}\""
                        ),
                    )
                })?,
            };
            let opts = AdaptiveOptions {
                start: ad.start.unwrap_or(d.start),
                finer: ad.finer.unwrap_or(d.finer),
                threshold: ad.threshold.unwrap_or(d.threshold),
                interpolation,
            };
            opts.check(TILE)
                .map_err(|e| self.cx.err(&a.span(), format!("[render] adaptive: {e}")))?;
            st.adaptive = opts;
        }
        let pilot = match &r.pilot_spp {
            None => 0,
            Some(p) => {
                let v = *p.get_ref();
                if !(2..=st.spp as u64).contains(&v) {
                    return Err(self.cx.err(
                        &p.span(),
                        format!(
                            "[render] `pilot_spp` takes 2..={} samples per pixel (at most `spp`), got {v}",
                            st.spp
                        ),
                    ));
                }
                v as u32
            }
        };
        if let Some(a) = &r.allocation {
            st.allocation = match a.get_ref().as_str() {
                "uniform" => Allocation::Uniform,
                "variance" => Allocation::Variance { pilot },
                other => {
                    return Err(self.cx.err(
                        &a.span(),
                        format!(
                            "[render] `allocation` is \"uniform\" or \"variance\", not \"{other}\""
                        ),
                    ));
                }
            };
            st.allocation
                .check(st.sampler, st.spp)
                .map_err(|e| self.cx.err(&a.span(), format!("[render]: {e}")))?;
        } else if let Some(p) = &r.pilot_spp {
            return Err(self.cx.err(
                &p.span(),
                "[render] `pilot_spp` is the pilot pass of `allocation = \"variance\"`, which is not set",
            ));
        }
        Ok(())
    }

    /// `[film]`.
    pub(super) fn film(&mut self, f: &Spanned<format::FilmDef>) -> Result<()> {
        let fd = f.get_ref();
        if let Some(e) = &fd.encoding {
            self.scene.film.encoding = match e.get_ref().as_str() {
                "srgb" => Encoding::Srgb,
                "linear" => Encoding::Linear,
                other => {
                    return Err(self.cx.err(
                        &e.span(),
                        format!("[film] `encoding` is \"srgb\" or \"linear\", not \"{other}\""),
                    ));
                }
            };
        }
        if let Some(x) = &fd.exposure {
            self.scene.film.exposure = self.positive(x, "[film] `exposure`")?;
        }
        if let Some(o) = &fd.offset {
            let v = *o.get_ref();
            if !v.is_finite() {
                return Err(self.cx.err(&o.span(), "[film] `offset` must be finite"));
            }
            if self.scene.film.encoding != Encoding::Linear {
                return Err(self.cx.err(
                    &o.span(),
                    "[film] `offset` applies to encoding = \"linear\" only",
                ));
            }
            self.scene.film.offset = v;
        }
        if let Some(o) = &fd.overflow {
            self.scene.film.wrap = match o.get_ref().as_str() {
                "clamp" => false,
                "wrap" => true,
                other => {
                    return Err(self.cx.err(
                        &o.span(),
                        format!("[film] `overflow` is \"clamp\" or \"wrap\", not \"{other}\""),
                    ));
                }
            };
            if self.scene.film.wrap && self.scene.film.encoding != Encoding::Linear {
                return Err(self.cx.err(
                    &o.span(),
                    "[film] `overflow = \"wrap\"` applies to encoding = \"linear\" only",
                ));
            }
        }
        Ok(())
    }
}
