//! Reconstruction filters: how the samples near a pixel make its value.
//!
//! A pixel's value is `sum_i w(x_i - c) L_i / sum_i w(x_i - c)` over the
//! samples `x_i` within the filter's radius of the pixel centre `c`. The
//! filters are separable, `w(dx, dy) = f(dx) f(dy)`:
//!
//! - `box`: `f = 1` for `|d| <= r`; with the default `r = 1/2` every sample
//!   counts for its own pixel only, the plain average of the pixel's
//!   samples (no splatting at all);
//! - `tent`: `f = max(0, 1 - |d| / r)`, default `r = 1`;
//! - `gaussian`: `f = max(0, exp(-d²/(2 s²)) - exp(-r²/(2 s²)))` with
//!   `s = r / 3` (cut to zero at the radius), default `r = 1.5`.
//!
//! The filter's settings (its [`FilterKind`] and radius, checked by
//! [`Filter::new`]) are the scene's ([`crate::scene::settings`]); its
//! weights are evaluated here.

pub use crate::scene::settings::{Filter, FilterKind, MAX_RADIUS};

impl Filter {
    /// Whether every sample counts for its own pixel only, equally: the
    /// box of radius 1/2, rendered without splatting.
    #[inline]
    pub fn is_pixel_box(&self) -> bool {
        self.kind == FilterKind::Box && self.radius == 0.5
    }

    /// Pixels a sample reaches on each side of its own.
    #[inline]
    pub fn reach(&self) -> u32 {
        (self.radius + 0.5).ceil() as u32
    }

    /// The 1D weight at distance `d` (pixels) from a pixel centre.
    #[inline]
    pub fn eval1(&self, d: f32) -> f32 {
        let d = d.abs();
        let r = self.radius;
        if d > r {
            return 0.0;
        }
        match self.kind {
            FilterKind::Box => 1.0,
            FilterKind::Tent => (1.0 - d / r).max(0.0),
            FilterKind::Gaussian => {
                let s2 = 2.0 * (r / 3.0) * (r / 3.0);
                ((-d * d / s2).exp() - (-r * r / s2).exp()).max(0.0)
            }
        }
    }

    /// The 2D weight at offset `(dx, dy)` (pixels) from a pixel centre.
    #[inline]
    pub fn eval(&self, dx: f32, dy: f32) -> f32 {
        self.eval1(dx) * self.eval1(dy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights() {
        let t = Filter::new(FilterKind::Tent, None).unwrap();
        assert_eq!(t.eval(0.0, 0.0), 1.0);
        assert_eq!(t.eval(0.5, 0.0), 0.5);
        assert_eq!(t.eval(1.0, 0.0), 0.0);
        let g = Filter::new(FilterKind::Gaussian, None).unwrap();
        assert!(g.eval(0.0, 0.0) > g.eval(0.5, 0.0));
        assert_eq!(g.eval(1.5, 0.0), 0.0);
        assert!(Filter::default().is_pixel_box());
        assert!(Filter::new(FilterKind::Box, Some(0.1)).is_err());
        assert_eq!(Filter::new(FilterKind::Gaussian, None).unwrap().reach(), 2);
    }
}
