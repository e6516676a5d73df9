//! Greedy and exact selection of k more observations (beyond the paper).
//!
//! f(S) = score(max(P, overlays of S)) is a weighted facility-location function: monotone and
//! submodular, so greedy selection reaches at least (1 - 1/e) of the optimal gain
//! f(S) - score(P) and lazy evaluation (Minoux's accelerated greedy, CELF) picks exactly what
//! plain greedy picks. [`exhaustive`] enumerates every k-subset for small instances.

use std::collections::BinaryHeap;

use super::coverage_engine::{CoverageEngine, ObsId};
use super::grid::CellWindow;
use super::overlay::Overlay;

/// A set of requested observations to add and the score of P with them.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// the chosen ids, in the order greedy picked them (ascending for [`exhaustive`])
    pub ids: Vec<ObsId>,
    /// score(max(P, chosen overlays))
    pub score: f64,
}

/// Errors of the exact optimum.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OptimumError {
    /// The instance has more subsets than the limit allows.
    #[error("choosing {k} of {n} observations means {subsets} subsets, more than the limit {limit}")]
    TooLarge {
        /// candidates
        n: usize,
        /// subset size
        k: usize,
        /// C(n, k), saturating
        subsets: u64,
        /// the limit
        limit: u64,
    },
}

fn binomial(n: usize, k: usize) -> u64 {
    let k = k.min(n);
    let mut b: u64 = 1;
    for i in 0..k {
        b = b.saturating_mul((n - i) as u64) / (i as u64 + 1);
    }
    b
}

/// The bounding window of all candidate blocks, and P over it.
fn working_area(engine: &CoverageEngine, cands: &[(ObsId, &Overlay)]) -> (CellWindow, Vec<f32>) {
    let mut w: Option<CellWindow> = None;
    for (_, ov) in cands {
        if ov.window.is_empty() {
            continue;
        }
        w = Some(match w {
            None => ov.window,
            Some(a) => {
                let r0 = a.row0.min(ov.window.row0);
                let c0 = a.col0.min(ov.window.col0);
                let r1 = a.row_end().max(ov.window.row_end());
                let c1 = a.col_end().max(ov.window.col_end());
                CellWindow { row0: r0, col0: c0, rows: r1 - r0, cols: c1 - c0 }
            }
        });
    }
    let w = w.unwrap_or_default();
    let p = engine.pending_matrix();
    let mut buf = Vec::with_capacity(w.len());
    for row in p.window_rows(&w) {
        buf.extend_from_slice(row);
    }
    (w, buf)
}

fn gain(buf: &[f32], w: &CellWindow, ov: &Overlay) -> f64 {
    let Some(i) = w.intersection(&ov.window) else { return 0.0 };
    let ow = ov.window;
    let mut s = 0.0;
    for r in i.row0..i.row_end() {
        let b = (r - w.row0) * w.cols + (i.col0 - w.col0);
        let o = (r - ow.row0) * ow.cols + (i.col0 - ow.col0);
        for (&bv, &ovv) in buf[b..b + i.cols].iter().zip(&ov.value[o..o + i.cols]) {
            if ovv > bv {
                s += ovv as f64 - bv as f64;
            }
        }
    }
    s
}

fn candidates(engine: &CoverageEngine) -> Vec<(ObsId, &Overlay)> {
    let mut c: Vec<_> = engine.requested_ranking().filter_map(|e| engine.overlay(e.id).map(|o| (e.id, o))).collect();
    c.sort_by_key(|(id, _)| *id);
    c
}

#[derive(PartialEq)]
struct Stale(f64, std::cmp::Reverse<ObsId>, usize);
impl Eq for Stale {}
impl PartialOrd for Stale {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Stale {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0).then(self.1.cmp(&other.1))
    }
}

/// Lazy greedy (CELF): up to `k` requested observations, each time the one with the largest
/// gain (ties: lower id), stopping early when nothing adds coverage.
pub fn greedy(engine: &CoverageEngine, k: usize) -> Selection {
    let cands = candidates(engine);
    let (w, mut buf) = working_area(engine, &cands);
    let mut heap: BinaryHeap<Stale> =
        cands.iter().enumerate().map(|(i, (id, ov))| Stale(gain(&buf, &w, ov), std::cmp::Reverse(*id), i)).collect();
    let mut ids = Vec::new();
    let mut score = engine.pending_score();
    // `fresh[i]` = round in which candidate i's bound was last recomputed.
    let mut fresh = vec![0usize; cands.len()];
    let mut round = 0usize;
    while ids.len() < k {
        let Some(top) = heap.pop() else { break };
        let i = top.2;
        if fresh[i] == round {
            if top.0 <= 0.0 {
                break;
            }
            super::coverage::max_into_window(&mut buf, &w, cands[i].1);
            ids.push(cands[i].0);
            score += top.0;
            round += 1;
        } else {
            let g = gain(&buf, &w, cands[i].1);
            fresh[i] = round;
            heap.push(Stale(g, top.1, i));
        }
    }
    Selection { ids, score }
}

/// The exact optimum: the k-subset of requested observations maximising score(P with them)
/// (fewer when there are fewer candidates). Refuses instances with more than `limit` subsets.
pub fn exhaustive(engine: &CoverageEngine, k: usize, limit: u64) -> Result<Selection, OptimumError> {
    let cands = candidates(engine);
    let n = cands.len();
    let k = k.min(n);
    let subsets = binomial(n, k);
    if subsets > limit {
        return Err(OptimumError::TooLarge { n, k, subsets, limit });
    }
    let (w, base) = working_area(engine, &cands);
    let mut best = Selection { ids: Vec::new(), score: f64::NEG_INFINITY };
    let mut stack: Vec<Vec<f32>> = vec![base; k + 1];
    let mut chosen = Vec::with_capacity(k);
    #[allow(clippy::too_many_arguments)]
    fn rec(
        cands: &[(ObsId, &Overlay)],
        w: &CellWindow,
        start: usize,
        k: usize,
        gain_so_far: f64,
        stack: &mut Vec<Vec<f32>>,
        chosen: &mut Vec<ObsId>,
        best: &mut (f64, Vec<ObsId>),
    ) {
        let depth = chosen.len();
        if depth == k {
            if gain_so_far > best.0 {
                *best = (gain_so_far, chosen.clone());
            }
            return;
        }
        for i in start..cands.len() {
            if cands.len() - i < k - depth {
                break;
            }
            let g = gain(&stack[depth], w, cands[i].1);
            let (lo, hi) = stack.split_at_mut(depth + 1);
            hi[0].copy_from_slice(&lo[depth]);
            super::coverage::max_into_window(&mut hi[0], w, cands[i].1);
            chosen.push(cands[i].0);
            rec(cands, w, i + 1, k, gain_so_far + g, stack, chosen, best);
            chosen.pop();
        }
    }
    let mut b = (f64::NEG_INFINITY, Vec::new());
    rec(&cands, &w, 0, k, 0.0, &mut stack, &mut chosen, &mut b);
    best.ids = b.1;
    best.score = engine.pending_score() + b.0.max(0.0);
    Ok(best)
}
