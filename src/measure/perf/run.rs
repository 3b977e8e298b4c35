//! Running a suite: the cases, grouped by mesh (loaded once) and thread
//! count, each timed against the reference in interleaved passes; then the
//! growth ladder ([`super::growth`]).

use super::growth::{GrowthPlan, fits, growth_mesh};
use super::results::{Figure, Machine, Measure, Reference, Results, Skipped};
use super::suite::{Case, Settings, Suite};
use crate::accel::BuildOptions;
use crate::accel::registry::{AccelKind, Engine, TriKind};
use crate::io::rays::RaySet;
use crate::io::raysets::StandardSets;
use crate::measure::bench::{self, Contender, STRAHL_MODES};
use crate::measure::machine::{commit, threads_or_all, utc_now};
use crate::measure::mesh::{Loaded, MeshSource, MeshSpec, load_if_present};
use crate::measure::{cpu_model, isa, time};
use crate::trace::driver::{default_threads, with_threads};
use crate::{Error, Result};

/// What [`run_suite`] runs and prints.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions {
    /// Run the growth ladder.
    pub growth: bool,
    /// A line on stderr per case and mesh.
    pub progress: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            growth: true,
            progress: false,
        }
    }
}

/// How this build references cases.
pub fn reference_description() -> &'static str {
    if cfg!(embree) {
        "embree best mode (single, packet8, packet16, stream)"
    } else {
        "strahl bvh2 single (same triangle test)"
    }
}

impl Machine {
    /// This machine, for `suite`.
    pub fn here(suite: &Suite) -> Machine {
        Machine {
            cpu: cpu_model(),
            isa: isa(),
            cores: default_threads(),
            commit: commit(),
            date: utc_now(),
            suite: suite.path.display().to_string(),
            embree: cfg!(embree),
            reference: reference_description().into(),
            strahl_modes: STRAHL_MODES.iter().map(|s| s.to_string()).collect(),
            threads: threads_or_all(suite.settings.threads),
            passes: suite.settings.passes,
            res: suite.settings.res,
            min_band: suite.settings.min_band,
        }
    }
}

/// Per-pass Mrays/s of a series of pass seconds.
pub(super) fn mrays(rays: usize, secs: &[f64]) -> Vec<f64> {
    secs.iter()
        .map(|&s| rays as f64 / s.max(1e-12) / 1e6)
        .collect()
}

/// The contender (index into `idx`) with the best median Mrays/s.
pub(super) fn best_of(idx: &[usize], secs: &[Vec<f64>], rays: usize) -> usize {
    *idx.iter()
        .max_by(|&&a, &&b| {
            Figure::of(&mrays(rays, &secs[a]))
                .median
                .total_cmp(&Figure::of(&mrays(rays, &secs[b])).median)
        })
        .expect("a non-empty group")
}

/// The timed figures of one contender against one reference contender.
pub(super) struct Against1 {
    /// The contender's Mrays/s.
    pub mrays: Figure,
    /// The reference and its Mrays/s.
    pub reference: Reference,
    /// The per-pass ratios' figure.
    pub ratio: Figure,
    /// The per-pass ratios.
    pub pass_ratios: Vec<f64>,
}

/// The figures of pass times `me` against the reference's `ref_secs`.
pub(super) fn against(
    rays: usize,
    me: &[f64],
    reference: &Contender,
    ref_secs: &[f64],
) -> Against1 {
    let pass_ratios: Vec<f64> = me
        .iter()
        .zip(ref_secs)
        .map(|(&m, &r)| r / m.max(1e-12))
        .collect();
    Against1 {
        mrays: Figure::of(&mrays(rays, me)),
        reference: Reference {
            engine: reference.engine.clone(),
            accel: reference.accel.clone(),
            mode: reference.mode.clone(),
            mrays_per_s: Figure::of(&mrays(rays, ref_secs)),
        },
        ratio: Figure::of(&pass_ratios),
        pass_ratios,
    }
}

/// Run a suite: the cases, then (with `opts.growth`) the growth ladder.
pub fn run_suite(suite: &Suite, opts: &RunOptions) -> Result<Results> {
    let mut r = Results {
        machine: Machine::here(suite),
        cases: Vec::new(),
        growth: Vec::new(),
        fits: Vec::new(),
        skipped: Vec::new(),
    };
    let st = &suite.settings;
    // Cases, grouped by mesh (loaded once) and by thread count.
    let mut meshes: Vec<&str> = Vec::new();
    for c in &suite.cases {
        if !meshes.contains(&c.mesh.as_str()) {
            meshes.push(&c.mesh);
        }
    }
    let mut measured: Vec<(usize, Measure)> = Vec::new();
    for m in meshes {
        let group: Vec<(usize, &Case)> = suite
            .cases
            .iter()
            .enumerate()
            .filter(|(_, c)| c.mesh == m)
            .collect();
        let spec = match load_if_present(m)? {
            Loaded::Mesh(s) => s,
            Loaded::Missing(reason) => {
                for (_, c) in &group {
                    eprintln!("perf: skipping case '{}': {reason}", c.name);
                    r.skipped.push(Skipped {
                        case: c.name.clone(),
                        mesh: m.into(),
                        reason: reason.clone(),
                    });
                }
                continue;
            }
        };
        let mut threads: Vec<usize> = Vec::new();
        for (_, c) in &group {
            let t = threads_or_all(c.threads.unwrap_or(st.threads));
            if !threads.contains(&t) {
                threads.push(t);
            }
        }
        for t in threads {
            let sub: Vec<(usize, &Case)> = group
                .iter()
                .filter(|(_, c)| threads_or_all(c.threads.unwrap_or(st.threads)) == t)
                .copied()
                .collect();
            let (ms, sk) = with_threads(t, || mesh_cases(st, &spec, &sub, t, opts.progress))??;
            measured.extend(ms);
            r.skipped.extend(sk);
        }
    }
    measured.sort_by_key(|(i, _)| *i);
    r.cases = measured.into_iter().map(|(_, m)| m).collect();
    if let (Some(g), true) = (&suite.growth, opts.growth) {
        let plan = GrowthPlan {
            threads: threads_or_all(g.threads.unwrap_or(st.threads)),
            passes: g.passes.unwrap_or(st.passes),
            res: g.res.unwrap_or(st.res),
            build_passes: st.build_passes,
            tri: g.triangle,
            sets: g.sets.clone(),
            progress: opts.progress,
        };
        for m in &g.meshes {
            let spec = match load_if_present(m)? {
                Loaded::Mesh(s) => s,
                Loaded::Missing(reason) => {
                    eprintln!("perf: skipping growth mesh {m}: {reason}");
                    r.skipped.push(Skipped {
                        case: "growth".into(),
                        mesh: m.clone(),
                        reason,
                    });
                    continue;
                }
            };
            let family = MeshSource::parse(m).map_err(Error::invalid)?.family();
            let (lines, sk) = with_threads(plan.threads, || growth_mesh(&plan, &spec, &family))??;
            r.growth.extend(lines);
            r.skipped.extend(sk);
        }
        r.fits = fits(&r.growth);
    }
    Ok(r)
}

/// The cases of one mesh at one thread count (run on a pool of `threads`).
#[allow(clippy::type_complexity)]
fn mesh_cases(
    st: &Settings,
    spec: &MeshSpec,
    cases: &[(usize, &Case)],
    threads: usize,
    progress: bool,
) -> Result<(Vec<(usize, Measure)>, Vec<Skipped>)> {
    let opts = BuildOptions::default();
    // Every structure the cases and the reference need, built once. The sets
    // are made with bvh4 + watertight, as `strahl rays` makes them.
    let mut keys = vec![(AccelKind::Bvh4, TriKind::Watertight)];
    for (_, c) in cases {
        let tri = c.triangle;
        let mut need = vec![(c.accel, tri)];
        if !cfg!(embree) {
            need.push((AccelKind::Bvh2, tri));
        }
        for k in need {
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
    }
    let engines = keys
        .iter()
        .map(|&(a, t)| Engine::build(&spec.mesh, a, t, &opts))
        .collect::<Result<Vec<_>>>()?;
    let find = |a: AccelKind, t: TriKind| {
        engines
            .iter()
            .find(|e| e.accel == a && e.tri() == t)
            .expect("built above")
    };
    let sets: StandardSets = bench::make_sets(
        find(AccelKind::Bvh4, TriKind::Watertight),
        &spec.view,
        st.res,
    );
    #[cfg(embree)]
    let scene = crate::embree::EmbreeScene::new(
        &spec.mesh,
        crate::embree::EmbreeOptions {
            threads: Some(threads),
            ..Default::default()
        },
    )?;
    #[cfg(embree)]
    let embree = bench::vs_embree::contenders(&scene);
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for &(i, c) in cases {
        let set: &RaySet = sets.get(&c.set).expect("checked");
        if set.is_empty() {
            skipped.push(Skipped {
                case: c.name.clone(),
                mesh: c.mesh.clone(),
                reason: format!("the {} set of this mesh is empty", c.set),
            });
            continue;
        }
        let tri = c.triangle;
        let e = find(c.accel, tri);
        let me = Contender::strahl(e, c.mode.name())?;
        #[cfg(embree)]
        let refs: Vec<&Contender> = embree.iter().collect();
        #[cfg(not(embree))]
        let own = Contender::strahl(find(AccelKind::Bvh2, tri), "single")?;
        #[cfg(not(embree))]
        let refs: Vec<&Contender> = vec![&own];
        let mut cs: Vec<&Contender> = vec![&me];
        cs.extend(refs.iter().copied());
        let (timed, wall) = time(|| bench::run_interleaved_refs(&cs, &c.set, set, st.passes));
        let secs: Vec<Vec<f64>> = timed.into_iter().map(|(_, s)| s).collect();
        let idx: Vec<usize> = (1..cs.len()).collect();
        let b = best_of(&idx, &secs, set.len());
        let a = against(set.len(), &secs[0], cs[b], &secs[b]);
        if progress {
            eprintln!(
                "perf: case {}: {:.2} Mrays/s, ratio {:.3} to {} {} {} ({:.1} s)",
                c.name,
                a.mrays.median,
                a.ratio.median,
                a.reference.engine,
                a.reference.accel,
                a.reference.mode,
                wall
            );
        }
        out.push((
            i,
            Measure {
                case: c.name.clone(),
                mesh: c.mesh.clone(),
                family: None,
                triangles: spec.mesh.len(),
                set: c.set.clone(),
                engine: me.engine.clone(),
                accel: me.accel.clone(),
                triangle: me.triangle.clone(),
                mode: me.mode.clone(),
                threads,
                rays: set.len(),
                passes: st.passes,
                mrays_per_s: a.mrays,
                reference: a.reference,
                ratio: a.ratio,
                pass_ratios: a.pass_ratios,
                build_ms: None,
                bytes_per_tri: None,
            },
        ));
    }
    Ok((out, skipped))
}
