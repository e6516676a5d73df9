//! The ordered index behind each ranking ([`RankIndex`]): sorted chunks with a dense array of
//! chunk ends, searched by galloping from the place an entry was last seen.
//!
//! Chunks hold at most 64 keys, so an update is two levels at any size (the chunk ends, then
//! one chunk), and a moved key that stays in its chunk shifts within it. The engine keeps each
//! entry's [`Place`] (chunk and index) in the observation's hot record as a hint for the
//! `*_near` calls: a fresh hint finds the entry with one comparison and its new place a few
//! entries away; a stale hint costs steps, never a wrong answer (a property test gives random
//! hints and compares with a `BTreeSet`); a move to another chunk gallops from the old one.

use super::prefetch::{prefetch, prefetch_run};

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
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = &T> + Clone + '_ {
        self.chunks.iter().flatten()
    }

    /// The entries in order, as the consecutive runs the index keeps them in (none empty).
    pub fn runs(&self) -> impl Iterator<Item = &[T]> + Clone + '_ {
        self.chunks.iter().map(Vec::as_slice)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ranking::Key;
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
}
