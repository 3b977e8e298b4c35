//! The growth ladder: each mesh built with strahl's bvh4 and bvh2 (and
//! Embree, where built) and traced with every mode, interleaved; the fits
//! of build time and Mrays/s against triangle count; and the growth plot.

use super::results::{Fit, Measure, SetSlope, Skipped};
use super::run::{against, best_of};
use crate::Result;
use crate::accel::BuildOptions;
use crate::accel::registry::{AccelKind, Engine, TriKind};
use crate::io::atomic::write_file_atomic;
use crate::measure::bench::{self, Contender, STRAHL_MODES};
use crate::measure::mesh::MeshSpec;
use crate::measure::plot::{self, Marker, Panel, Series};
use crate::measure::{Stats, time};
use std::path::Path;

/// How the growth ladder runs.
pub(super) struct GrowthPlan {
    /// Worker threads.
    pub threads: usize,
    /// Timed passes per set.
    pub passes: usize,
    /// Primary set resolution.
    pub res: usize,
    /// Builds per structure (the median time is kept).
    pub build_passes: usize,
    /// strahl's triangle test.
    pub tri: TriKind,
    /// The sets traced.
    pub sets: Vec<String>,
    /// A line on stderr per mesh.
    pub progress: bool,
}

/// Build `reps` times (dropping each result before the next build); the last
/// result and the median milliseconds.
fn build_timed<T>(reps: usize, f: impl Fn() -> Result<T>) -> Result<(T, f64)> {
    let mut last = None;
    let mut ms = Vec::new();
    for _ in 0..reps.max(1) {
        drop(last.take());
        let (v, s) = time(&f);
        last = Some(v?);
        ms.push(s * 1e3);
    }
    Ok((last.expect("at least one build"), Stats::of(&ms).median))
}

/// One structure of the growth ladder: its build and its contenders (modes).
struct Entrant<'a> {
    engine: String,
    accel: String,
    triangle: String,
    build_ms: f64,
    bytes_per_tri: f64,
    contenders: Vec<Contender<'a>>,
}

fn strahl_entrant<'a>(e: &'a Engine<'a>, build_ms: f64) -> Result<Entrant<'a>> {
    Ok(Entrant {
        engine: "strahl".into(),
        accel: e.accel.name().into(),
        triangle: e.tri().name().into(),
        build_ms,
        bytes_per_tri: e.info.bytes_per_tri(e.mesh.len()),
        contenders: STRAHL_MODES
            .iter()
            .filter(|m| bench::measured_by_default(m, e))
            .map(|m| Contender::strahl(e, m))
            .collect::<Result<_>>()?,
    })
}

/// One mesh of the growth ladder (run on a pool of `plan.threads`).
pub(super) fn growth_mesh(
    plan: &GrowthPlan,
    spec: &MeshSpec,
    family: &str,
) -> Result<(Vec<Measure>, Vec<Skipped>)> {
    let opts = BuildOptions::default();
    let mesh = &spec.mesh;
    let t0 = std::time::Instant::now();
    let (bvh4, ms4) = build_timed(plan.build_passes, || {
        Engine::build(mesh, AccelKind::Bvh4, plan.tri, &opts)
    })?;
    let (bvh2, ms2) = build_timed(plan.build_passes, || {
        Engine::build(mesh, AccelKind::Bvh2, plan.tri, &opts)
    })?;
    let maker_own;
    let maker = if plan.tri == TriKind::Watertight {
        &bvh4
    } else {
        maker_own = Engine::build(mesh, AccelKind::Bvh4, TriKind::Watertight, &opts)?;
        &maker_own
    };
    let sets = bench::make_sets(maker, &spec.view, plan.res);
    #[cfg(embree)]
    let (scene, ms_embree) = build_timed(plan.build_passes, || {
        crate::embree::EmbreeScene::new(
            mesh,
            crate::embree::EmbreeOptions {
                threads: Some(plan.threads),
                ..Default::default()
            },
        )
    })?;
    #[cfg(embree)]
    let embree = Some(Entrant {
        engine: "embree".into(),
        accel: "bvh".into(),
        triangle: "default".into(),
        build_ms: ms_embree,
        bytes_per_tri: scene.memory_bytes() as f64 / mesh.len().max(1) as f64,
        contenders: bench::vs_embree::contenders(&scene),
    });
    #[cfg(not(embree))]
    let embree: Option<Entrant> = None;
    // strahl bvh4, strahl bvh2, then Embree (the reference) where built.
    let entrants: Vec<Entrant> = [strahl_entrant(&bvh4, ms4)?, strahl_entrant(&bvh2, ms2)?]
        .into_iter()
        .chain(embree)
        .collect();
    // All contenders in one list, with each one's entrant.
    let mut all: Vec<&Contender> = Vec::new();
    let mut owner: Vec<usize> = Vec::new();
    for (k, en) in entrants.iter().enumerate() {
        for c in &en.contenders {
            all.push(c);
            owner.push(k);
        }
    }
    let reference_group = if cfg!(embree) { entrants.len() - 1 } else { 1 };
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    for name in &plan.sets {
        let set = sets.get(name).expect("checked");
        if set.is_empty() {
            skipped.push(Skipped {
                case: "growth".into(),
                mesh: spec.name.clone(),
                reason: format!("the {name} set of this mesh is empty"),
            });
            continue;
        }
        let secs: Vec<Vec<f64>> = bench::run_interleaved_refs(&all, name, set, plan.passes)
            .into_iter()
            .map(|(_, s)| s)
            .collect();
        let group =
            |k: usize| -> Vec<usize> { (0..all.len()).filter(|&i| owner[i] == k).collect() };
        let ref_idx = if cfg!(embree) {
            best_of(&group(reference_group), &secs, set.len())
        } else {
            *group(reference_group)
                .iter()
                .find(|&&i| all[i].mode == "single")
                .unwrap_or(&group(reference_group)[0])
        };
        for (k, en) in entrants.iter().enumerate() {
            let b = best_of(&group(k), &secs, set.len());
            let a = against(set.len(), &secs[b], all[ref_idx], &secs[ref_idx]);
            out.push(Measure {
                case: spec.name.clone(),
                mesh: spec.name.clone(),
                family: Some(family.into()),
                triangles: mesh.len(),
                set: name.clone(),
                engine: en.engine.clone(),
                accel: en.accel.clone(),
                triangle: en.triangle.clone(),
                mode: all[b].mode.clone(),
                threads: plan.threads,
                rays: set.len(),
                passes: plan.passes,
                mrays_per_s: a.mrays,
                reference: a.reference,
                ratio: a.ratio,
                pass_ratios: a.pass_ratios,
                build_ms: Some(en.build_ms),
                bytes_per_tri: Some(en.bytes_per_tri),
            });
        }
    }
    if plan.progress {
        eprintln!(
            "perf: growth {} ({} triangles): bvh4 build {:.1} ms ({:.1} s in all)",
            spec.name,
            mesh.len(),
            ms4,
            t0.elapsed().as_secs_f64()
        );
    }
    Ok((out, skipped))
}

/// Least-squares slope of `y` on `x`; none under two distinct `x`.
pub fn slope(points: &[(f64, f64)]) -> Option<f64> {
    crate::measure::plot::fit_line(points).map(|(b, _)| b)
}

/// The growth fits: per family and structure, the build-time exponent and
/// the slope of Mrays/s against ln N per set.
pub fn fits(growth: &[Measure]) -> Vec<Fit> {
    let mut keys: Vec<(String, String, String)> = Vec::new();
    for g in growth {
        let k = (
            g.family.clone().unwrap_or_default(),
            g.engine.clone(),
            g.accel.clone(),
        );
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.into_iter()
        .map(|(family, engine, accel)| {
            let lines: Vec<&Measure> = growth
                .iter()
                .filter(|g| {
                    g.family.as_deref().unwrap_or("") == family
                        && g.engine == engine
                        && g.accel == accel
                })
                .collect();
            let mut meshes: Vec<(&str, usize, f64)> = Vec::new();
            for l in &lines {
                if !meshes.iter().any(|m| m.0 == l.mesh) {
                    meshes.push((&l.mesh, l.triangles, l.build_ms.unwrap_or(f64::NAN)));
                }
            }
            let build: Vec<(f64, f64)> = meshes
                .iter()
                .filter(|m| m.1 > 0 && m.2 > 0.0)
                .map(|m| ((m.1 as f64).ln(), m.2.ln()))
                .collect();
            let mut sets: Vec<&str> = Vec::new();
            for l in &lines {
                if !sets.contains(&l.set.as_str()) {
                    sets.push(&l.set);
                }
            }
            let slopes = sets
                .into_iter()
                .map(|s| {
                    let pts: Vec<(f64, f64)> = lines
                        .iter()
                        .filter(|l| l.set == s && l.triangles > 0)
                        .map(|l| ((l.triangles as f64).ln(), l.mrays_per_s.median))
                        .collect();
                    SetSlope {
                        set: s.into(),
                        mrays_per_s_per_ln_n: slope(&pts),
                    }
                })
                .collect();
            Fit {
                points: meshes.len(),
                min_triangles: meshes.iter().map(|m| m.1).min().unwrap_or(0),
                max_triangles: meshes.iter().map(|m| m.1).max().unwrap_or(0),
                build_exponent: slope(&build),
                slopes,
                family,
                engine,
                accel,
            }
        })
        .collect()
}

/// Plot Mrays/s against triangle count, one panel per set, one series per
/// structure and family (colour by structure, marker by family; the real
/// meshes are different scenes, so their points get no line); written
/// atomically as a PNG. Whether it has text.
pub fn plot_growth(path: &Path, growth: &[Measure]) -> Result<bool> {
    let mut sets: Vec<&str> = Vec::new();
    let mut keys: Vec<(String, String)> = Vec::new();
    let (mut labels, mut families): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    for g in growth {
        if !sets.contains(&g.set.as_str()) {
            sets.push(&g.set);
        }
        let (l, f) = (
            format!("{} {}", g.engine, g.accel),
            g.family.clone().unwrap_or_default(),
        );
        if !labels.contains(&l) {
            labels.push(l.clone());
        }
        if !families.contains(&f) {
            families.push(f.clone());
        }
        if !keys.contains(&(l.clone(), f.clone())) {
            keys.push((l, f));
        }
    }
    let panels: Vec<Panel> = sets
        .iter()
        .enumerate()
        .map(|(k, set)| Panel {
            title: format!("{set} rays"),
            x_desc: "triangles".into(),
            y_desc: "Mrays/s (best mode)".into(),
            log_x: true,
            log_y: false,
            series: keys
                .iter()
                .map(|(label, family)| {
                    let line = family != "real";
                    Series {
                        label: format!("{label} · {family}{}", if line { "" } else { " (points)" }),
                        points: growth
                            .iter()
                            .filter(|g| {
                                g.set == *set
                                    && format!("{} {}", g.engine, g.accel) == *label
                                    && g.family.as_deref().unwrap_or("") == family.as_str()
                            })
                            .map(|g| (g.triangles.max(1) as f64, g.mrays_per_s.median))
                            .collect(),
                        line,
                        point_labels: Vec::new(),
                        color: labels.iter().position(|l| l == label),
                        marker: Marker::ALL
                            [families.iter().position(|f| f == family).unwrap_or(0) % 4],
                        band: Vec::new(),
                    }
                })
                .collect(),
            // One legend, on the first panel.
            legend: (k == 0).then_some(plotters::prelude::SeriesLabelPosition::UpperRight),
        })
        .collect();
    let cols = if sets.len() > 1 { 2 } else { 1 };
    let png = plot::chart_png(&panels, cols, 1400, 1000)?;
    write_file_atomic(path, |w| w.write_all(&png))?;
    Ok(plot::labelled())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_fits_a_power_law() {
        let pts: Vec<(f64, f64)> = [1e3f64, 1e4, 1e5]
            .iter()
            .map(|&n| (n.ln(), (0.5 * n.powf(1.2)).ln()))
            .collect();
        assert!((slope(&pts).unwrap() - 1.2).abs() < 1e-9);
        assert_eq!(slope(&pts[..1]), None);
        assert_eq!(slope(&[(1.0, 2.0), (1.0, 3.0)]), None);
    }
}
