//! Part files (`.strahl`): one shard's share of a render or of a
//! convergence study, merged later by `strahl merge` or `strahl converge
//! --merge`.
//!
//! ```text
//!  "STRAHLPT"           8 bytes, the magic
//!  version              u32 LE (1)
//!  header length H      u32 LE
//!  header               H bytes of UTF-8, lines `key=value\n`
//!                       (`kind` first: what the body holds)
//!  body length B        u64 LE
//!  body                 B bytes (the kind's records, little-endian)
//!  checksum             u64 LE, FNV-1a 64 of every byte before it
//! ```
//!
//! The file ends at the checksum. [`read_part`] checks the magic, the
//! lengths against the file's size (a truncated file names the byte where
//! it ends), the checksum (a corrupt file), and the header's lines; what a
//! body holds is its kind's business ([`crate::io::part::Body`] reads it
//! with byte offsets in its errors). [`check_set`] checks that a set of
//! parts is one whole: equal headers but the shard, every shard of `N`
//! once. Parts are written atomically ([`write_part`]).

use crate::error::{Error, Result};
use crate::io::atomic::write_file_atomic;
use std::path::{Path, PathBuf};

/// The first bytes of a part file.
pub const MAGIC: &[u8; 8] = b"STRAHLPT";
/// The container's version.
pub const VERSION: u32 = 1;
/// The header's size limit (bytes): a header is a few lines.
pub const MAX_HEADER: u32 = 1 << 20;

/// FNV-1a, 64 bits: the checksum of part files and the hash of scene files.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Which shard of how many: the tiles (or jobs) whose index is `k` mod `n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Shard {
    /// This shard, `0..n`.
    pub k: u32,
    /// The number of shards.
    pub n: u32,
}

impl Shard {
    /// The whole: one shard of one.
    pub const ALL: Shard = Shard { k: 0, n: 1 };

    /// Whether item `i` (a tile, a job) is this shard's.
    #[inline]
    pub fn owns(&self, i: u64) -> bool {
        i % self.n as u64 == self.k as u64
    }

    /// Parse `K/N` (`0 <= K < N`).
    pub fn parse(s: &str) -> Result<Shard> {
        let bad = || Error::invalid(format!("--shard {s}: expected K/N with 0 <= K < N"));
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: u32 = k.trim().parse().map_err(|_| bad())?;
        let n: u32 = n.trim().parse().map_err(|_| bad())?;
        if n == 0 || k >= n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl std::str::FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Shard> {
        Shard::parse(s)
    }
}

/// A part file's contents: its header's lines and its body.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// The file it was read from (names it in errors).
    pub path: PathBuf,
    /// `key=value` lines, in the file's order.
    pub header: Vec<(String, String)>,
    /// The body's bytes.
    pub body: Vec<u8>,
    /// The body's offset in the file (for byte offsets in errors).
    pub body_at: u64,
}

impl Part {
    /// The value of header key `key`, or an error naming the file.
    pub fn get(&self, key: &str) -> Result<&str> {
        self.header
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
            .ok_or_else(|| Error::format(&self.path, format!("the header has no '{key}'")))
    }

    /// The value of `key` parsed as `T`.
    pub fn parse<T: std::str::FromStr>(&self, key: &str) -> Result<T> {
        let v = self.get(key)?;
        v.parse().map_err(|_| {
            Error::format(
                &self.path,
                format!("the header's '{key}' is not valid: '{v}'"),
            )
        })
    }

    /// The shard (`shard=K/N`).
    pub fn shard(&self) -> Result<Shard> {
        let v = self.get("shard")?;
        Shard::parse(v).map_err(|_| {
            Error::format(
                &self.path,
                format!("the header's shard '{v}' is not K/N with K < N"),
            )
        })
    }

    /// A reader of the body whose errors name the file and the byte offset.
    pub fn body(&self) -> Body<'_> {
        Body { part: self, pos: 0 }
    }
}

/// Write a part file atomically: the header's lines (keys and values
/// without newlines, keys without `=`) and the body.
pub fn write_part(path: &Path, header: &[(String, String)], body: &[u8]) -> Result<()> {
    let bytes = part_bytes(header, body)?;
    write_file_atomic(path, |w| w.write_all(&bytes))
}

/// The bytes of a part file (see the module docs).
pub fn part_bytes(header: &[(String, String)], body: &[u8]) -> Result<Vec<u8>> {
    let mut text = String::new();
    for (k, v) in header {
        if k.is_empty() || k.contains(['=', '\n']) || v.contains('\n') {
            return Err(Error::invalid(format!(
                "part header line '{k}={v}': keys without '=' and no newlines"
            )));
        }
        text.push_str(k);
        text.push('=');
        text.push_str(v);
        text.push('\n');
    }
    if text.len() > MAX_HEADER as usize {
        return Err(Error::invalid("part header over its size limit"));
    }
    let mut out = Vec::with_capacity(32 + text.len() + body.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
    let sum = fnv1a64(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    Ok(out)
}

/// Read and check a part file (see the module docs); a malformed file is an
/// error naming it and, where it applies, the byte offset.
pub fn read_part(path: &Path) -> Result<Part> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_part(&bytes, path)
}

/// [`read_part`] of bytes in memory; `path` names them in errors.
pub fn parse_part(bytes: &[u8], path: &Path) -> Result<Part> {
    let err = |msg: String| Error::format(path, msg);
    let size = bytes.len() as u64;
    let truncated = |what: &str, at: u64, need: u64| {
        err(format!(
            "truncated part file: {what} at byte {at} needs {need} bytes, the file ends at byte {size}"
        ))
    };
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(err(
            "not a strahl part file (no STRAHLPT magic at byte 0)".into()
        ));
    }
    let u32_at = |at: usize, what: &str| -> Result<u32> {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
            .ok_or_else(|| truncated(what, at as u64, 4))
    };
    let version = u32_at(8, "the version")?;
    if version != VERSION {
        return Err(err(format!(
            "part file version {version} at byte 8 (this strahl reads version {VERSION})"
        )));
    }
    let hlen = u32_at(12, "the header length")?;
    if hlen > MAX_HEADER {
        return Err(err(format!(
            "header length {hlen} at byte 12 is over the limit of {MAX_HEADER}"
        )));
    }
    let h0 = 16usize;
    let h1 = h0 + hlen as usize;
    if bytes.len() < h1 {
        return Err(truncated("the header", h0 as u64, hlen as u64));
    }
    let blen = bytes
        .get(h1..h1 + 8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        .ok_or_else(|| truncated("the body length", h1 as u64, 8))?;
    let b0 = h1 as u64 + 8;
    let end = b0
        .checked_add(blen)
        .and_then(|e| e.checked_add(8))
        .ok_or_else(|| err(format!("body length {blen} at byte {h1} overflows")))?;
    if size < end {
        return Err(truncated("the body and checksum", b0, blen + 8));
    }
    if size > end {
        return Err(err(format!(
            "{} bytes after the checksum (the file should end at byte {end})",
            size - end
        )));
    }
    let c0 = (end - 8) as usize;
    let stored = u64::from_le_bytes(bytes[c0..].try_into().expect("8 bytes"));
    let actual = fnv1a64(&bytes[..c0]);
    if stored != actual {
        return Err(err(format!(
            "corrupt part file: the checksum at byte {c0} is {stored:016x}, the contents give {actual:016x}"
        )));
    }
    let text = std::str::from_utf8(&bytes[h0..h1]).map_err(|e| {
        err(format!(
            "the header is not UTF-8 (at byte {})",
            h0 + e.valid_up_to()
        ))
    })?;
    let mut header = Vec::new();
    let mut at = h0;
    for line in text.split_terminator('\n') {
        let (k, v) = line
            .split_once('=')
            .ok_or_else(|| err(format!("header line at byte {at} has no '=': '{line}'")))?;
        header.push((k.to_string(), v.to_string()));
        at += line.len() + 1;
    }
    Ok(Part {
        path: path.to_path_buf(),
        header,
        body: bytes[b0 as usize..c0].to_vec(),
        body_at: b0,
    })
}

/// Check that `parts` are the shards of one whole: each of kind `kind`,
/// the same header but the shard (keys in `ignore` aside, informational
/// ones such as the scene's path as given), every shard `K` of one `N`
/// exactly once. Returns the parts ordered by `K`. The errors name the
/// files and what is missing, doubled or mismatched.
pub fn check_set<'a>(parts: &'a [Part], kind: &str, ignore: &[&str]) -> Result<Vec<&'a Part>> {
    let Some(first) = parts.first() else {
        return Err(Error::invalid("no part files given"));
    };
    for p in parts {
        let k = p.get("kind")?;
        if k != kind {
            return Err(Error::format(
                &p.path,
                format!("a part of kind '{k}', not '{kind}'"),
            ));
        }
    }
    let n0 = first.shard()?.n;
    let skip = |k: &str| k == "shard" || ignore.contains(&k);
    let keys0: Vec<&(String, String)> = first.header.iter().filter(|l| !skip(&l.0)).collect();
    let mut slots: Vec<Option<&Part>> = vec![None; n0 as usize];
    for p in parts {
        let s = p.shard()?;
        if s.n != n0 {
            return Err(Error::invalid(format!(
                "{} is shard {s} but {} is shard {} of {n0}: the parts are of different splits",
                p.path.display(),
                first.path.display(),
                first.shard()?
            )));
        }
        let keys: Vec<&(String, String)> = p.header.iter().filter(|l| !skip(&l.0)).collect();
        if keys != keys0 {
            let val = |q: &'a Part, k: &str| q.header.iter().find(|l| l.0 == k).map(|l| &l.1);
            let show = |v: Option<&String>| v.map_or("absent".to_string(), |v| format!("'{v}'"));
            let diff = first
                .header
                .iter()
                .chain(&p.header)
                .map(|l| l.0.as_str())
                .filter(|k| !skip(k))
                .find_map(|k| {
                    let (a, b) = (val(first, k), val(p, k));
                    (a != b).then(|| format!("{k} is {} there, {} here", show(a), show(b)))
                })
                .unwrap_or_else(|| "the header's lines differ in order".into());
            return Err(Error::invalid(format!(
                "{} does not belong to the render of {}: {diff}",
                p.path.display(),
                first.path.display()
            )));
        }
        let slot = &mut slots[s.k as usize];
        if let Some(q) = slot {
            return Err(Error::invalid(format!(
                "shard {s} given twice: {} and {}",
                q.path.display(),
                p.path.display()
            )));
        }
        *slot = Some(p);
    }
    let missing: Vec<String> = slots
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_none())
        .map(|(k, _)| format!("{k}/{n0}"))
        .collect();
    if !missing.is_empty() {
        return Err(Error::invalid(format!(
            "{} of {n0} shards missing: {} (have {})",
            missing.len(),
            missing.join(", "),
            parts
                .iter()
                .map(|p| p.path.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(slots.into_iter().map(|p| p.expect("checked")).collect())
}

/// A cursor over a part's body: little-endian numbers, errors naming the
/// file and the byte offset.
pub struct Body<'a> {
    part: &'a Part,
    pos: usize,
}

impl Body<'_> {
    /// Whether every byte was read.
    pub fn done(&self) -> bool {
        self.pos == self.part.body.len()
    }

    /// The file offset of the next byte.
    pub fn offset(&self) -> u64 {
        self.part.body_at + self.pos as u64
    }

    /// An error about the next byte.
    pub fn error(&self, msg: impl std::fmt::Display) -> Error {
        Error::format(
            &self.part.path,
            format!("{msg} (at byte {})", self.offset()),
        )
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize, what: &str) -> Result<&[u8]> {
        let left = self.part.body.len() - self.pos;
        if n > left {
            return Err(self.error(format!(
                "the body ends within {what}: {n} bytes needed, {left} left"
            )));
        }
        let s = &self.part.body[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// The next u32.
    pub fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(
            self.take(4, what)?.try_into().expect("4 bytes"),
        ))
    }

    /// The next u64.
    pub fn u64(&mut self, what: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(
            self.take(8, what)?.try_into().expect("8 bytes"),
        ))
    }

    /// The next f64.
    pub fn f64(&mut self, what: &str) -> Result<f64> {
        Ok(f64::from_bits(self.u64(what)?))
    }

    /// The next `n` f32 values.
    pub fn f32s(&mut self, n: usize, what: &str) -> Result<Vec<f32>> {
        let bytes = self.take(n.saturating_mul(4), what)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hdr(k: u32, n: u32) -> Vec<(String, String)> {
        vec![
            ("kind".into(), "test".into()),
            ("spp".into(), "4".into()),
            ("shard".into(), format!("{k}/{n}")),
        ]
    }

    #[test]
    fn round_trip_and_damage() {
        let p = Path::new("t.strahl");
        let b = part_bytes(&hdr(1, 3), &[1, 2, 3, 4, 5]).unwrap();
        let part = parse_part(&b, p).unwrap();
        assert_eq!(part.get("spp").unwrap(), "4");
        assert_eq!(part.shard().unwrap(), Shard { k: 1, n: 3 });
        assert_eq!(part.body, vec![1, 2, 3, 4, 5]);
        for cut in 0..b.len() {
            assert!(parse_part(&b[..cut], p).is_err(), "cut at {cut}");
        }
        for i in 0..b.len() {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert!(parse_part(&c, p).is_err(), "flip at {i}");
        }
    }

    #[test]
    fn sets() {
        let p = |k, n| parse_part(&part_bytes(&hdr(k, n), &[]).unwrap(), Path::new("x")).unwrap();
        assert!(check_set(&[p(0, 2), p(1, 2)], "test", &[]).is_ok());
        let e = check_set(&[p(0, 3), p(2, 3)], "test", &[]).unwrap_err();
        assert!(e.to_string().contains("missing: 1/3"), "{e}");
        let e = check_set(&[p(0, 2), p(0, 2)], "test", &[]).unwrap_err();
        assert!(e.to_string().contains("twice"), "{e}");
        assert!(Shard::parse("2/2").is_err());
        assert!(Shard::parse("0/0").is_err());
        assert_eq!(Shard::parse("3/7").unwrap(), Shard { k: 3, n: 7 });
    }
}
