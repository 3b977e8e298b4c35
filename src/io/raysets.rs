//! The four standard ray sets of the benchmark protocol: primary, shadow,
//! diffuse and random.
//!
//! Everything is computed in double precision from the mesh's f32 values and
//! rounded to f32 once, when a ray is made: the box, its centre `c` and
//! diagonal `D`, the camera and its basis, the hit points `p = o + t d` (from
//! the stored f32 primary ray and hit `t`), the normals and the directions.
//! Random numbers come from [`Rng`] (SplitMix64) with fixed seeds, one stream
//! per ray, so every set is the same on every run and on any thread count.

use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::io::rays::{RayKind, RaySet, read_rays, write_rays};
use crate::math::{Hit, Ray};
use crate::trace::Intersector;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::PI;
use std::path::Path;

/// The names of the standard sets, in the order of [`StandardSets::iter`];
/// the files are `NAME.SET.rays`.
pub const SET_NAMES: [&str; 4] = ["primary", "shadow", "diffuse", "random"];

/// The protocol's image size (W = H).
pub const DEFAULT_RESOLUTION: usize = 1024;

/// The default eye: `c + D * EYE_OFFSET`.
pub const EYE_OFFSET: [f64; 3] = [0.35, 0.25, 0.9];

/// The default light: `c + D * LIGHT_OFFSET`.
pub const LIGHT_OFFSET: [f64; 3] = [0.6, 1.2, 0.4];

/// The vertical field of view in degrees.
pub const FOV_Y_DEGREES: f64 = 45.0;

/// Seed of the diffuse set's random streams.
pub const DIFFUSE_SEED: u64 = 0x5354_5241_484c_4431; // "STRAHLD1"
/// Seed of the random set's random streams.
pub const RANDOM_SEED: u64 = 0x5354_5241_484c_5231; // "STRAHLR1"

/// What a `.view` file sets; `None` keeps the protocol's default.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct View {
    /// The eye (camera position).
    pub eye: Option<Vec3>,
    /// The point the camera looks at (default: the box centre `c`).
    pub look_at: Option<Vec3>,
    /// The point light of the shadow set.
    pub light: Option<Vec3>,
}

/// The protocol's generator: SplitMix64, with per-ray streams.
pub type Rng = crate::math::rng::SplitMix64;

/// The scene quantities the sets are made from, in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// The low corner of the bounding box over the vertices that triangles
    /// use.
    pub lo: DVec3,
    /// The high corner of that box.
    pub hi: DVec3,
    /// `c = (lo + hi) / 2`.
    pub center: DVec3,
    /// `D = |hi - lo|`.
    pub diag: f64,
    /// The eye: the view's, or `c + D * EYE_OFFSET`.
    pub eye: DVec3,
    /// The point looked at: the view's, or `c`.
    pub look_at: DVec3,
    /// The light: the view's, or `c + D * LIGHT_OFFSET`.
    pub light: DVec3,
}

impl Frame {
    /// The frame of `mesh` with the defaults of [`View`] filled in. Not checked
    /// here: see [`check_view`].
    pub fn new(mesh: &TriangleMesh, view: &View) -> Self {
        let b = mesh.bounds();
        let lo = b.min.as_dvec3();
        let hi = b.max.as_dvec3();
        let center = (lo + hi) * 0.5;
        let diag = (hi - lo).length();
        let eye = match view.eye {
            Some(e) => e.as_dvec3(),
            None => center + diag * DVec3::from_array(EYE_OFFSET),
        };
        let look_at = view.look_at.map_or(center, |p| p.as_dvec3());
        let light = match view.light {
            Some(l) => l.as_dvec3(),
            None => center + diag * DVec3::from_array(LIGHT_OFFSET),
        };
        Frame {
            lo,
            hi,
            center,
            diag,
            eye,
            look_at,
            light,
        }
    }
}

/// The protocol's pinhole camera: `f = normalize(look_at - eye)`,
/// `r = normalize(f x up)`, `u = r x f`, up = +y, 45 degrees vertically,
/// all in f64 as bench-protocol.md computes it, so that the standard ray
/// sets are bit for bit the protocol's (and Embree's side gets the same
/// rays). Deliberately not the renderer's camera
/// ([`crate::render::camera::Camera`]: f32, a scene's field of view, thin
/// lens and shutter), whose rays are the renderer's business.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProtocolCamera {
    /// The eye, the origin of every primary ray.
    pub eye: DVec3,
    /// The unit forward direction `f = normalize(look_at - eye)`.
    pub f: DVec3,
    /// The unit right direction `r = normalize(f x up)`.
    pub r: DVec3,
    /// The unit up direction of the image, `u = r x f`.
    pub u: DVec3,
    /// `tan(fov_y / 2)`.
    pub tan_half: f64,
}

impl ProtocolCamera {
    /// The camera of a frame. A degenerate view (eye on look_at, or looking
    /// along ±y) gives NaN vectors; [`check_view`] reports it.
    pub fn new(frame: &Frame) -> Self {
        let f = (frame.look_at - frame.eye).normalize();
        let r = f.cross(DVec3::Y).normalize();
        let u = r.cross(f);
        ProtocolCamera {
            eye: frame.eye,
            f,
            r,
            u,
            tan_half: (FOV_Y_DEGREES.to_radians() * 0.5).tan(),
        }
    }

    /// The unit direction through the centre of pixel (x, y) of a W x H
    /// image, row 0 at the top: `f + sx r + sy u` normalised, with
    /// `sx = (2(x+0.5)/W - 1) tan(22.5°) W/H`, `sy = (1 - 2(y+0.5)/H) tan(22.5°)`.
    pub fn direction(&self, x: usize, y: usize, w: usize, h: usize) -> DVec3 {
        let (wf, hf) = (w as f64, h as f64);
        let sx = (2.0 * (x as f64 + 0.5) / wf - 1.0) * self.tan_half * wf / hf;
        let sy = (1.0 - 2.0 * (y as f64 + 0.5) / hf) * self.tan_half;
        (self.f + sx * self.r + sy * self.u).normalize()
    }
}

/// Whether the mesh and view make a usable camera: a non-empty finite box,
/// eye apart from look_at, and a view direction not parallel to up (+y).
/// The error is [`Error::Invalid`] with the reason.
pub fn check_view(mesh: &TriangleMesh, view: &View) -> Result<()> {
    if mesh.is_empty() {
        return Err(Error::invalid("the mesh has no triangles"));
    }
    let fr = Frame::new(mesh, view);
    if !(fr.lo.is_finite() && fr.hi.is_finite()) {
        return Err(Error::invalid("the mesh's bounding box is not finite"));
    }
    let f = fr.look_at - fr.eye;
    if f.length() == 0.0 {
        return Err(Error::invalid(format!(
            "the eye {:?} coincides with the point looked at",
            fr.eye.as_vec3()
        )));
    }
    if f.normalize().cross(DVec3::Y).length() < 1e-9 {
        return Err(Error::invalid(
            "the view direction is parallel to up (+y): the camera basis is undefined",
        ));
    }
    Ok(())
}

/// The primary set: one ray per pixel centre of a `w` x `h` image, row by
/// row from the top-left, origin at the eye, unit direction, `[0, +inf]`.
pub fn primary_rays(mesh: &TriangleMesh, view: &View, w: usize, h: usize) -> RaySet {
    let cam = ProtocolCamera::new(&Frame::new(mesh, view));
    let eye = cam.eye.as_vec3();
    let rays = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let d = cam.direction(i % w, i / w, w, h);
            Ray::new(eye, d.as_vec3(), 0.0, f32::INFINITY)
        })
        .collect();
    RaySet::new(RayKind::Closest, rays)
}

/// The hit point `o + t d` in f64 from the stored f32 ray and hit.
#[inline]
fn hit_point(ray: &Ray, hit: &Hit) -> DVec3 {
    ray.org.as_dvec3() + hit.t as f64 * ray.dir.as_dvec3()
}

/// The shadow set: for every primary ray that hits (in primary order), a ray
/// from `p` to the light, `d = L - p` unnormalised, `tmin = 1e-4 D / |L - p|`,
/// `tmax = 1 - 1e-4`. `primary` and `hits` are paired by index (the shorter
/// one decides).
pub fn shadow_rays(mesh: &TriangleMesh, view: &View, primary: &[Ray], hits: &[Hit]) -> RaySet {
    let fr = Frame::new(mesh, view);
    let rays = primary
        .par_iter()
        .zip(hits)
        .filter(|(_, h)| h.is_hit())
        .map(|(r, h)| {
            let p = hit_point(r, h);
            let d = fr.light - p;
            let tmin = 1e-4 * fr.diag / d.length();
            Ray::new(p.as_vec3(), d.as_vec3(), tmin as f32, (1.0 - 1e-4) as f32)
        })
        .collect();
    RaySet::new(RayKind::Occlusion, rays)
}

/// An orthonormal basis `(t, b)` completing unit `n` (Duff et al. 2017).
#[inline]
fn onb(n: DVec3) -> (DVec3, DVec3) {
    let s = 1f64.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        DVec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        DVec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

/// The geometric normal of `prim` turned toward the viewer (against `dir`),
/// unit length, in f64; `-dir` for a degenerate or unknown triangle.
fn facing_normal(mesh: &TriangleMesh, prim: u32, dir: DVec3) -> DVec3 {
    let back = -dir.normalize();
    if (prim as usize) >= mesh.len() {
        return back;
    }
    let [a, b, c] = mesh.triangle(prim as usize).map(|p| p.as_dvec3());
    let n = (b - a).cross(c - a);
    let len = n.length();
    if !(len > 0.0 && len.is_finite()) {
        return back;
    }
    let n = n / len;
    if n.dot(dir) > 0.0 { -n } else { n }
}

/// A cosine-distributed unit direction about unit `n`, rounded to f32 and
/// strictly in the open hemisphere of `n` after the rounding.
fn cosine_direction(n: DVec3, rng: &mut Rng) -> Vec3 {
    let (t, b) = onb(n);
    for _ in 0..64 {
        let u1 = rng.next_f64();
        let u2 = rng.next_f64();
        let r = u1.sqrt();
        let phi = 2.0 * PI * u2;
        let z = (1.0 - u1).max(0.0).sqrt();
        let d = (r * phi.cos() * t + r * phi.sin() * b + z * n).normalize();
        let d32 = d.as_vec3();
        if d32.as_dvec3().dot(n) > 0.0 {
            return d32;
        }
    }
    n.as_vec3()
}

/// The diffuse set: for every primary ray that hits (in primary order), a ray
/// from `p` in a cosine-distributed unit direction about the geometric normal
/// turned toward the viewer, `tmin = 1e-4 D`, `tmax = +inf`. The random
/// stream of a ray is that of its primary ray's index.
pub fn diffuse_rays(mesh: &TriangleMesh, view: &View, primary: &[Ray], hits: &[Hit]) -> RaySet {
    let fr = Frame::new(mesh, view);
    let tmin = (1e-4 * fr.diag) as f32;
    let rays = primary
        .par_iter()
        .zip(hits)
        .enumerate()
        .filter(|(_, (_, h))| h.is_hit())
        .map(|(i, (r, h))| {
            let p = hit_point(r, h);
            let n = facing_normal(mesh, h.prim, r.dir.as_dvec3());
            let mut rng = Rng::stream(DIFFUSE_SEED, i as u64);
            Ray::new(
                p.as_vec3(),
                cosine_direction(n, &mut rng),
                tmin,
                f32::INFINITY,
            )
        })
        .collect();
    RaySet::new(RayKind::Closest, rays)
}

/// The random set: `n` rays with origins uniform in the bounding box and
/// directions uniform on the unit sphere, `[0, +inf]`.
pub fn random_rays(mesh: &TriangleMesh, n: usize) -> RaySet {
    let fr = Frame::new(mesh, &View::default());
    let (lo32, hi32) = (fr.lo.as_vec3(), fr.hi.as_vec3());
    let ext = fr.hi - fr.lo;
    let rays = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut rng = Rng::stream(RANDOM_SEED, i as u64);
            let o = fr.lo + ext * DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64());
            let z = 1.0 - 2.0 * rng.next_f64();
            let phi = 2.0 * PI * rng.next_f64();
            let r = (1.0 - z * z).max(0.0).sqrt();
            let d = DVec3::new(r * phi.cos(), r * phi.sin(), z).normalize();
            let o32 = o.as_vec3().clamp(lo32, hi32);
            Ray::new(o32, d.as_vec3(), 0.0, f32::INFINITY)
        })
        .collect();
    RaySet::new(RayKind::Closest, rays)
}

/// The four standard sets of a mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct StandardSets {
    /// One closest-hit ray per pixel, row by row (see [`primary_rays`]).
    pub primary: RaySet,
    /// One occlusion ray per primary hit, towards the light (see [`shadow_rays`]).
    pub shadow: RaySet,
    /// One closest-hit ray per primary hit, cosine-distributed (see [`diffuse_rays`]).
    pub diffuse: RaySet,
    /// `w * h` closest-hit rays with uniform origins in the box and uniform
    /// directions (see [`random_rays`]).
    pub random: RaySet,
}

impl StandardSets {
    /// Shuffle every set's rays by a permutation drawn from `seed`
    /// (Fisher-Yates): the same rays without the coherence of their order.
    pub fn shuffle(&mut self, seed: u64) {
        let mut rng = crate::math::rng::SplitMix64::new(seed);
        for set in [
            &mut self.primary,
            &mut self.shadow,
            &mut self.diffuse,
            &mut self.random,
        ] {
            for i in (1..set.rays.len()).rev() {
                let j = rng.below(i as u64 + 1) as usize;
                set.rays.swap(i, j);
            }
        }
    }

    /// `(name, set)` in the order of [`SET_NAMES`].
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &RaySet)> {
        SET_NAMES
            .into_iter()
            .zip([&self.primary, &self.shadow, &self.diffuse, &self.random])
    }

    /// The set called `name` (one of [`SET_NAMES`]).
    pub fn get(&self, name: &str) -> Option<&RaySet> {
        self.iter().find(|(n, _)| *n == name).map(|(_, s)| s)
    }
}

/// The standard sets at `w` x `h` pixels (the protocol uses 1024 x 1024):
/// the primary set is traced with `accel` (in parallel) and the shadow and
/// diffuse sets are made from its hits; the random set has `w * h` rays.
pub fn standard_sets<A: Intersector>(
    mesh: &TriangleMesh,
    view: &View,
    accel: &A,
    w: usize,
    h: usize,
) -> StandardSets {
    let primary = primary_rays(mesh, view, w, h);
    let hits: Vec<Hit> = primary
        .rays
        .par_iter()
        .map(|r| accel.first_hit(r))
        .collect();
    sets_from_primary_hits(mesh, view, primary, &hits, w * h)
}

/// The standard sets from a primary set and its hits (from any tracer);
/// `random_count` is the size of the random set (W * H).
pub fn sets_from_primary_hits(
    mesh: &TriangleMesh,
    view: &View,
    primary: RaySet,
    hits: &[Hit],
    random_count: usize,
) -> StandardSets {
    let shadow = shadow_rays(mesh, view, &primary.rays, hits);
    let diffuse = diffuse_rays(mesh, view, &primary.rays, hits);
    let random = random_rays(mesh, random_count);
    StandardSets {
        primary,
        shadow,
        diffuse,
        random,
    }
}

/// Write `DIR/NAME.primary.rays`, `.shadow.rays`, `.diffuse.rays` and
/// `.random.rays`, creating `dir` if needed.
pub fn write_standard_sets(dir: &Path, name: &str, sets: &StandardSets) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    for (set_name, set) in sets.iter() {
        write_rays(&dir.join(format!("{name}.{set_name}.rays")), set)?;
    }
    Ok(())
}

/// Read `DIR/NAME.primary.rays`, `.shadow.rays`, `.diffuse.rays` and
/// `.random.rays` (the files [`write_standard_sets`] writes, or another
/// program's in the protocol's format). Each file must exist and hold the
/// query its set calls for (shadow rays are occlusion rays, the others
/// closest-hit rays); the error names the file.
pub fn read_standard_sets(dir: &Path, name: &str) -> Result<StandardSets> {
    let read = |set_name: &str, kind: RayKind| -> Result<RaySet> {
        let path = dir.join(format!("{name}.{set_name}.rays"));
        if !path.is_file() {
            return Err(Error::invalid(format!(
                "{}: no such ray file (the {set_name} set of '{name}'; `strahl rays MESH -o {}` writes all four)",
                path.display(),
                dir.display()
            )));
        }
        let set = read_rays(&path)?;
        if set.kind != kind {
            return Err(Error::invalid(format!(
                "{}: holds {} rays, but the {set_name} set is made of {} rays",
                path.display(),
                set.kind.name(),
                kind.name()
            )));
        }
        Ok(set)
    };
    Ok(StandardSets {
        primary: read("primary", RayKind::Closest)?,
        shadow: read("shadow", RayKind::Occlusion)?,
        diffuse: read("diffuse", RayKind::Closest)?,
        random: read("random", RayKind::Closest)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> TriangleMesh {
        TriangleMesh::new(
            vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn rng_is_deterministic_and_uniformish() {
        let mut a = Rng::new(1);
        let mut b = Rng::new(1);
        let mut sum = 0.0;
        for _ in 0..10_000 {
            let x = a.next_f64();
            assert_eq!(x, b.next_f64());
            assert!((0.0..1.0).contains(&x));
            sum += x;
        }
        assert!((sum / 10_000.0 - 0.5).abs() < 0.02);
        // Known SplitMix64 output for seed 0 (reference implementation).
        assert_eq!(Rng::new(0).next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_ne!(Rng::stream(7, 0).next_u64(), Rng::stream(7, 1).next_u64());
    }

    #[test]
    fn camera_basis() {
        let m = quad();
        let cam = ProtocolCamera::new(&Frame::new(&m, &View::default()));
        assert!((cam.f.length() - 1.0).abs() < 1e-12);
        assert!(cam.f.dot(cam.r).abs() < 1e-12 && cam.f.dot(cam.u).abs() < 1e-12);
        assert!(cam.u.y > 0.0);
        // The centre of an odd image looks straight along f.
        let d = cam.direction(2, 2, 5, 5);
        assert!((d - cam.f).length() < 1e-12);
    }

    #[test]
    fn degenerate_views() {
        let m = quad();
        assert!(check_view(&m, &View::default()).is_ok());
        let v = View {
            eye: Some(Vec3::new(0.0, 5.0, 0.0)),
            look_at: Some(Vec3::ZERO),
            light: None,
        };
        assert!(check_view(&m, &v).is_err());
        let v = View {
            eye: Some(Vec3::ONE),
            look_at: Some(Vec3::ONE),
            light: None,
        };
        assert!(check_view(&m, &v).is_err());
        assert!(check_view(&TriangleMesh::default(), &View::default()).is_err());
    }

    #[test]
    fn diffuse_directions_stay_in_hemisphere() {
        let mut rng = Rng::new(3);
        for n in [DVec3::Z, -DVec3::Z, DVec3::new(1.0, 2.0, -3.0).normalize()] {
            for _ in 0..2000 {
                let d = cosine_direction(n, &mut rng);
                assert!(d.as_dvec3().dot(n) > 0.0);
                assert!((d.length() - 1.0).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn standard_sets_round_trip_and_name_bad_files() {
        let dir = std::env::temp_dir().join(format!("strahl-sets-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mesh = quad();
        let view = View::default();
        let bvh = crate::trace::brute::Brute::<crate::geometry::Watertight>::new(&mesh);
        let sets = standard_sets(&mesh, &view, &bvh, 8, 8);
        write_standard_sets(&dir, "quad", &sets).unwrap();
        assert_eq!(read_standard_sets(&dir, "quad").unwrap(), sets);
        let e = read_standard_sets(&dir, "other").unwrap_err().to_string();
        assert!(
            e.contains("other.primary.rays") && e.contains("no such ray file"),
            "{e}"
        );
        // a closest-hit file where the shadow set belongs
        std::fs::copy(dir.join("quad.primary.rays"), dir.join("quad.shadow.rays")).unwrap();
        let e = read_standard_sets(&dir, "quad").unwrap_err().to_string();
        assert!(
            e.contains("quad.shadow.rays") && e.contains("occlusion"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
