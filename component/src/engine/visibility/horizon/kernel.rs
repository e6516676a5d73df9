//! The cell kernel: one line's cells, each answered from the crossing at `P` on the previous
//! line and the crossings nearest the ridges of `P`'s two posts (see [`super`]).
//!
//! One loop serves every line. What it carries from cell to cell is chosen per line by two
//! const parameters, so each choice compiles to its own loop with nothing of the others left:
//!
//! * `CARRY_P`: `P`'s post and fraction move on by a constant step per cell (when no `P` of the
//!   line needs the clamp at the box's edge); otherwise they are computed per cell, clamped.
//! * `CARRY_RIDGE`: the crossing with the last ridge line moves on by that line's `t` per cell
//!   (when the eye's minor coordinate lies over the box, so no ridge crossing needs the clamp);
//!   otherwise it is computed per cell, clamped.
//!
//! and `ON_GROUND` drops the addition of a zero target height. Every choice does the same
//! arithmetic on the same crossings as the others wherever both apply.

use super::super::numeric::{ON_POST, clamp0, coord, split};
use super::{HIDDEN, NONE, SHADOW_LINES, code_of};
use crate::engine::math::Real;

/// What a ridge crossing of one line's cells needs.
pub(super) struct LineGeo<'a> {
    /// the family's heights, lines of constant major coordinate (one post of padding at the end)
    pub h_maj: &'a [Real],
    /// the distance between two lines of heights in `h_maj`
    pub stride: usize,
    /// 1 / major distance from the eye of every major line
    pub inv_m: &'a [Real],
    /// the eye's major and minor coordinates
    pub om: Real,
    pub on: Real,
    /// direction of the line from the eye along the major axis
    pub sign: Real,
    /// the line's major distance from the eye, and its inverse
    pub u: Real,
    pub inv_u: Real,
    pub n_last: Real,
}

/// A major line between the eye and a line of cells, as the cells' segments cross it.
#[derive(Clone, Copy)]
pub(super) struct Ridge {
    /// the line's index (box-local major coordinate)
    line: usize,
    /// does it lie strictly between the eye and the cells?
    between: bool,
    /// the segments' parameter there, and the factor from a height over the eye to a slope
    t: Real,
    scale: Real,
    /// `t` as stored for the cells behind
    t32: f32,
}

impl Ridge {
    const NONE: Ridge = Ridge { line: usize::MAX, between: false, t: 0.5, scale: 0.0, t32: 0.5 };

    /// Major line `line` for the cells of the line described by `g`.
    #[inline(always)]
    fn of_line(g: &LineGeo<'_>, line: usize) -> Ridge {
        let e = (coord(line) - g.om) * g.sign;
        if e > 0.0 && e < g.u {
            let t = e * g.inv_u;
            Ridge { line, between: true, t, scale: g.u * g.inv_m[line], t32: t as f32 }
        } else {
            Ridge { line, between: false, ..Ridge::NONE }
        }
    }

    /// Where the segment of a cell (minor offset `dn` from the eye) crosses this line: the line's
    /// heights from the crossing's post on (empty when the line is not between) and the fraction.
    #[inline(always)]
    fn crossed<'a>(&self, g: &LineGeo<'a>, dn: Real) -> (&'a [Real], Real) {
        let (r, f) = split(clamp0(g.on + self.t * dn, g.n_last));
        (if self.between { &g.h_maj[self.line * g.stride + r..] } else { &[] }, f)
    }

    /// The crossing of a cell's own segment (minor offset `dn` from the eye) with this line: its
    /// horizon height `(h - z) / t`; [`NONE`] when the line is not between (NaN when a post it
    /// uses is unknown, which compares false).
    #[inline(always)]
    fn crossing(&self, g: &LineGeo<'_>, dn: Real) -> Real {
        if !self.between {
            return NONE;
        }
        let (r, f) = split(clamp0(g.on + self.t * dn, g.n_last));
        let i = self.line * g.stride + r;
        let h0 = g.h_maj[i];
        let h = if f == 0.0 { h0 } else { h0 + f * (g.h_maj[i + 1] - h0) };
        h * self.scale
    }
}

/// What [`cells`] needs of a line besides its cells.
pub(super) struct LineCells<'a> {
    pub geo: &'a LineGeo<'a>,
    /// the previous line's heights (from its first post to the end of the family's heights) and
    /// ridges (its posts and the unused slot after them), so the post after any `P` is there
    pub prev_h: &'a [Real],
    pub prev_t: &'a [f32],
    /// the first cell's `P`: post and fraction
    pub p_first: (usize, Real),
    /// `P`'s minor coordinate `j * step + offset` as (step, offset)
    pub p_minor: (Real, Real),
    /// `P`'s factor from height to slope and its parameter
    pub p_scale: Real,
    pub t_p: f32,
    /// the rounding margin of a comparison with the sight line
    pub eps: Real,
    pub target_height: Real,
    /// the major coordinate of a post's ridge: `ridge0 + ridge_step * t*` (floor)
    pub ridge0: Real,
    pub ridge_step: Real,
    pub m_last: Real,
    /// are the line's cells far enough for the crossings around a hidden post's ridge line?
    pub shadows: bool,
    /// the first cell's minor coordinate
    pub j_lo: usize,
}

/// The line's cells, answered in `codes`, their ridges in `cur_t` (with [`HIDDEN`] set for a
/// hidden cell); `tie` answers a cell within rounding of the sight line (R3 itself);
/// `retested` counts the cells answered visible next to a hidden post, whose segments are also
/// crossed with the major lines around their posts' ridge lines. See the module docs for the const parameters. Kept
/// out of line so that its register allocation does not depend on the code around it.
#[inline(never)]
pub(super) fn cells<const CARRY_P: bool, const CARRY_RIDGE: bool, const ON_GROUND: bool, const SHADOWS: bool>(
    p: &LineCells<'_>,
    cur_h: &[Real],
    cur_t: &mut [f32],
    codes: &mut [u8],
    tie: &mut dyn FnMut(usize) -> bool,
    retested: &mut usize,
) {
    let g = p.geo;
    let (on, n_last) = (g.on, g.n_last);
    let (eps, th, p_scale, (np_step, np0)) = (p.eps, p.target_height, p.p_scale, p.p_minor);
    let (a0, mut f) = p.p_first;
    let (mut pa, mut ta) = (&p.prev_h[a0..], &p.prev_t[a0..]);
    // the ridge lines of the last cells (cells in a row mostly share them), and the last b's
    // that was not a's (the next cell's a, mostly)
    // (ridge parameters are positive, never NaN: they compare as their bits without the hidden
    // flag, a NaN's for none)
    let (mut last_t, mut last_ridge) = (u32::MAX, Ridge::NONE);
    let (mut b_t, mut b_ridge) = (u32::MAX, Ridge::NONE);
    let t_p32 = p.t_p.to_bits();
    // where the last cell's segment crossed that line: the ridge line from the crossing's post
    // on (empty: no crossing) and the fraction
    let mut rw: &[Real] = &[];
    let mut rg = 0.0;
    let cells = cur_h.iter().zip(cur_t.iter_mut()).zip(codes.iter_mut());
    for (j, ((&hq, t_out), code_out)) in (p.j_lo..).zip(cells) {
        // the cell's minor offset from the eye
        let dn = || coord(j) - on;
        if !CARRY_P {
            let a;
            (a, f) = split(clamp0(coord(j) * np_step + np0, n_last));
            (pa, ta) = (&p.prev_h[a..], &p.prev_t[a..]);
        }
        // (a target height of 0 adds nothing: the same comparisons)
        let zt = if ON_GROUND { hq } else { hq + th };
        // the crossing at P, between posts a and a + 1 of the previous line
        let (&[ha, hb, ..], &[t_a, t_b, ..]) = (pa, ta) else { unreachable!("P lies on the previous line") };
        // (the hidden flag apart: the ridge caches below compare the ridge parameters alone;
        // only the lines with shadow crossings read a previous line that has flags)
        let (t_a_flagged, t_b_flagged) = (t_a.to_bits(), t_b.to_bits());
        let (t_a, t_b) =
            if SHADOWS { (t_a_flagged & !HIDDEN, t_b_flagged & !HIDDEN) } else { (t_a_flagged, t_b_flagged) };
        let hp = if f < ON_POST { ha } else { ha + f * (hb - ha) };
        // (an unknown post never blocks: a NaN compares false)
        let yp = p_scale * hp;
        let mut best = if yp > NONE { yp } else { NONE };
        let mut best_t = t_p32;
        // the crossings of this cell's own segment with the major lines nearest the ridges of a
        // and b (one line when they share it)
        if t_a != last_t {
            last_t = t_a;
            // (mostly the last cell's b: a moved on to it)
            last_ridge = if t_a == b_t {
                b_ridge
            } else {
                let (ka, _) = split(clamp0(p.ridge0 + p.ridge_step * f32::from_bits(t_a) as Real, p.m_last));
                Ridge::of_line(g, ka)
            };
            (rw, rg) = last_ridge.crossed(g, dn());
        } else if CARRY_RIDGE {
            // the same line as the last cell's: its crossing moved on by t
            rg += last_ridge.t;
            if rg >= 1.0 {
                rg -= 1.0;
                rw = rw.get(1..).unwrap_or_default();
            }
        } else {
            (rw, rg) = last_ridge.crossed(g, dn());
        }
        if let &[h0, h1, ..] = rw {
            let h = if rg < ON_POST { h0 } else { h0 + rg * (h1 - h0) };
            let v = h * last_ridge.scale;
            (best, best_t) = higher((best, best_t), (v, last_ridge.t32.to_bits()));
        }
        if f >= ON_POST && t_b != t_a {
            if t_b != b_t {
                b_t = t_b;
                let (kb, _) = split(clamp0(p.ridge0 + p.ridge_step * f32::from_bits(t_b) as Real, p.m_last));
                b_ridge = Ridge::of_line(g, kb);
            }
            if b_ridge.line != last_ridge.line {
                let v = b_ridge.crossing(g, dn());
                (best, best_t) = higher((best, best_t), (v, b_ridge.t32.to_bits()));
            }
        }
        if CARRY_P {
            f += np_step;
            if f >= 1.0 {
                f -= 1.0;
                (pa, ta) = (&pa[1..], &ta[1..]);
            }
        }
        // (an unknown target compares false: hidden; its ridge still serves the cells behind)
        let mut visible = zt > best + eps;
        if (zt - best).abs() <= eps {
            // within rounding of the sight line: R3's own arithmetic decides
            visible = tie(j);
        } else if SHADOWS && visible && (t_a_flagged | t_b_flagged) & HIDDEN != 0 {
            // at the edge of a shadow: the ridge that casts it can cross this cell's segment a
            // few major lines off the posts' ridge lines; the crossings with the lines around
            // them (R3's crossings of this cell's own segment, so still a lower bound)
            (best, best_t) = shadow_crossings(p, last_ridge.line, t_b, dn(), (best, best_t));
            visible = zt > best + eps;
            if (zt - best).abs() <= eps {
                visible = tie(j);
            }
            *retested += 1;
        }
        *t_out = f32::from_bits(if SHADOWS && !visible { best_t | HIDDEN } else { best_t });
        *code_out = code_of(visible);
    }
}

/// `new` if its slope is above `best`'s (a NaN's is not), else `best`: two selects, not a branch
/// (which crossing is higher is as irregular as the terrain).
#[inline(always)]
fn higher(best: (Real, u32), new: (Real, u32)) -> (Real, u32) {
    let above = new.0 > best.0;
    (if above { new.0 } else { best.0 }, if above { new.1 } else { best.1 })
}

/// The highest of `best` and the crossings of a cell's segment (minor offset `dn`) with the
/// [`SHADOW_LINES`] major lines on either side of its posts' ridge lines `ka` and that of `t_b`
/// (the cell sits at a shadow's edge, where the ridge casting it can lie a line or two off).
/// Out of line and cold: about 3 % of the far cells take it, and it keeps the cell loop's
/// registers to the loop.
#[cold]
#[inline(never)]
fn shadow_crossings(
    p: &LineCells<'_>,
    ka: usize,
    t_b: u32,
    dn: Real,
    (mut best, mut best_t): (Real, u32),
) -> (Real, u32) {
    let g = p.geo;
    let (kb, _) = split(clamp0(p.ridge0 + p.ridge_step * f32::from_bits(t_b & !HIDDEN) as Real, p.m_last));
    for (base, other) in [(ka, kb), (kb, ka)] {
        for s in 1..=SHADOW_LINES {
            for k in [base.wrapping_sub(s), base + s] {
                if k == other || k > p.m_last as usize {
                    continue;
                }
                let r = Ridge::of_line(g, k);
                let v = r.crossing(g, dn);
                if v > best {
                    (best, best_t) = (v, r.t32.to_bits());
                }
            }
        }
        if kb == ka {
            break;
        }
    }
    (best, best_t)
}

/// [`cells`] with the const parameters a line's geometry allows: `carried`, no `P` needs the
/// clamp; `inside`, no ridge crossing does; `on_ground`, the target height is 0 (the common
/// case, which alone is specialised for it); and the line's `shadows` (from `SHADOW_FROM - 1`
/// lines out).
pub(super) fn run(
    (carried, inside, on_ground): (bool, bool, bool),
    p: &LineCells<'_>,
    cur_h: &[Real],
    cur_t: &mut [f32],
    codes: &mut [u8],
    tie: &mut dyn FnMut(usize) -> bool,
    retested: &mut usize,
) {
    // (the shadow crossings and the hidden flags they read only on the lines far enough out)
    macro_rules! cells {
        ($c:literal, $i:literal, $g:literal) => {
            if p.shadows {
                cells::<$c, $i, $g, true>(p, cur_h, cur_t, codes, tie, retested)
            } else {
                cells::<$c, $i, $g, false>(p, cur_h, cur_t, codes, tie, retested)
            }
        };
    }
    match (carried, inside, on_ground) {
        (true, true, true) => cells!(true, true, true),
        (true, true, false) => cells!(true, true, false),
        (true, false, _) => cells!(true, false, false),
        (false, true, _) => cells!(false, true, false),
        (false, false, _) => cells!(false, false, false),
    }
}
