//! Mesh specs: the one parser of the mesh names the measuring commands take.
//!
//! A mesh is named by
//!
//! - `builtin:NAME`: a built-in procedural mesh (`icosphere`, `soup`,
//!   `terrain`, `degenerate`, `quads`, `box`; see
//!   [`crate::geometry::procedural::NAMES`]);
//! - `builtin:FAMILY:SIZE`: a procedural mesh of a chosen size,
//!   `icosphere:S` (S subdivisions, 20·4^S triangles), `terrain:N` (N x N
//!   vertices, 2(N-1)² triangles) or `soup:N` (N triangles);
//! - anything else: an OBJ file (`.obj`, `.obj.gz`), with its `.view` file
//!   if there is one, relative to the current directory.
//!
//! `strahl bench`, `rays`, `trace` and the perf suite all read names with
//! [`MeshSource::parse`] and load them with [`load_mesh`] (the suite with
//! [`load_if_present`], which skips a missing file instead of failing).

use crate::geometry::TriangleMesh;
use crate::geometry::procedural as p;
use crate::io::raysets::View;
use crate::measure::time;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// A loaded mesh with its name, its view and how long loading took.
pub struct MeshSpec {
    /// The name results are labelled with: the built-in's name
    /// (`terrain`, `icosphere:5`), or the OBJ file's name without `.obj`
    /// and `.gz`.
    pub name: String,
    /// The triangles.
    pub mesh: TriangleMesh,
    /// The camera of the primary set (the `.view` file's, else the default).
    pub view: View,
    /// Seconds spent loading (or generating) the mesh.
    pub load_secs: f64,
}

/// The built-in mesh of `strahl bench` with no mesh given.
pub const DEFAULT_MESH: &str = "builtin:terrain";

/// The procedural families of `builtin:FAMILY:SIZE`.
pub const SIZED_FAMILIES: &[&str] = &["icosphere", "terrain", "soup"];

/// Where a mesh comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MeshSource {
    /// `builtin:NAME`: a built-in mesh of `strahl bench`.
    Builtin(String),
    /// `builtin:FAMILY:SIZE`: a procedural mesh of a chosen size:
    /// `icosphere:S` (S subdivisions, 20·4^S triangles), `terrain:N`
    /// (N x N vertices, 2(N-1)² triangles), `soup:N` (N triangles).
    Sized {
        /// One of [`SIZED_FAMILIES`].
        family: String,
        /// Subdivisions (icosphere), vertices per side (terrain) or
        /// triangles (soup).
        size: usize,
    },
    /// An OBJ file, relative to the current directory.
    File(PathBuf),
}

impl MeshSource {
    /// Parse a mesh name; the message says what is wrong.
    pub fn parse(spec: &str) -> std::result::Result<MeshSource, String> {
        let Some(rest) = spec.strip_prefix("builtin:") else {
            if spec.trim().is_empty() {
                return Err("empty mesh name".into());
            }
            return Ok(MeshSource::File(spec.into()));
        };
        let Some((family, size)) = rest.split_once(':') else {
            if !p::NAMES.contains(&rest) {
                return Err(format!(
                    "unknown built-in mesh '{rest}' (known: {})",
                    p::NAMES.join(", ")
                ));
            }
            return Ok(MeshSource::Builtin(rest.into()));
        };
        let size: usize = size
            .parse()
            .map_err(|_| format!("'{spec}': size '{size}' is not a whole number"))?;
        let (lo, hi) = match family {
            "icosphere" => (0, p::MAX_ICOSPHERE_SUBDIVISIONS as usize),
            "terrain" => (2, p::MAX_TERRAIN),
            "soup" => (1, p::MAX_SOUP),
            _ => {
                return Err(format!(
                    "'{spec}': sized built-in meshes are {} (e.g. builtin:icosphere:5)",
                    SIZED_FAMILIES.join(", ")
                ));
            }
        };
        if !(lo..=hi).contains(&size) {
            return Err(format!("'{spec}': size {size} is not in {lo}..={hi}"));
        }
        Ok(MeshSource::Sized {
            family: family.into(),
            size,
        })
    }

    /// The family a growth line belongs to: the generator's name, or `real`
    /// for OBJ files.
    pub fn family(&self) -> String {
        match self {
            MeshSource::Builtin(n) => n.clone(),
            MeshSource::Sized { family, .. } => family.clone(),
            MeshSource::File(_) => "real".into(),
        }
    }

    /// Load (or generate) the mesh; a missing file is an error.
    pub fn load(&self) -> Result<MeshSpec> {
        match self {
            MeshSource::Builtin(name) => {
                let (mesh, secs) = time(|| p::by_name(name));
                let mesh = mesh.ok_or_else(|| {
                    Error::invalid(format!(
                        "unknown built-in mesh '{name}' (known: {})",
                        p::NAMES.join(", ")
                    ))
                })?;
                Ok(MeshSpec {
                    name: name.clone(),
                    mesh,
                    view: View::default(),
                    load_secs: secs,
                })
            }
            MeshSource::Sized { family, size } => {
                let size = *size;
                let (mesh, secs) = time(|| match family.as_str() {
                    "icosphere" => p::icosphere(size as u32, 1.0),
                    "terrain" => p::terrain(size, 1),
                    _ => p::triangle_soup(size, 1),
                });
                Ok(MeshSpec {
                    name: format!("{family}:{size}"),
                    mesh,
                    view: View::default(),
                    load_secs: secs,
                })
            }
            MeshSource::File(path) => load_obj(path),
        }
    }
}

/// An OBJ file with its view, named after the file.
fn load_obj(path: &Path) -> Result<MeshSpec> {
    let (res, secs) = time(|| crate::io::obj::load_obj_with_view(path));
    let (mesh, view) = res?;
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = file
        .trim_end_matches(".gz")
        .trim_end_matches(".obj")
        .to_string();
    Ok(MeshSpec {
        name,
        mesh,
        view,
        load_secs: secs,
    })
}

/// Load a mesh by name (see the module docs).
pub fn load_mesh(spec: &str) -> Result<MeshSpec> {
    MeshSource::parse(spec).map_err(Error::invalid)?.load()
}

/// A mesh, or why it was skipped.
pub enum Loaded {
    /// The mesh was there.
    Mesh(Box<MeshSpec>),
    /// The OBJ file is not there: the reason, for the skip list.
    Missing(String),
}

/// Load a mesh by name; a missing OBJ file is [`Loaded::Missing`], not an
/// error.
pub fn load_if_present(spec: &str) -> Result<Loaded> {
    let src = MeshSource::parse(spec).map_err(Error::invalid)?;
    if let MeshSource::File(path) = &src
        && !path.exists()
    {
        return Ok(Loaded::Missing(format!("{} is not there", path.display())));
    }
    Ok(Loaded::Mesh(Box::new(src.load()?)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesh_names_parse() {
        assert_eq!(
            MeshSource::parse("builtin:icosphere:3"),
            Ok(MeshSource::Sized {
                family: "icosphere".into(),
                size: 3
            })
        );
        assert_eq!(
            MeshSource::parse("builtin:terrain"),
            Ok(MeshSource::Builtin("terrain".into()))
        );
        assert!(MeshSource::parse("builtin:teapot").is_err());
        assert!(MeshSource::parse("builtin:terrain:1").is_err());
        assert!(MeshSource::parse("builtin:box:3").is_err());
        assert_eq!(
            MeshSource::parse("a/b.obj"),
            Ok(MeshSource::File("a/b.obj".into()))
        );
    }

    #[test]
    fn one_parser_loads_what_bench_and_the_suite_name() {
        // Sized meshes, once only the suite's, load for every command.
        let s = load_mesh("builtin:icosphere:2").unwrap();
        assert_eq!(s.name, "icosphere:2");
        assert_eq!(s.mesh.len(), 20 * 16);
        let s = load_mesh("builtin:terrain").unwrap();
        assert_eq!(s.name, "terrain");
        assert!(!s.mesh.is_empty());
        let e = load_mesh("builtin:teapot").err().unwrap().to_string();
        assert!(e.contains("teapot"), "{e}");
        assert!(load_mesh("no/such/mesh.obj").is_err());
        assert!(matches!(
            load_if_present("no/such/mesh.obj").unwrap(),
            Loaded::Missing(r) if r.contains("no/such/mesh.obj")
        ));
    }
}
