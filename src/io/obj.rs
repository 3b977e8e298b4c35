//! Wavefront OBJ meshes, numbered exactly as the benchmark protocol says, and
//! the optional `.view` file beside a mesh.
//!
//! The parser is our own, not `tobj`: `tobj` cannot report the line of a bad
//! statement, and the protocol's numbering (triangles in the order of the `f`
//! lines, polygons fan-triangulated) must be exact. It is a buffered streaming
//! line parser that reuses one line buffer, so that the 3.5M-triangle crown
//! loads in seconds.
//!
//! What it reads:
//! - `v x y z [w]` (up to four more numbers, `w` or vertex colours, are
//!   checked to be numbers and ignored); a NaN or infinite `x`, `y` or `z` is
//!   an error.
//! - `f` with tokens `a`, `a/b`, `a//c` or `a/b/c`; negative indices count back
//!   from the last vertex read so far; index 0 and indices past the vertices
//!   read so far are errors. A face with k >= 3 vertices becomes the fan
//!   (v0, v1, v2), (v0, v2, v3), ... in consecutive triangle numbers; texture
//!   and normal indices are checked to be integers and otherwise ignored.
//! - A `#` after a `v` or `f` statement starts a comment.
//! - Every other statement of the OBJ specification (`vt`, `vn`, `vp`, `o`,
//!   `g`, `s`, `usemtl`, `mtllib`, `l`, `p`, the free-form curve and surface
//!   statements, ...), comments and blank lines are skipped. A statement that
//!   is not in the specification is an error (it is more likely a damaged file
//!   than an extension).
//!
//! Files ending in `.gz`, or starting with the gzip magic, are decompressed
//! on the fly (multi-member gzip is fine). Line continuations (`\` at the end
//! of a line) are not supported.

use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::io::raysets::View;
use flate2::bufread::MultiGzDecoder;
use glam::Vec3;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

/// Read buffer size for the file and for the decompressed stream.
const BUF_SIZE: usize = 1 << 20;

/// Statements of the OBJ specification that do not contribute triangles.
const IGNORED: &[&[u8]] = &[
    b"vt",
    b"vn",
    b"vp",
    b"o",
    b"g",
    b"s",
    b"mg",
    b"usemtl",
    b"mtllib",
    b"usemap",
    b"maplib",
    b"l",
    b"p",
    b"cstype",
    b"deg",
    b"bmat",
    b"step",
    b"curv",
    b"curv2",
    b"surf",
    b"parm",
    b"trim",
    b"hole",
    b"scrv",
    b"sp",
    b"end",
    b"con",
    b"lod",
    b"bevel",
    b"c_interp",
    b"d_interp",
    b"shadow_obj",
    b"trace_obj",
    b"ctech",
    b"stech",
];

/// Load an OBJ mesh (`.obj`, or gzip-compressed `.obj.gz`).
///
/// Errors: a missing or unreadable file is [`Error::Io`]; a bad line is
/// [`Error::Parse`] with its line number; a file without triangles is
/// [`Error::Format`].
pub fn load_obj(path: &Path) -> Result<TriangleMesh> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = BufReader::with_capacity(BUF_SIZE, file);
    let magic = reader.fill_buf().map_err(|e| Error::io(path, e))?;
    let gz_magic = magic.len() >= 2 && magic[0] == 0x1f && magic[1] == 0x8b;
    if gz_magic || has_gz_extension(path) {
        let dec = BufReader::with_capacity(BUF_SIZE, MultiGzDecoder::new(reader));
        parse_obj(dec, path)
    } else {
        parse_obj(reader, path)
    }
}

/// Load an OBJ mesh and its optional view file ([`view_path`]); a missing view
/// file gives [`View::default`]. The camera the view and the mesh define is
/// checked ([`crate::io::raysets::check_view`]).
pub fn load_obj_with_view(path: &Path) -> Result<(TriangleMesh, View)> {
    let mesh = load_obj(path)?;
    let vp = view_path(path);
    let view = if vp.is_file() {
        read_view(&vp)?
    } else {
        View::default()
    };
    if let Err(e) = crate::io::raysets::check_view(&mesh, &view) {
        let msg = match e {
            Error::Invalid(msg) => msg,
            other => other.to_string(),
        };
        let named = if vp.is_file() { vp.as_path() } else { path };
        return Err(Error::format(named, msg));
    }
    Ok((mesh, view))
}

fn has_gz_extension(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// The view file of a mesh: `NAME.view` for `NAME.obj` or `NAME.obj.gz`
/// (extensions compared case-insensitively); for any other name, the name
/// with its last extension replaced by `view`.
pub fn view_path(obj: &Path) -> PathBuf {
    let name = obj
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = name.to_ascii_lowercase();
    for suffix in [".obj.gz", ".obj"] {
        if lower.len() > suffix.len() && lower.ends_with(suffix) {
            let stem = &name[..name.len() - suffix.len()];
            return obj.with_file_name(format!("{stem}.view"));
        }
    }
    obj.with_extension("view")
}

/// Read a view file: lines `eye x y z`, `look_at x y z`, `light x y z`, each
/// at most once and each optional; `#` starts a comment.
pub fn read_view(path: &Path) -> Result<View> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_view(&text, path)
}

/// Parse the text of a view file; `path` is used in error messages.
pub fn parse_view(text: &str, path: &Path) -> Result<View> {
    let mut view = View::default();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.split('#').next().unwrap_or("");
        let mut tok = line.split_ascii_whitespace();
        let Some(key) = tok.next() else { continue };
        let slot = match key {
            "eye" => &mut view.eye,
            "look_at" => &mut view.look_at,
            "light" => &mut view.light,
            _ => {
                return Err(Error::parse(
                    path,
                    line_no,
                    format!("unknown view statement `{key}` (expected eye, look_at or light)"),
                ));
            }
        };
        if slot.is_some() {
            return Err(Error::parse(path, line_no, format!("`{key}` given twice")));
        }
        let mut xyz = [0f32; 3];
        let mut count = 0;
        for t in tok {
            if count == 3 {
                return Err(Error::parse(
                    path,
                    line_no,
                    format!("`{key}` takes 3 numbers, found more"),
                ));
            }
            xyz[count] = parse_coord(t).map_err(|m| Error::parse(path, line_no, m))?;
            count += 1;
        }
        if count != 3 {
            return Err(Error::parse(
                path,
                line_no,
                format!("`{key}` takes 3 numbers, found {count}"),
            ));
        }
        *slot = Some(Vec3::from_array(xyz));
    }
    Ok(view)
}

/// A finite f32, or a message saying what is wrong with the token.
fn parse_coord(t: &str) -> std::result::Result<f32, String> {
    match t.parse::<f32>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(x) if x.is_nan() => Err(format!("coordinate `{t}` is NaN")),
        Ok(_) => Err(format!(
            "coordinate `{t}` is infinite (or outside the f32 range)"
        )),
        Err(_) => Err(format!("bad number `{t}`")),
    }
}

/// Parse OBJ text from a reader; `path` names the source in error messages.
pub fn parse_obj<R: BufRead>(mut reader: R, path: &Path) -> Result<TriangleMesh> {
    let mut positions: Vec<Vec3> = Vec::new();
    let mut indices: Vec<[u32; 3]> = Vec::new();
    let mut buf: Vec<u8> = Vec::with_capacity(256);
    let mut face: Vec<u32> = Vec::with_capacity(16);
    let mut line_no = 0usize;
    loop {
        buf.clear();
        let n = reader
            .read_until(b'\n', &mut buf)
            .map_err(|e| Error::io(path, e))?;
        if n == 0 {
            break;
        }
        line_no += 1;
        let bytes = buf.trim_ascii_start();
        // The keyword: bytes up to the first ASCII whitespace.
        let kw_end = bytes
            .iter()
            .position(|b| b.is_ascii_whitespace())
            .unwrap_or(bytes.len());
        let kw = &bytes[..kw_end];
        // The rest of the line, without a trailing `# comment`.
        let rest = &bytes[kw_end..];
        let rest = &rest[..rest.iter().position(|&b| b == b'#').unwrap_or(rest.len())];
        match kw {
            b"v" => {
                let line = as_str(rest, path, line_no)?;
                let p = parse_vertex(line).map_err(|m| Error::parse(path, line_no, m))?;
                positions.push(p);
            }
            b"f" => {
                let line = as_str(rest, path, line_no)?;
                face.clear();
                for t in line.split_ascii_whitespace() {
                    let i = parse_face_token(t, positions.len())
                        .map_err(|m| Error::parse(path, line_no, m))?;
                    face.push(i);
                }
                if face.len() < 3 {
                    return Err(Error::parse(
                        path,
                        line_no,
                        format!("face has {} vertices, needs at least 3", face.len()),
                    ));
                }
                let v0 = face[0];
                for w in face[1..].windows(2) {
                    indices.push([v0, w[0], w[1]]);
                }
            }
            b"" => {}
            _ if kw[0] == b'#' => {}
            _ if IGNORED.contains(&kw) => {}
            _ => {
                return Err(Error::parse(
                    path,
                    line_no,
                    format!(
                        "unknown OBJ statement `{}`",
                        String::from_utf8_lossy(kw).escape_debug()
                    ),
                ));
            }
        }
    }
    if indices.is_empty() {
        return Err(Error::format(
            path,
            format!(
                "no triangles in the file ({} vertices, {line_no} lines)",
                positions.len()
            ),
        ));
    }
    positions.shrink_to_fit();
    indices.shrink_to_fit();
    Ok(TriangleMesh::new(positions, indices))
}

fn as_str<'a>(b: &'a [u8], path: &Path, line_no: usize) -> Result<&'a str> {
    std::str::from_utf8(b).map_err(|_| Error::parse(path, line_no, "line is not valid UTF-8"))
}

/// The numbers after `v`: x y z, then up to four more numbers (w, or a
/// colour) that are checked and ignored.
fn parse_vertex(line: &str) -> std::result::Result<Vec3, String> {
    let mut xyz = [0f32; 3];
    let mut count = 0usize;
    for t in line.split_ascii_whitespace() {
        if count < 3 {
            xyz[count] = parse_coord(t)?;
        } else if t.parse::<f32>().is_err() {
            return Err(format!("bad number `{t}`"));
        }
        count += 1;
    }
    if !(3..=7).contains(&count) {
        return Err(format!(
            "vertex has {count} numbers, expected x y z [w] (3 to 7 numbers)"
        ));
    }
    Ok(Vec3::from_array(xyz))
}

/// One face token `a`, `a/b`, `a//c` or `a/b/c`: the 0-based vertex index,
/// given that `nv` vertices have been read so far.
fn parse_face_token(t: &str, nv: usize) -> std::result::Result<u32, String> {
    let mut parts = t.split('/');
    let v = parts.next().unwrap_or("");
    let mut extra = 0;
    for p in parts {
        extra += 1;
        if extra > 2 || (!p.is_empty() && p.parse::<i64>().is_err()) {
            return Err(format!(
                "bad face vertex `{t}` (expected a, a/b, a//c or a/b/c)"
            ));
        }
    }
    let Ok(i) = v.parse::<i64>() else {
        return Err(format!(
            "bad face vertex `{t}` (expected a, a/b, a//c or a/b/c)"
        ));
    };
    let resolved = if i > 0 {
        (i as u64 <= nv as u64).then(|| i - 1)
    } else if i < 0 {
        let r = nv as i64 + i;
        (r >= 0).then_some(r)
    } else {
        return Err("vertex index 0 in a face (OBJ indices start at 1)".to_string());
    };
    match resolved {
        Some(r) if r < u32::MAX as i64 => Ok(r as u32),
        Some(_) => Err(format!("vertex index {i} does not fit in 32 bits")),
        None => Err(format!(
            "vertex index {i} out of range: {nv} vertices defined so far"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<TriangleMesh> {
        parse_obj(s.as_bytes(), Path::new("mem.obj"))
    }

    fn err(s: &str) -> String {
        match parse(s) {
            Ok(m) => panic!("expected an error, got {} triangles", m.len()),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn triangle_and_fan() {
        let m =
            parse("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 2 0\nf 1 2 3\nf 1 2 3 4 5\n").unwrap();
        assert_eq!(m.positions.len(), 5);
        assert_eq!(m.indices, vec![[0, 1, 2], [0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    }

    #[test]
    fn tokens_and_negative_indices() {
        let m = parse(
            "# c\r\nv 0 0 0\r\nv 1 0 0 1.0\r\nv 1 1 0\r\nvt 0 0\r\nvn 0 0 1\r\n\
             o a\r\ng b\r\ns off\r\nusemtl m\r\nf 1/1 2/1/1 3//1\r\nv 5 5 5\r\nf -4 -3 -1\r\n",
        )
        .unwrap();
        assert_eq!(m.indices, vec![[0, 1, 2], [0, 1, 3]]);
        assert_eq!(m.positions[3], Vec3::splat(5.0));
        let m = parse("v 0 0 0 # a\nv 1 0 0\nv 0 1 0#b\nf 1 2 3 # c\n").unwrap();
        assert_eq!(m.indices, vec![[0, 1, 2]]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = err("v 0 0 0\nv 1 x 0\n");
        assert!(e.starts_with("mem.obj:2:"), "{e}");
        assert!(e.contains("`x`"), "{e}");
        let e = err("v 0 0 0\nv 1 0 0\nf 1 2\n");
        assert!(e.contains(":3:") && e.contains("2 vertices"), "{e}");
        let e = err("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 4\n");
        assert!(
            e.contains(":4:") && e.contains("4") && e.contains("3 vertices"),
            "{e}"
        );
        let e = err("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 0 1 2\n");
        assert!(e.contains(":4:") && e.contains("index 0"), "{e}");
        let e = err("v 0 0 0\nv 1 0 0\nv 1 1 0\nf -4 1 2\n");
        assert!(e.contains(":4:") && e.contains("-4"), "{e}");
        let e = err("v nan 0 0\n");
        assert!(e.contains(":1:") && e.contains("NaN"), "{e}");
        let e = err("v 0 inf 0\n");
        assert!(e.contains(":1:") && e.contains("infinite"), "{e}");
        let e = err("v 0 0 1e39\n");
        assert!(e.contains(":1:") && e.contains("infinite"), "{e}");
        let e = err("v 0 0\n");
        assert!(e.contains(":1:") && e.contains("2 numbers"), "{e}");
        let e = err("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1/2/3/4 2 3\n");
        assert!(e.contains(":4:") && e.contains("1/2/3/4"), "{e}");
        let e = err("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1/x 2 3\n");
        assert!(e.contains(":4:"), "{e}");
        let e = err("v 0 0 0\nbogus 1\n");
        assert!(e.contains(":2:") && e.contains("bogus"), "{e}");
        let e = err("# nothing\nv 0 0 0\n");
        assert!(e.contains("mem.obj") && e.contains("no triangles"), "{e}");
        let e = err("");
        assert!(e.contains("no triangles"), "{e}");
    }

    #[test]
    fn non_utf8_comment_is_fine() {
        let mut bytes = b"# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3".to_vec();
        bytes.push(b'\n');
        let m = parse_obj(&bytes[..], Path::new("x.obj")).unwrap();
        assert_eq!(m.len(), 1);
    }

    #[test]
    fn view_parsing() {
        let p = Path::new("a.view");
        let v = parse_view("# cam\neye 1 2 3\n\nlight 0 5 0 # top\n", p).unwrap();
        assert_eq!(v.eye, Some(Vec3::new(1.0, 2.0, 3.0)));
        assert_eq!(v.look_at, None);
        assert_eq!(v.light, Some(Vec3::new(0.0, 5.0, 0.0)));
        for (text, line) in [
            ("eye 1 2\n", 1),
            ("\neye 1 2 3 4\n", 2),
            ("eye 1 2 3\neye 1 2 3\n", 2),
            ("lamp 1 2 3\n", 1),
            ("look_at 1 y 3\n", 1),
            ("light 1 nan 3\n", 1),
        ] {
            let e = parse_view(text, p).unwrap_err().to_string();
            assert!(e.starts_with(&format!("a.view:{line}:")), "{text:?}: {e}");
        }
    }

    #[test]
    fn view_paths() {
        assert_eq!(view_path(Path::new("d/a.obj")), Path::new("d/a.view"));
        assert_eq!(view_path(Path::new("d/a.obj.gz")), Path::new("d/a.view"));
        assert_eq!(view_path(Path::new("d/A.OBJ")), Path::new("d/A.view"));
        assert_eq!(view_path(Path::new("d/a.mesh")), Path::new("d/a.view"));
    }
}
