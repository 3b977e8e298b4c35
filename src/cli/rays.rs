//! `strahl rays`: write the four standard ray sets of a mesh.

use super::check_res;
use crate::Result;
use crate::accel::BuildOptions;
use crate::accel::registry::{AccelKind, Engine, TriKind};
use crate::io::raysets::{DEFAULT_RESOLUTION, write_standard_sets};
use crate::measure::bench::make_sets;
use crate::measure::machine::threads_or_all;
use crate::measure::mesh::load_mesh;
use crate::trace::driver::with_threads;
use clap::Args;
use std::path::PathBuf;

/// `strahl rays`.
#[derive(Args, Debug)]
pub struct RaysArgs {
    /// Mesh: an OBJ file, builtin:NAME or builtin:FAMILY:SIZE.
    pub mesh: String,
    /// Output directory; files are NAME.primary.rays, NAME.shadow.rays, ...
    #[arg(short, long)]
    pub out: PathBuf,
    /// Resolution of the primary set.
    #[arg(long, default_value_t = DEFAULT_RESOLUTION)]
    pub res: usize,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

/// Run `strahl rays`.
pub fn run(a: RaysArgs) -> Result<i32> {
    check_res(a.res)?;
    let spec = load_mesh(&a.mesh)?;
    with_threads(threads_or_all(a.threads), || -> Result<i32> {
        let engine = Engine::build(
            &spec.mesh,
            AccelKind::Bvh4,
            TriKind::Watertight,
            &BuildOptions::default(),
        )?;
        let sets = make_sets(&engine, &spec.view, a.res);
        write_standard_sets(&a.out, &spec.name, &sets)?;
        for (name, set) in sets.iter() {
            println!(
                "{}: {} rays",
                a.out.join(format!("{}.{name}.rays", spec.name)).display(),
                set.len()
            );
        }
        Ok(0)
    })?
}
