//! The benchmark protocol's binary files, exactly: rays (`.rays`), closest
//! hits (`.hits`) and occlusion answers (`.occl`), all little-endian,
//! structure-of-arrays (the comparison of two answers is in
//! [`super::compare`]).
//!
//! Reads take the whole file and check its magic, header and size before
//! decoding; writes go to a temporary file in the same directory that is
//! renamed over the target, so a failed write never leaves a half-written file
//! and an existing file survives it.

use super::atomic::write_file_atomic;
use crate::error::{Error, Result};
use crate::math::{Hit, Ray};
use glam::Vec3;
use std::fs;
use std::path::Path;

/// Magic of a ray file.
pub const RAYS_MAGIC: [u8; 8] = *b"RTRAYS01";
/// Magic of a hit file.
pub const HITS_MAGIC: [u8; 8] = *b"RTHITS01";
/// Magic of an occlusion file.
pub const OCCL_MAGIC: [u8; 8] = *b"RTOCCL01";

const RAYS_HEADER: usize = 24;
const HITS_HEADER: usize = 16;
const OCCL_HEADER: usize = 16;

/// The query a ray file asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum RayKind {
    /// Closest hit; answered by a `.hits` file.
    Closest = 0,
    /// Any hit (occlusion); answered by a `.occl` file.
    Occlusion = 1,
}

impl RayKind {
    /// The kind stored in a ray file's header: 0 closest hit, 1 occlusion;
    /// `None` for any other value.
    pub fn from_u32(k: u32) -> Option<Self> {
        match k {
            0 => Some(RayKind::Closest),
            1 => Some(RayKind::Occlusion),
            _ => None,
        }
    }

    /// `closest-hit` or `occlusion`, for messages and reports.
    pub fn name(self) -> &'static str {
        match self {
            RayKind::Closest => "closest-hit",
            RayKind::Occlusion => "occlusion",
        }
    }
}

/// The contents of a ray file.
#[derive(Clone, Debug, PartialEq)]
pub struct RaySet {
    /// The query the rays ask for.
    pub kind: RayKind,
    /// The rays, in file order; ray `i` is the protocol's ray `i`.
    pub rays: Vec<Ray>,
}

impl RaySet {
    /// A set of `rays` asking `kind`.
    pub fn new(kind: RayKind, rays: Vec<Ray>) -> Self {
        RaySet { kind, rays }
    }

    /// The number of rays.
    pub fn len(&self) -> usize {
        self.rays.len()
    }

    /// Whether the set holds no ray.
    pub fn is_empty(&self) -> bool {
        self.rays.is_empty()
    }
}

/// The contents of an answer file, told apart by its magic.
#[derive(Clone, Debug, PartialEq)]
pub enum Answer {
    /// Closest hits, one per ray (a `.hits` file).
    Hits(Vec<Hit>),
    /// Whether each ray is occluded, one per ray (a `.occl` file).
    Occl(Vec<bool>),
}

impl Answer {
    /// The number of answers (one per ray).
    pub fn len(&self) -> usize {
        match self {
            Answer::Hits(h) => h.len(),
            Answer::Occl(o) => o.len(),
        }
    }

    /// Whether the file answers no ray.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

// ---------------------------------------------------------------- reading

fn read_all(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).map_err(|e| Error::io(path, e))
}

fn magic_name(m: &[u8]) -> String {
    format!("\"{}\"", m.escape_ascii())
}

/// Check the magic, the header length and the file size; returns `n`.
fn check_header(
    path: &Path,
    bytes: &[u8],
    magic: &[u8; 8],
    header: usize,
    per_item: usize,
    what: &str,
) -> Result<usize> {
    if bytes.len() >= 8 && bytes[..8] != magic[..] {
        return Err(Error::format(
            path,
            format!(
                "wrong magic: found {}, expected {} (not a {what} file)",
                magic_name(&bytes[..8]),
                magic_name(magic)
            ),
        ));
    }
    if bytes.len() < header {
        return Err(Error::format(
            path,
            format!(
                "truncated header: the file has {} bytes, a {what} file has a {header}-byte header",
                bytes.len()
            ),
        ));
    }
    let n = u64::from_le_bytes(bytes[8..16].try_into().unwrap_or([0; 8]));
    let expected = header as u128 + n as u128 * per_item as u128;
    if expected != bytes.len() as u128 {
        return Err(Error::format(
            path,
            format!(
                "size mismatch: the header says {n} entries, which needs {expected} bytes, \
                 but the file has {} bytes",
                bytes.len()
            ),
        ));
    }
    // The size matched the actual length of a slice, so `n` fits in usize.
    Ok(n as usize)
}

#[inline]
fn f32s(b: &[u8]) -> impl Iterator<Item = f32> + '_ {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
}

#[inline]
fn u32s(b: &[u8]) -> impl Iterator<Item = u32> + '_ {
    b.chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
}

/// Decode the bytes of a ray file; `path` names it in errors.
pub fn rays_from_bytes(bytes: &[u8], path: &Path) -> Result<RaySet> {
    let n = check_header(path, bytes, &RAYS_MAGIC, RAYS_HEADER, 32, "ray")?;
    let k = u32::from_le_bytes(bytes[16..20].try_into().unwrap_or([0; 4]));
    let kind = RayKind::from_u32(k).ok_or_else(|| {
        Error::format(
            path,
            format!("unknown ray kind {k} (0 = closest-hit, 1 = occlusion)"),
        )
    })?;
    // bytes[20..24] is reserved: accepted whatever it holds.
    let body = &bytes[RAYS_HEADER..];
    let col = |c: usize| f32s(&body[c * 4 * n..(c + 1) * 4 * n]);
    let mut rays = vec![Ray::new(Vec3::ZERO, Vec3::ZERO, 0.0, 0.0); n];
    let setters: [fn(&mut Ray, f32); 8] = [
        |r, x| r.org.x = x,
        |r, x| r.org.y = x,
        |r, x| r.org.z = x,
        |r, x| r.dir.x = x,
        |r, x| r.dir.y = x,
        |r, x| r.dir.z = x,
        |r, x| r.tmin = x,
        |r, x| r.tmax = x,
    ];
    for (c, set) in setters.into_iter().enumerate() {
        for (r, x) in rays.iter_mut().zip(col(c)) {
            set(r, x);
        }
    }
    Ok(RaySet { kind, rays })
}

/// Decode the bytes of a hit file; `path` names it in errors.
pub fn hits_from_bytes(bytes: &[u8], path: &Path) -> Result<Vec<Hit>> {
    let n = check_header(path, bytes, &HITS_MAGIC, HITS_HEADER, 16, "hit")?;
    let body = &bytes[HITS_HEADER..];
    let col = |c: usize| &body[c * 4 * n..(c + 1) * 4 * n];
    let hits = f32s(col(0))
        .zip(u32s(col(1)))
        .zip(f32s(col(2)).zip(f32s(col(3))))
        .map(|((t, prim), (u, v))| Hit { t, prim, u, v })
        .collect();
    Ok(hits)
}

/// Decode the bytes of an occlusion file; `path` names it in errors. A byte
/// other than 0 or 1 is an error.
pub fn occl_from_bytes(bytes: &[u8], path: &Path) -> Result<Vec<bool>> {
    check_header(path, bytes, &OCCL_MAGIC, OCCL_HEADER, 1, "occlusion")?;
    let body = &bytes[OCCL_HEADER..];
    if let Some(i) = body.iter().position(|&b| b > 1) {
        return Err(Error::format(
            path,
            format!("entry {i} is {}, expected 0 or 1", body[i]),
        ));
    }
    Ok(body.iter().map(|&b| b == 1).collect())
}

/// Read a ray file.
pub fn read_rays(path: &Path) -> Result<RaySet> {
    rays_from_bytes(&read_all(path)?, path)
}

/// Read a hit file.
pub fn read_hits(path: &Path) -> Result<Vec<Hit>> {
    hits_from_bytes(&read_all(path)?, path)
}

/// Read an occlusion file.
pub fn read_occl(path: &Path) -> Result<Vec<bool>> {
    occl_from_bytes(&read_all(path)?, path)
}

/// Read a hit or an occlusion file, whichever its magic says.
pub fn read_answer(path: &Path) -> Result<Answer> {
    let bytes = read_all(path)?;
    match bytes.get(..8) {
        Some(m) if m == HITS_MAGIC => Ok(Answer::Hits(hits_from_bytes(&bytes, path)?)),
        Some(m) if m == OCCL_MAGIC => Ok(Answer::Occl(occl_from_bytes(&bytes, path)?)),
        Some(m) if m == RAYS_MAGIC => Err(Error::format(
            path,
            "this is a ray file (magic \"RTRAYS01\"), not an answer file",
        )),
        Some(m) => Err(Error::format(
            path,
            format!(
                "wrong magic: found {}, expected {} or {}",
                magic_name(m),
                magic_name(&HITS_MAGIC),
                magic_name(&OCCL_MAGIC)
            ),
        )),
        None => Err(Error::format(
            path,
            format!(
                "truncated header: the file has {} bytes, an answer file has a 16-byte header",
                bytes.len()
            ),
        )),
    }
}

// ---------------------------------------------------------------- writing

#[inline]
fn put_col<T: Copy>(dst: &mut [u8], src: &[T], f: impl Fn(T) -> [u8; 4]) {
    for (c, &x) in dst.chunks_exact_mut(4).zip(src) {
        c.copy_from_slice(&f(x));
    }
}

/// Encode a ray set as the bytes of a ray file.
pub fn rays_to_bytes(set: &RaySet) -> Vec<u8> {
    let n = set.rays.len();
    let mut out = vec![0u8; RAYS_HEADER + 32 * n];
    out[..8].copy_from_slice(&RAYS_MAGIC);
    out[8..16].copy_from_slice(&(n as u64).to_le_bytes());
    out[16..20].copy_from_slice(&(set.kind as u32).to_le_bytes());
    let getters: [fn(&Ray) -> f32; 8] = [
        |r| r.org.x,
        |r| r.org.y,
        |r| r.org.z,
        |r| r.dir.x,
        |r| r.dir.y,
        |r| r.dir.z,
        |r| r.tmin,
        |r| r.tmax,
    ];
    for (col, get) in out[RAYS_HEADER..]
        .chunks_exact_mut(4 * n.max(1))
        .zip(getters)
    {
        put_col(col, &set.rays, |r: Ray| get(&r).to_le_bytes());
    }
    out
}

/// Encode hits as the bytes of a hit file.
pub fn hits_to_bytes(hits: &[Hit]) -> Vec<u8> {
    let n = hits.len();
    let mut out = vec![0u8; HITS_HEADER + 16 * n];
    out[..8].copy_from_slice(&HITS_MAGIC);
    out[8..16].copy_from_slice(&(n as u64).to_le_bytes());
    let body = &mut out[HITS_HEADER..];
    let (t, rest) = body.split_at_mut(4 * n);
    let (prim, rest) = rest.split_at_mut(4 * n);
    let (u, v) = rest.split_at_mut(4 * n);
    put_col(t, hits, |h: Hit| h.t.to_le_bytes());
    put_col(prim, hits, |h: Hit| h.prim.to_le_bytes());
    put_col(u, hits, |h: Hit| h.u.to_le_bytes());
    put_col(v, hits, |h: Hit| h.v.to_le_bytes());
    out
}

/// Encode occlusion answers as the bytes of an occlusion file.
pub fn occl_to_bytes(occl: &[bool]) -> Vec<u8> {
    let mut out = Vec::with_capacity(OCCL_HEADER + occl.len());
    out.extend_from_slice(&OCCL_MAGIC);
    out.extend_from_slice(&(occl.len() as u64).to_le_bytes());
    out.extend(occl.iter().map(|&b| b as u8));
    out
}

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_file_atomic(path, |w| w.write_all(bytes))
}

/// Write a ray file.
pub fn write_rays(path: &Path, set: &RaySet) -> Result<()> {
    write_bytes(path, &rays_to_bytes(set))
}

/// Write a hit file.
pub fn write_hits(path: &Path, hits: &[Hit]) -> Result<()> {
    write_bytes(path, &hits_to_bytes(hits))
}

/// Write an occlusion file.
pub fn write_occl(path: &Path, occl: &[bool]) -> Result<()> {
    write_bytes(path, &occl_to_bytes(occl))
}

/// Write an answer as a hit or occlusion file.
pub fn write_answer(path: &Path, answer: &Answer) -> Result<()> {
    match answer {
        Answer::Hits(h) => write_hits(path, h),
        Answer::Occl(o) => write_occl(path, o),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::io;

    /// A hit at `t` on `prim` (the tests' fixture, shared with io::compare's).
    pub(crate) fn hit(t: f32, prim: u32) -> Hit {
        Hit {
            t,
            prim,
            u: 0.25,
            v: 0.5,
        }
    }

    fn sample_rays(n: usize) -> RaySet {
        let rays = (0..n)
            .map(|i| {
                let f = i as f32;
                Ray::new(
                    Vec3::new(f, -f, 0.5 * f),
                    Vec3::new(1.0, f.sin(), -2.0),
                    0.001 * f,
                    if i % 3 == 0 { f32::INFINITY } else { 10.0 + f },
                )
            })
            .collect();
        RaySet::new(RayKind::Occlusion, rays)
    }

    #[test]
    fn ray_bytes_layout_and_round_trip() {
        let set = sample_rays(5);
        let b = rays_to_bytes(&set);
        assert_eq!(b.len(), 24 + 32 * 5);
        assert_eq!(&b[..8], b"RTRAYS01");
        assert_eq!(u64::from_le_bytes(b[8..16].try_into().unwrap()), 5);
        assert_eq!(u32::from_le_bytes(b[16..20].try_into().unwrap()), 1);
        // dx of ray 2 is at 24 + 3*4n + 2*4.
        let off = 24 + 3 * 20 + 8;
        assert_eq!(f32::from_le_bytes(b[off..off + 4].try_into().unwrap()), 1.0);
        // tmax of ray 0 is +inf.
        let off = 24 + 7 * 20;
        assert_eq!(
            f32::from_le_bytes(b[off..off + 4].try_into().unwrap()),
            f32::INFINITY
        );
        assert_eq!(rays_from_bytes(&b, Path::new("x")).unwrap(), set);
        let empty = RaySet::new(RayKind::Closest, vec![]);
        let b = rays_to_bytes(&empty);
        assert_eq!(b.len(), 24);
        assert_eq!(rays_from_bytes(&b, Path::new("x")).unwrap(), empty);
    }

    #[test]
    fn hit_and_occl_bytes() {
        let hits = vec![hit(1.5, 7), Hit::MISS, hit(0.0, 0)];
        let b = hits_to_bytes(&hits);
        assert_eq!(b.len(), 16 + 16 * 3);
        assert_eq!(
            u32::from_le_bytes(b[16 + 12 + 4..16 + 12 + 8].try_into().unwrap()),
            u32::MAX
        );
        assert_eq!(hits_from_bytes(&b, Path::new("x")).unwrap(), hits);
        let occl = vec![true, false, false, true];
        let b = occl_to_bytes(&occl);
        assert_eq!(&b[16..], &[1, 0, 0, 1]);
        assert_eq!(occl_from_bytes(&b, Path::new("x")).unwrap(), occl);
        let mut bad = b.clone();
        bad[17] = 2;
        let e = occl_from_bytes(&bad, Path::new("x.occl"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.occl") && e.contains("entry 1"), "{e}");
    }

    #[test]
    fn malformed_headers() {
        let p = Path::new("bad.rays");
        let good = rays_to_bytes(&sample_rays(3));
        let e = rays_from_bytes(&good[..20], p).unwrap_err().to_string();
        assert!(e.contains("bad.rays") && e.contains("truncated"), "{e}");
        let e = rays_from_bytes(&good[..5], p).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let e = rays_from_bytes(&good[..good.len() - 1], p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("size mismatch") && e.contains("119") && e.contains("120"),
            "{e}"
        );
        let mut w = good.clone();
        w[..8].copy_from_slice(b"RTHITS01");
        let e = rays_from_bytes(&w, p).unwrap_err().to_string();
        assert!(e.contains("RTHITS01") && e.contains("RTRAYS01"), "{e}");
        let mut k = good.clone();
        k[16] = 7;
        let e = rays_from_bytes(&k, p).unwrap_err().to_string();
        assert!(e.contains("unknown ray kind 7"), "{e}");
        let mut r = good.clone();
        r[20] = 9;
        assert!(rays_from_bytes(&r, p).is_ok());
        let mut huge = good.clone();
        huge[8..16].copy_from_slice(&u64::MAX.to_le_bytes());
        let e = rays_from_bytes(&huge, p).unwrap_err().to_string();
        assert!(e.contains("size mismatch"), "{e}");
    }

    #[test]
    fn atomic_write_failure_keeps_old_file() {
        let dir = std::env::temp_dir().join(format!("strahl-rays-unit-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("keep.occl");
        write_occl(&p, &[true, false]).unwrap();
        let before = fs::read(&p).unwrap();
        let e = write_file_atomic(&p, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("injected failure"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("keep.occl"), "{e}");
        assert_eq!(fs::read(&p).unwrap(), before);
        let left: Vec<_> = fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1, "temporary file left behind");
        fs::remove_dir_all(&dir).unwrap();
    }
}
