//! The lecture's local illumination and the directions of the secondary
//! rays (Gumhold, "Raytracing": "Berechnung der Sekundärstrahlen").
//!
//! - Mirror direction: `v_r = v - 2 <n, v> n`.
//! - Refraction (Snell's law, derived from `sin² + cos² = 1`):
//!   `v_t = (n1/n2) (v - <n, v> n) - sqrt(1 - (n1/n2)² (1 - <n, v>²)) n`
//!   for a unit `v` and the unit normal `n` on the side the ray comes from
//!   (`<n, v> < 0`); a negative radicand is total internal reflection.
//! - Local illumination: `r_a L_a + sum over unblocked lights of
//!   V L_i (r_d <n, l> + r_s <v_r, l>^s)` (Phong, with the reflected view
//!   direction against the light direction).

use glam::Vec3;

/// The mirror direction of `v` at a surface with unit normal `n` (either side).
#[inline]
pub fn reflect(v: Vec3, n: Vec3) -> Vec3 {
    v - n * (2.0 * n.dot(v))
}

/// The refracted direction of the unit direction `v` at a surface whose unit
/// normal `n` faces the incoming ray (`n·v <= 0`), with `eta = n1 / n2` (the
/// index of the medium the ray is in over the index of the one it enters).
/// `None` on total internal reflection.
#[inline]
pub fn refract(v: Vec3, n: Vec3, eta: f32) -> Option<Vec3> {
    let c = n.dot(v);
    let k = 1.0 - eta * eta * (1.0 - c * c);
    if k < 0.0 {
        return None;
    }
    Some((v - n * c) * eta - n * k.sqrt())
}

/// The critical angle (radians, from the normal) for light going from index
/// `n1` into `n2`; `None` when `n1 <= n2` (no total internal reflection).
pub fn critical_angle(n1: f32, n2: f32) -> Option<f32> {
    (n1 > n2).then(|| (n2 / n1).asin())
}

/// The factor of one light's radiance: `r_d <n, l> + r_s max(0, <v_r, l>)^s`
/// for `<n, l> > 0` (else 0), with `v_r` the mirror direction of the view ray.
#[inline]
pub fn phong(kd: Vec3, ks: Vec3, shininess: f32, n: Vec3, l: Vec3, v_r: Vec3) -> Vec3 {
    let cos = n.dot(l);
    if cos <= 0.0 {
        return Vec3::ZERO;
    }
    let mut f = kd * cos;
    if ks != Vec3::ZERO {
        let c = v_r.dot(l);
        if c > 0.0 {
            f += ks * spec_pow(c, shininess);
        }
    }
    f
}

/// `c^s` for the specular lobe (and the sky's gradient): by repeated squaring (`powi`) where `s` is a whole
/// number up to 1024 (the common case: scene files give 10, 50, 99), else
/// `powf`. Each squaring doubles the relative error of the power before
/// it, so the result is within about `2 s` ulp of `powf` (1.2e-5 relative
/// at `s = 99`, far below the 8-bit output's step of 2e-3), at a fraction
/// of its cost: `powf` was 4.5 % of the card's profile.
///
/// The squaring is written out here rather than called as `powi`: for an
/// exponent not known at compile time `powi` is a call into the runtime's
/// `__powisf2` (2.5 % of the card's profile), which runs this same loop (the
/// same multiplications in the same order, so the same bits: unit test
/// `spec_pow_is_the_runtimes_powi`).
///
/// Where the squaring is known to end in zero it is not run: for `c > 0`
/// each product of the squaring is a non-decreasing function of `c`
/// (rounding is monotone), so the result is `+0` exactly for every `c` up
/// to a threshold per exponent ([`zero_below`], found once by bisection
/// over the bit patterns with the squaring itself), and `c > 0 && c <=`
/// that threshold returns `+0` at once. For a shininess of 300 that is
/// every `c <= 0.709`, the most of whitted-pov's lobes.
#[inline]
pub fn spec_pow(c: f32, s: f32) -> f32 {
    if s.fract() == 0.0 && (0.0..=1024.0).contains(&s) {
        let n = s as u32;
        if c > 0.0 && c <= zero_below()[n as usize] {
            return 0.0;
        }
        squaring(c, n)
    } else {
        c.powf(s)
    }
}

/// `c^n` by repeated squaring (the runtime's `powi` loop).
#[inline(always)]
fn squaring(c: f32, n: u32) -> f32 {
    let (mut a, mut n, mut r) = (c, n, 1.0f32);
    loop {
        if n & 1 != 0 {
            r *= a;
        }
        n >>= 1;
        if n == 0 {
            return r;
        }
        a *= a;
    }
}

/// Per whole exponent `n <= 1024`, the largest `c > 0` whose squaring
/// [`squaring`]`(c, n)` is `+0` (`0` where there is none: `n = 0`, or
/// no positive `c` underflows).
fn zero_below() -> &'static [f32; 1025] {
    static T: std::sync::OnceLock<Box<[f32; 1025]>> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let mut t = Box::new([0f32; 1025]);
        for (n, th) in t.iter_mut().enumerate().skip(1) {
            // The largest bit pattern in [0, bits(1)] whose power is zero
            // (the power of 0 is 0 for n >= 1, that of 1 is 1).
            let (mut lo, mut hi) = (0u32, 1f32.to_bits());
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if squaring(f32::from_bits(mid), n as u32) == 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            *th = f32::from_bits(lo);
        }
        t
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snell_and_tir() {
        let n = Vec3::Y;
        let theta = 30f32.to_radians();
        let v = Vec3::new(theta.sin(), -theta.cos(), 0.0);
        let t = refract(v, n, 1.0 / 1.5).unwrap();
        assert!((t.length() - 1.0).abs() < 1e-6);
        let sin_t = t.x;
        assert!((sin_t - theta.sin() / 1.5).abs() < 1e-6);
        assert!(t.y < 0.0);
        // From glass to air beyond the critical angle (41.8 degrees).
        let crit = critical_angle(1.5, 1.0).unwrap();
        assert!((crit.to_degrees() - 41.81).abs() < 0.01);
        let a = crit + 0.01;
        assert!(refract(Vec3::new(a.sin(), -a.cos(), 0.0), n, 1.5).is_none());
        let a = crit - 0.01;
        assert!(refract(Vec3::new(a.sin(), -a.cos(), 0.0), n, 1.5).is_some());
        assert_eq!(reflect(v, n), Vec3::new(v.x, -v.y, 0.0));
    }

    /// The written-out squaring is `powi`, bit for bit.
    #[test]
    fn spec_pow_is_the_runtimes_powi() {
        for s in 0..=1024u32 {
            for i in 0..=2000 {
                let c = i as f32 / 1000.0 - 0.5;
                let c = c * (1.0 + (s % 7) as f32 * 1e-3);
                let (a, b) = (
                    spec_pow(c, s as f32),
                    std::hint::black_box(c).powi(s as i32),
                );
                assert_eq!(a.to_bits(), b.to_bits(), "{c}^{s}: {a} against powi {b}");
            }
        }
    }

    /// The shortcut to zero is the squaring, bit for bit: on both sides of
    /// every exponent's threshold, and on a spread of bases.
    #[test]
    fn spec_pow_zero_shortcut_is_the_squaring() {
        let t = zero_below();
        assert_eq!(t[0], 0.0);
        assert!(t[300] > 0.70 && t[300] < 0.72, "{}", t[300]);
        for n in 0..=1024u32 {
            let th = t[n as usize].to_bits();
            let near = th.saturating_sub(300)..th + 300;
            let spread = (0..=1000).map(|i| (i as f32 / 1000.0).to_bits());
            for bits in near.chain(spread) {
                let c = f32::from_bits(bits);
                assert_eq!(
                    spec_pow(c, n as f32).to_bits(),
                    squaring(c, n).to_bits(),
                    "{c}^{n}"
                );
            }
        }
        for c in [-0.0f32, -0.5, -1e-30, f32::NAN] {
            for n in [1u32, 2, 3, 300] {
                assert_eq!(spec_pow(c, n as f32).to_bits(), squaring(c, n).to_bits());
            }
        }
    }

    /// Squaring agrees with `powf` within `2 s` ulp on whole exponents
    /// (results near the subnormal range aside) and is `powf` itself
    /// elsewhere.
    #[test]
    fn spec_pow_is_powf() {
        for s in [
            0.0f32, 1.0, 2.0, 7.0, 10.0, 50.0, 99.0, 128.0, 1000.0, 1024.0,
        ] {
            for i in 1..=1000 {
                let c = i as f32 / 1000.0;
                let (a, b) = (spec_pow(c, s), c.powf(s));
                let tol = (2.0 * s + 8.0) * f32::EPSILON * b + 1e-30;
                assert!((a - b).abs() <= tol, "{c}^{s}: {a} against powf {b}");
            }
        }
        for s in [0.5f32, 10.25, 1024.5, 2048.0] {
            assert_eq!(spec_pow(0.75, s), 0.75f32.powf(s), "{s}");
        }
    }
}
