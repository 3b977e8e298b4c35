//! The lecture's adaptive sampling ("Primärstrahlen Adaptives Sampling"),
//! the [`SamplerKind::Adaptive`](crate::render::sampling::SamplerKind)
//! sampler: instead of a fixed number of samples per pixel, rays through
//! the nodes of a coarse grid, refined where the image varies, each pixel
//! the mean of the interpolant over it. The nodes of a level are traced as
//! one wavefront by the shared loop ([`super::wavefront`]).

use super::wavefront::{PathState, Worker};
use super::whitted::{Tile, Whitted};
use crate::render::sampling::{AdaptiveOptions, Interpolation};
use glam::Vec3;

impl Whitted<'_> {
    /// The lecture's adaptive sampling of one tile: rays through the nodes
    /// of a grid of cells of `a.start` pixels; a cell is refined into four
    /// where its corners differ by more than the threshold (constant
    /// interpolation) or where the ray through its centre differs from the
    /// bilinear interpolation of the corners by more (bilinear), down to
    /// cells of `1 / 2^a.finer` pixel. Each pixel gets the mean of the
    /// interpolant over it, into `wk.accum`. Nodes are traced a level at a
    /// time, as one wavefront; a node on the tile's border is traced by
    /// both tiles (with the same random numbers: they are keyed by the
    /// node's position in the image).
    pub fn render_tile_adaptive<const TRANSPARENT: bool, const TEXTURES: bool, const DIST: bool>(
        &self,
        tile: Tile,
        a: &AdaptiveOptions,
        wk: &mut Worker,
    ) {
        let f = a.finer;
        let unit = 1.0 / (1u32 << f) as f32;
        let s0 = a.start << f;
        let (lw, lh) = (tile.w << f, tile.h << f);
        let (nx, ny) = (lw.div_ceil(s0) * s0 + 1, lh.div_ceil(s0) * s0 + 1);
        let nn = (nx * ny) as usize;
        // Every node read below (a corner or centre of a cell) is traced in
        // this tile before it is read (`node_state` says which are), so
        // the values another tile left are never seen: the node arrays are
        // only sized, not cleared (zeroing them per tile was 1.6 % of
        // whitted-pov's profile, 100 KB per 16 x 16 tile).
        if wk.nodes.len() != nn {
            wk.nodes.clear();
            wk.nodes.resize(nn, Vec3::ZERO);
        }
        // The values the split test compares: the nodes' own, or (POV-Ray's
        // test) their encoding, computed once per node rather than once per
        // cell corner (four times: `powf` was 15 % of whitted-pov's profile).
        // Dead end (2026-12-17): encoding lazily, only the corners of cells
        // that a bound cannot decide (|a^0.4 - b^0.4| <= |a - b|^0.4, and
        // <= 0.4 |a - b| / min(lo, 1); decided cells exactly as the encoded
        // test decides them, images identical at thresholds 0.02-1.0) cut
        // `powf` from 7.9 % to 2.6 % of whitted-pov's profile but not its
        // time: 0.490 against 0.490 CPU s, 1 thread, medians of 11
        // alternated runs. Reverted.
        let encoded = a.interpolation.encodes();
        if encoded && wk.enc_nodes.len() != nn {
            wk.enc_nodes.clear();
            wk.enc_nodes.resize(nn, Vec3::ZERO);
        }
        wk.node_state.clear();
        wk.node_state.resize(nn, 0);
        wk.cells.clear();
        wk.finals.clear();
        for cy in (0..lh).step_by(s0 as usize) {
            for cx in (0..lw).step_by(s0 as usize) {
                wk.cells.push([cx, cy, s0]);
            }
        }
        let ior = self.scene.settings.ior;
        let bilinear = a.interpolation == Interpolation::Bilinear;
        let (gx0, gy0) = (tile.x0 << f, tile.y0 << f);
        while !wk.cells.is_empty() {
            // -- the nodes this level needs: corners, and centres (bilinear)
            wk.queue.clear();
            for &[x, y, s] in &wk.cells {
                let mut need = |x: u32, y: u32, q: &mut Vec<u32>| {
                    let k = (y * nx + x) as usize;
                    if wk.node_state[k] == 0 {
                        wk.node_state[k] = 1;
                        q.push(k as u32);
                    }
                };
                for (dx, dy) in [(0, 0), (s, 0), (0, s), (s, s)] {
                    need(x + dx, y + dy, &mut wk.queue);
                }
                if bilinear && s > 1 {
                    need(x + s / 2, y + s / 2, &mut wk.queue);
                }
            }
            if !wk.queue.is_empty() {
                wk.rays.clear();
                wk.paths.clear();
                for (slot, &k) in wk.queue.iter().enumerate() {
                    let (lx, ly) = (k % nx, k / nx);
                    let (gx, gy) = (gx0 + lx, gy0 + ly);
                    let x = gx as f32 * unit;
                    let y = gy as f32 * unit;
                    let keys = self.pixel_keys::<DIST>(gx, gy);
                    let (ray, time) = self.primary_keyed_raw::<DIST>(x, y, &keys, 0);
                    wk.rays.push(ray);
                    wk.paths.push(PathState {
                        weight: Vec3::ONE,
                        pixel: slot as u32,
                        ior,
                        sigma: 0.0,
                        gx,
                        gy,
                        sample: 0,
                        time,
                    });
                }
                // The directions 8 at a time: the same bits as one at a
                // time, without a square root and a division in series
                // per node.
                crate::render::camera::normalize_dirs(&mut wk.rays);
                wk.accum.clear();
                wk.accum.resize(wk.queue.len(), Vec3::ZERO);
                wk.counts.primary += wk.rays.len() as u64;
                self.waves::<TRANSPARENT, TEXTURES, DIST>(wk);
                for (slot, &k) in wk.queue.iter().enumerate() {
                    wk.nodes[k as usize] = wk.accum[slot];
                    if encoded {
                        wk.enc_nodes[k as usize] = a.interpolation.encode(wk.accum[slot]);
                    }
                }
            }
            // -- refine or keep each cell
            wk.next_cells.clear();
            for &[x, y, s] in &wk.cells {
                let vals = if encoded { &wk.enc_nodes } else { &wk.nodes };
                let at = |x: u32, y: u32| vals[(y * nx + x) as usize];
                let c = [at(x, y), at(x + s, y), at(x, y + s), at(x + s, y + s)];
                let centre = if bilinear {
                    at(x + s / 2, y + s / 2)
                } else {
                    Vec3::ZERO
                };
                let split = s > 1 && a.interpolation.refines(&c, centre, a.threshold);
                if split {
                    let h = s / 2;
                    for (dx, dy) in [(0, 0), (h, 0), (0, h), (h, h)] {
                        // Cells wholly outside the tile are not needed.
                        if x + dx < lw && y + dy < lh {
                            wk.next_cells.push([x + dx, y + dy, h]);
                        }
                    }
                } else {
                    wk.finals.push([x, y, s]);
                }
            }
            std::mem::swap(&mut wk.cells, &mut wk.next_cells);
        }
        // -- the mean of the interpolant over each pixel
        let npx = (tile.w * tile.h) as usize;
        wk.tile_px.clear();
        wk.tile_px.resize(npx, Vec3::ZERO);
        let p = 1u32 << f;
        let inv_area = 1.0 / (p * p) as f32;
        for &[x, y, s] in &wk.finals {
            let at = |x: u32, y: u32| wk.nodes[(y * nx + x) as usize];
            let c = [at(x, y), at(x + s, y), at(x, y + s), at(x + s, y + s)];
            if s <= p {
                // Inside one pixel: its area share of the cell's mean (the
                // mean of a bilinear patch is the mean of its corners).
                let (px, py) = (x / p, y / p);
                if px < tile.w && py < tile.h {
                    let w = (s * s) as f32 * inv_area;
                    wk.tile_px[(py * tile.w + px) as usize] +=
                        (c[0] + c[1] + c[2] + c[3]) * (0.25 * w);
                }
                continue;
            }
            // Whole pixels: the interpolant at each pixel's centre (the mean
            // of a bilinear patch over a rectangle is its value at the centre).
            let mean = (c[0] + c[1] + c[2] + c[3]) * 0.25;
            for py in y / p..((y + s) / p).min(tile.h) {
                for px in x / p..((x + s) / p).min(tile.w) {
                    let v = if bilinear {
                        let u = ((px * p - x) as f32 + 0.5 * p as f32) / s as f32;
                        let t = ((py * p - y) as f32 + 0.5 * p as f32) / s as f32;
                        (c[0] * (1.0 - u) + c[1] * u) * (1.0 - t)
                            + (c[2] * (1.0 - u) + c[3] * u) * t
                    } else {
                        mean
                    };
                    wk.tile_px[(py * tile.w + px) as usize] = v;
                }
            }
        }
        wk.accum.clear();
        wk.accum.extend_from_slice(&wk.tile_px);
    }
}
