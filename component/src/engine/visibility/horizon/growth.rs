//! The order the cells are visited in: a rectangle around the eye's cell grown one row or column
//! at a time, always the one nearest the eye, so every cell's posts `a` and `b` on the previous
//! major line (strictly nearer the eye along the major axis) are answered before it.

use super::super::numeric::coord;
use crate::engine::math::Real;

/// The next line of the rectangle: a row (`rows`) or a column at box-local `k`, spanning the
/// rectangle's other extent `lo..=hi`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Grown {
    pub rows: bool,
    pub k: usize,
    pub lo: usize,
    pub hi: usize,
}

/// The rectangle `[rlo, rhi] x [clo, chi]` (box-local) growing from the eye's cell within a box of
/// `br x bc` cells, until the nearest line left lies beyond `max_d` of the eye.
#[derive(Debug, Clone)]
pub(super) struct Growth {
    /// the eye (box-local, continuous)
    orow: Real,
    ocol: Real,
    br: usize,
    bc: usize,
    max_d: Real,
    rlo: usize,
    rhi: usize,
    clo: usize,
    chi: usize,
}

impl Growth {
    /// The rectangle of the eye's cell (`orc`, `occ`) alone.
    pub(super) fn new(
        (orow, ocol): (Real, Real),
        (orc, occ): (usize, usize),
        (br, bc): (usize, usize),
        max_d: Real,
    ) -> Self {
        Self { orow, ocol, br, bc, max_d, rlo: orc, rhi: orc, clo: occ, chi: occ }
    }
}

impl Iterator for Growth {
    type Item = Grown;

    fn next(&mut self) -> Option<Grown> {
        let dist = |v: usize, ov: Real| (coord(v) - ov).abs();
        let mut best = (Real::INFINITY, 4u8);
        if self.rlo > 0 {
            best = (dist(self.rlo - 1, self.orow), 0);
        }
        if self.rhi + 1 < self.br && dist(self.rhi + 1, self.orow) < best.0 {
            best = (dist(self.rhi + 1, self.orow), 1);
        }
        if self.clo > 0 && dist(self.clo - 1, self.ocol) < best.0 {
            best = (dist(self.clo - 1, self.ocol), 2);
        }
        if self.chi + 1 < self.bc && dist(self.chi + 1, self.ocol) < best.0 {
            best = (dist(self.chi + 1, self.ocol), 3);
        }
        if best.1 == 4 || best.0 > self.max_d {
            return None;
        }
        let (rows, k) = match best.1 {
            0 => {
                self.rlo -= 1;
                (true, self.rlo)
            }
            1 => {
                self.rhi += 1;
                (true, self.rhi)
            }
            2 => {
                self.clo -= 1;
                (false, self.clo)
            }
            _ => {
                self.chi += 1;
                (false, self.chi)
            }
        };
        let (lo, hi) = if rows { (self.clo, self.chi) } else { (self.rlo, self.rhi) };
        Some(Grown { rows, k, lo, hi })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cell_of_the_box_is_reached_once_nearest_lines_first() {
        let (br, bc) = (7, 9);
        let mut seen = vec![0u32; br * bc];
        seen[2 * bc + 5] += 1;
        let mut last = 0.0;
        for g in Growth::new((2.3, 5.1), (2, 5), (br, bc), Real::INFINITY) {
            let d = if g.rows { (g.k as Real - 2.3).abs() } else { (g.k as Real - 5.1).abs() };
            assert!(d >= last, "{g:?} after a line at {last}");
            last = d;
            for j in g.lo..=g.hi {
                let (r, c) = if g.rows { (g.k, j) } else { (j, g.k) };
                seen[r * bc + c] += 1;
            }
        }
        assert!(seen.iter().all(|&n| n == 1), "{seen:?}");
        // a range stops the growth
        assert!(Growth::new((2.3, 5.1), (2, 5), (br, bc), 1.5).all(|g| g.k.abs_diff(if g.rows { 2 } else { 5 }) <= 1));
    }
}
