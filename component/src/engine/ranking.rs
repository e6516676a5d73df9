//! Ranking vocabulary: totally ordered keys, configuration and the probabilistic pick formulas.
//!
//! * Requested observations are ordered by key highest first, ties by lower id first.
//! * Pending observations are ordered by key lowest first, ties by lower id first.
//! * The key is the contribution (c(o, P) for requested; c(o, E) or the removal loss for pending)
//!   or, under [`RankBy::PerUnitCost`], that contribution divided by the observation's cost.
//!
//! # Probabilistic selection (seeded ChaCha8, one uniform draw u in [0, 1) per pick)
//!
//! * Add: candidate i (requested, in ranking order) is picked with probability
//!   key_i / sum(key). When every key is 0 the top-ranked candidate is returned.
//! * Shed: candidate i (pending, in ranking order) has weight w_i = 1 / (key_i + eps), with
//!   eps = 1e-6 * mean(key), picked with probability w_i / sum(w): the mirror of the add rule,
//!   inversely proportional to what the observation contributes. Halving a contribution doubles
//!   its odds of being shed; an observation that contributes nothing is shed almost surely before
//!   one that contributes anything; near-equal contributions are shed about uniformly; the rule
//!   does not depend on the unit of the key, and no weight vanishes (every candidate keeps a
//!   chance, as the paper wants to avoid getting stuck). When every key is 0 the pick is uniform.
//!   (An earlier weight, 1 / (1 + key / mean), was so flat that the example host's repairs shed
//!   good observations about as often as poor ones: it scored below random shedding.)

use std::cmp::Ordering;

use super::prefetch::{prefetch, prefetch_run};

/// An f64 with a total order (`f64::total_cmp`); -0.0 is stored as 0.0.
#[derive(Debug, Clone, Copy)]
pub struct Key(pub f64);

impl Key {
    /// Normalises -0.0 to 0.0 so that equal contributions compare equal.
    pub fn new(v: f64) -> Self {
        Key(if v == 0.0 { 0.0 } else { v })
    }
}

impl PartialEq for Key {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Key {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Which quantity ranks pending observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShedMode {
    /// c(o, E): the paper's rule
    #[default]
    Contribution,
    /// score(P) - score(P without o): the true loss of shedding o
    RemovalLoss,
}

/// Whether rankings account for cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RankBy {
    /// the contribution itself
    #[default]
    Contribution,
    /// contribution / cost (both rankings)
    PerUnitCost,
}

/// Engine configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EngineConfig {
    /// pending ranking key
    pub shed_mode: ShedMode,
    /// cost awareness
    pub rank_by: RankBy,
    /// seed of the probabilistic picks
    pub seed: u64,
}

/// One ranked observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RankEntry {
    /// the observation
    pub id: u32,
    /// its contribution (c(o, P), c(o, E) or the removal loss; not divided by cost)
    pub contribution: f64,
    /// its state
    pub state: super::lifecycle::ObsState,
    /// its cost
    pub cost: f64,
}

/// The ranking key of a contribution.
pub fn key_of(rank_by: RankBy, contribution: f64, cost: f64) -> f64 {
    match rank_by {
        RankBy::Contribution => contribution,
        RankBy::PerUnitCost => contribution / cost,
    }
}

/// The add pick: index into `keys` (in ranking order) for a uniform draw `u` in [0, 1).
pub fn pick_add(keys: &[f64], u: f64) -> Option<usize> {
    if keys.is_empty() {
        return None;
    }
    let total: f64 = keys.iter().sum();
    if total.is_nan() || total <= 0.0 {
        return Some(0);
    }
    Some(pick_weighted(keys.iter().copied(), total, u, keys.len()))
}

/// The shed pick: index into `keys` (in ranking order) for a uniform draw `u` in [0, 1).
pub fn pick_shed(keys: &[f64], u: f64) -> Option<usize> {
    if keys.is_empty() {
        return None;
    }
    let n = keys.len();
    let mean = keys.iter().sum::<f64>() / n as f64;
    if mean.is_nan() || mean <= 0.0 {
        return Some(((u * n as f64) as usize).min(n - 1));
    }
    let eps = 1e-6 * mean;
    let w = |k: f64| 1.0 / (k.max(0.0) + eps);
    let total: f64 = keys.iter().map(|&k| w(k)).sum();
    Some(pick_weighted(keys.iter().map(|&k| w(k)), total, u, n))
}

fn pick_weighted(weights: impl Iterator<Item = f64>, total: f64, u: f64, n: usize) -> usize {
    let target = u * total;
    let mut acc = 0.0;
    let mut last_positive = 0;
    for (i, w) in weights.enumerate() {
        if w > 0.0 {
            last_positive = i;
            acc += w;
            if target < acc {
                return i;
            }
        }
    }
    // Rounding pushed the target past the sum: the last candidate with weight.
    last_positive.min(n - 1)
}

/// Most entries a [`RankIndex`] chunk holds before it splits in two.
const CHUNK_MAX: usize = 64;

/// Where an entry of a [`RankIndex`] was when last placed: its chunk and its index in the
/// chunk. A search hint only: it goes stale as entries shift and chunks split and merge, which
/// costs the search a few steps, never a wrong answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Place {
    /// the chunk
    pub chunk: usize,
    /// the index in the chunk (at most the chunk size limit, 64)
    pub pos: usize,
}

/// Where a search in chunk `ci` starts: the hint's index when the hint is in that chunk, else
/// the middle.
fn start_in(ci: usize, hint: Option<Place>) -> usize {
    hint.filter(|h| h.chunk == ci).map_or(CHUNK_MAX / 2, |h| h.pos)
}

/// The first index `i` of sorted `s` with `s[i] >= x` (`s.len()` if none), found by galloping
/// from index `from` (any value): a few comparisons, all near `from`, when the answer is near.
fn partition_from<T: Ord>(s: &[T], x: &T, from: usize) -> usize {
    let n = s.len();
    if n == 0 {
        return 0;
    }
    let from = from.min(n - 1);
    if s[from] < *x {
        // the answer lies after `from`; s[lo - 1] < x throughout
        let (mut lo, mut step) = (from + 1, 1);
        while lo + step - 1 < n && s[lo + step - 1] < *x {
            lo += step;
            step *= 2;
        }
        let hi = (lo + step - 1).min(n);
        lo + s[lo..hi].partition_point(|e| e < x)
    } else {
        // the answer is `from` or before it; s[hi] >= x throughout
        let (mut hi, mut step) = (from, 1);
        while hi >= step && s[hi - step] >= *x {
            hi -= step;
            step *= 2;
        }
        let lo = if hi >= step { hi - step + 1 } else { 0 };
        lo + s[lo..hi].partition_point(|e| e < x)
    }
}

/// The ordered index behind each ranking: a set kept as sorted chunks of at most
/// `CHUNK_MAX` (64) entries plus a dense array of every chunk's last entry.
///
/// Why not `BTreeSet`: an incremental event moves ~20 to 40 ranked keys (a remove and an
/// insert each), and a B-tree of thousands of entries answers each with a walk down four or
/// five levels of separately allocated nodes, a dependent cache miss per level once the ranking
/// outgrows the core's cache. Here an update binary-searches the dense array of chunk ends
/// (a few KB, kept warm by every update) and then one contiguous chunk of at most 1 KB of
/// 16-byte keys, and shifts at most that chunk: two levels whatever the size. Iteration is in
/// order, chunk after chunk.
#[derive(Debug, Clone)]
pub struct RankIndex<T> {
    chunks: Vec<Vec<T>>,
    /// `lasts[i]` = the last (largest) entry of `chunks[i]`; no chunk is empty
    lasts: Vec<T>,
    len: usize,
}

impl<T> Default for RankIndex<T> {
    fn default() -> Self {
        Self { chunks: Vec::new(), lasts: Vec::new(), len: 0 }
    }
}

impl<T: Ord + Copy> RankIndex<T> {
    /// An empty index.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True without entries.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The chunk that holds `x` or would: the first whose last entry is >= x, else the last.
    fn chunk_of(&self, x: &T) -> usize {
        self.lasts.partition_point(|l| l < x).min(self.chunks.len().saturating_sub(1))
    }

    /// [`Self::chunk_of`]`(x)`, searched by galloping from chunk `from` (any index): a few
    /// comparisons when the answer is near `from`, as for a key that moved a little.
    fn chunk_from(&self, x: &T, from: usize) -> usize {
        partition_from(&self.lasts, x, from).min(self.lasts.len().saturating_sub(1))
    }

    /// Starts fetching the entries an insert of `x` reads and shifts: those of its chunk from
    /// its place on (found by a search of the chunk ends, which are kept warm).
    pub fn prefetch_insert(&self, x: &T) {
        if self.chunks.is_empty() {
            return;
        }
        let c = &self.chunks[self.chunk_of(x)];
        prefetch_run(c, 0, c.len());
    }

    /// Starts fetching the entries a removal from `place` reads and shifts: those of its chunk
    /// from that index on.
    pub fn prefetch_remove(&self, place: Place) {
        let Some(c) = self.chunks.get(place.chunk) else { return };
        prefetch_run(c, place.pos, c.len());
    }

    /// Starts fetching the cache line of the entry at `place` (if there is one) into the
    /// core's caches, ahead of a [`Self::replace_near`] with that hint.
    #[inline]
    pub fn prefetch(&self, place: Place) {
        if let Some(x) = self.chunks.get(place.chunk).and_then(|c| c.get(place.pos)) {
            prefetch(x);
        }
    }

    /// Adds `x`; false (and nothing changes) if it is already there.
    pub fn insert(&mut self, x: T) -> bool {
        self.insert_near(x, None).is_some()
    }

    /// [`Self::insert`], searched from `hint` (see [`Self::replace_near`]); where `x` went,
    /// `None` if it was already there.
    pub fn insert_near(&mut self, x: T, hint: Option<Place>) -> Option<Place> {
        if self.chunks.is_empty() {
            self.chunks.push(vec![x]);
            self.lasts.push(x);
            self.len = 1;
            return Some(Place { chunk: 0, pos: 0 });
        }
        let ci = self.locate(&x, hint.map(|h| h.chunk));
        self.insert_in(ci, x, start_in(ci, hint))
    }

    /// The chunk that holds `x` or would: searched from `hint` when there is one.
    fn locate(&self, x: &T, hint: Option<usize>) -> usize {
        match hint {
            Some(h) => self.chunk_from(x, h),
            None => self.chunk_of(x),
        }
    }

    /// Inserts `x` into chunk `ci`, which must be [`Self::chunk_of`]`(x)` (the index is not
    /// empty), its place searched from index `from`; where it is then (`None`: it was there
    /// already).
    fn insert_in(&mut self, ci: usize, x: T, from: usize) -> Option<Place> {
        let c = &mut self.chunks[ci];
        let pos = partition_from(c, &x, from);
        if c.get(pos) == Some(&x) {
            return None;
        }
        c.insert(pos, x);
        self.len += 1;
        if c.len() > CHUNK_MAX {
            let tail = c.split_off(c.len() / 2);
            let into_tail = pos >= c.len();
            // Both halves are non-empty.
            let (head_last, tail_last) = (c[c.len() - 1], tail[tail.len() - 1]);
            self.lasts[ci] = head_last;
            let head = c.len();
            self.chunks.insert(ci + 1, tail);
            self.lasts.insert(ci + 1, tail_last);
            return Some(if into_tail { Place { chunk: ci + 1, pos: pos - head } } else { Place { chunk: ci, pos } });
        }
        self.lasts[ci] = c[c.len() - 1];
        Some(Place { chunk: ci, pos })
    }

    /// Removes `x`; false if it was not there.
    pub fn remove(&mut self, x: &T) -> bool {
        self.remove_near(x, None)
    }

    /// [`Self::remove`], searched from `hint` (see [`Self::replace_near`]).
    pub fn remove_near(&mut self, x: &T, hint: Option<Place>) -> bool {
        if self.chunks.is_empty() {
            return false;
        }
        let Some((ci, pos)) = self.find(x, hint) else { return false };
        self.remove_at(ci, pos);
        true
    }

    /// The chunk and index of `x`, searched from `hint`; `None` if it is not there.
    fn find(&self, x: &T, hint: Option<Place>) -> Option<(usize, usize)> {
        let ci = self.locate(x, hint.map(|h| h.chunk));
        let c = &self.chunks[ci];
        let pos = partition_from(c, x, start_in(ci, hint));
        (c.get(pos) == Some(x)).then_some((ci, pos))
    }

    /// Removes entry `pos` of chunk `ci`.
    fn remove_at(&mut self, ci: usize, pos: usize) {
        let c = &mut self.chunks[ci];
        c.remove(pos);
        self.len -= 1;
        if c.is_empty() {
            self.chunks.remove(ci);
            self.lasts.remove(ci);
            return;
        }
        self.lasts[ci] = c[c.len() - 1];
        // A chunk under a quarter full joins a neighbour when the two fit in one.
        if c.len() < CHUNK_MAX / 4 && self.chunks.len() > 1 {
            let a = if ci + 1 < self.chunks.len() { ci } else { ci - 1 };
            if self.chunks[a].len() + self.chunks[a + 1].len() <= CHUNK_MAX {
                let tail = self.chunks.remove(a + 1);
                self.chunks[a].extend_from_slice(&tail);
                self.lasts.remove(a);
            }
        }
    }

    /// Replaces `old` by `new`; false (and nothing changes) if `old` is not there. When `new`
    /// belongs to the chunk that holds `old` (the usual case: a contribution moves a little),
    /// the entries between the two places shift by one in that chunk, with no second search
    /// and no second cold chunk; otherwise it is a remove and an insert.
    pub fn replace(&mut self, old: &T, new: T) -> bool {
        self.replace_near(old, new, None).is_some()
    }

    /// [`Self::replace`] with `old` searched by galloping from `hint` (any place: a hint only
    /// saves comparisons when it is near, and never changes the result), as a caller that kept
    /// the place an earlier call returned can pass it. A fresh hint finds `old` with one
    /// comparison, and `new`'s place (a contribution moves a little) with a few more in the
    /// same cache lines. Returns where `new` is afterwards (`None`: `old` was not there), the
    /// hint for the next call.
    pub fn replace_near(&mut self, old: &T, new: T, hint: Option<Place>) -> Option<Place> {
        if self.chunks.is_empty() {
            return None;
        }
        let (ci, p) = self.find(old, hint)?;
        if *old == new {
            return Some(Place { chunk: ci, pos: p });
        }
        let fits = (ci == 0 || self.lasts[ci - 1] < new) && (ci + 1 == self.chunks.len() || new <= self.lasts[ci]);
        if !fits {
            // A far move: `old`'s place is known, only `new`'s is searched, from there.
            self.remove_at(ci, p);
            let from = Some(Place { chunk: ci, pos: p });
            return Some(self.insert_near(new, from).unwrap_or_else(|| self.place_of(&new, from)));
        }
        let c = &mut self.chunks[ci];
        let q = partition_from(c, &new, p);
        if c.get(q) == Some(&new) {
            // `new` is already there: what is left to do is removing `old`.
            self.remove_at(ci, p);
            return Some(self.place_of(&new, Some(Place { chunk: ci, pos: q })));
        }
        let pos = if q > p {
            // old < new: c[p + 1..q] move down one place over `old`, `new` goes just above them.
            c.copy_within(p + 1..q, p);
            c[q - 1] = new;
            q - 1
        } else {
            // new < old: c[q..p] move up one place over `old`, `new` goes at q.
            c.copy_within(q..p, q + 1);
            c[q] = new;
            q
        };
        self.lasts[ci] = c[c.len() - 1];
        Some(Place { chunk: ci, pos })
    }

    /// Where `x` is, or would go, searched from `hint` (the index is not empty).
    fn place_of(&self, x: &T, hint: Option<Place>) -> Place {
        let ci = self.locate(x, hint.map(|h| h.chunk));
        Place { chunk: ci, pos: partition_from(&self.chunks[ci], x, start_in(ci, hint)) }
    }

    /// The entries in order.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = &T> + '_ {
        self.chunks.iter().flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::BTreeSet;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn rank_index_equals_a_btree_set(
            ops in proptest::collection::vec((0u8..3, 0u32..400, 0u32..400), 0..3000),
        ) {
            let mut fast = RankIndex::new();
            let mut slow = BTreeSet::new();
            let key = |k: u32| (Key::new(f64::from(k % 97) * 0.5), k);
            for (op, a, b) in ops {
                let (x, y) = (key(a), key(b));
                match op {
                    0 if b % 2 == 0 => prop_assert_eq!(fast.insert(x), slow.insert(x)),
                    0 => {
                        let hint = Place { chunk: b as usize % (fast.lasts.len() + 2), pos: a as usize % (CHUNK_MAX + 3) };
                        let placed = fast.insert_near(x, Some(hint));
                        prop_assert_eq!(placed.is_some(), slow.insert(x));
                        if let Some(pl) = placed {
                            prop_assert_eq!(fast.chunks[pl.chunk].get(pl.pos), Some(&x), "the returned place holds it");
                        }
                    }
                    1 if b % 2 == 0 => prop_assert_eq!(fast.remove(&x), slow.remove(&x)),
                    1 => {
                        let hint = Place { chunk: a as usize % (fast.lasts.len() + 2), pos: b as usize % (CHUNK_MAX + 3) };
                        prop_assert_eq!(fast.remove_near(&x, Some(hint)), slow.remove(&x));
                    }
                    _ => {
                        // Small moves (the same chunk, mostly) and large ones.
                        let y = if b % 2 == 0 { key(a.saturating_add(b % 5)) } else { y };
                        let had = slow.remove(&x);
                        if had {
                            slow.insert(y);
                        }
                        // a hint anywhere (often stale) changes nothing but the search
                        let hint = (b % 7 != 0).then_some(Place {
                            chunk: (a as usize * 31 + b as usize) % (fast.lasts.len() + 2),
                            pos: (a as usize * 17 + b as usize * 5) % (CHUNK_MAX + 3),
                        });
                        let got = fast.replace_near(&x, y, hint);
                        prop_assert_eq!(got.is_some(), had);
                        if let Some(pl) = got {
                            prop_assert_eq!(pl.chunk, fast.chunk_of(&y), "the returned chunk holds new");
                            prop_assert_eq!(fast.chunks[pl.chunk].get(pl.pos), Some(&y), "the returned place holds new");
                        }
                    }
                }
                prop_assert_eq!(fast.len(), slow.len());
            }
            prop_assert!(fast.iter().copied().eq(slow.iter().copied()), "same entries in the same order");
            prop_assert!(fast.lasts.windows(2).all(|l| l[0] < l[1]));
            prop_assert!(fast.iter().rev().copied().eq(slow.iter().rev().copied()));
            prop_assert!(fast.chunks.iter().all(|c| !c.is_empty() && c.len() <= CHUNK_MAX));
            prop_assert!(fast.chunks.iter().zip(&fast.lasts).all(|(c, l)| c.last() == Some(l)));
            // galloping from any chunk finds the chunk a search from scratch finds
            for k in 0..400u32 {
                let x = key(k);
                for from in [0, 1, fast.lasts.len() / 2, fast.lasts.len().saturating_sub(1), fast.lasts.len() + 3] {
                    prop_assert_eq!(fast.chunk_from(&x, from), fast.chunk_of(&x));
                }
                // and from any index of its chunk, the place a search from scratch finds
                if let Some(c) = fast.chunks.get(fast.chunk_of(&x)) {
                    for from in [0, 1, c.len() / 2, c.len().saturating_sub(1), c.len() + 3] {
                        prop_assert_eq!(partition_from(c, &x, from), c.partition_point(|e| e < &x));
                    }
                }
            }
        }
    }

    #[test]
    fn keys_order_totally_and_zero_is_one_value() {
        assert_eq!(Key::new(-0.0), Key::new(0.0));
        assert!(Key::new(1.0) > Key::new(0.5));
    }

    #[test]
    fn add_pick_is_proportional() {
        let keys = [3.0, 1.0, 0.0];
        assert_eq!(pick_add(&keys, 0.0), Some(0));
        assert_eq!(pick_add(&keys, 0.74), Some(0));
        assert_eq!(pick_add(&keys, 0.76), Some(1));
        assert_eq!(pick_add(&keys, 0.999_999), Some(1), "a zero weight is never picked");
        assert_eq!(pick_add(&[0.0, 0.0], 0.9), Some(0));
        assert_eq!(pick_add(&[], 0.5), None);
    }

    #[test]
    fn shed_pick_prefers_small_contributions() {
        // weights 1/1, 1/2, 1/4 (eps is negligible): probabilities 4/7, 2/7, 1/7
        let keys = [1.0, 2.0, 4.0];
        assert_eq!(pick_shed(&keys, 0.0), Some(0));
        assert_eq!(pick_shed(&keys, 0.57), Some(0));
        assert_eq!(pick_shed(&keys, 0.58), Some(1));
        assert_eq!(pick_shed(&keys, 0.85), Some(1));
        assert_eq!(pick_shed(&keys, 0.86), Some(2));
        // an observation that contributes nothing is shed before any that contributes
        assert_eq!(pick_shed(&[3.0, 0.0, 5.0], 0.999), Some(1));
        assert_eq!(pick_shed(&[0.0, 0.0, 0.0], 0.5), Some(1), "uniform when all are zero");
    }
}
