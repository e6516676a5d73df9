//! The engine's rankings: the requested and pending [`RankIndex`]es (and, under
//! [`RankBy::PerUnitCost`], the requested one by raw contribution for the upper bound), kept
//! in step with the hot records, whose ranking place they keep as the search hint.
//!
//! Invariant: a requested observation has exactly one entry in `requested` (and one in
//! `requested_raw` under per-unit-cost keys), a pending one exactly one in `pending`, both
//! keyed by the contribution in its hot record; committed and executed ones have none.

use std::cmp::Reverse;

use super::super::event::ObsId;
use super::super::lifecycle::ObsState;
use super::super::rank_index::RankIndex;
use super::super::ranking::{Key, RankBy, key_of};
use super::slots::{Hot, Kept};

/// The requested and pending rankings.
#[derive(Debug)]
pub(super) struct Rankings {
    rank_by: RankBy,
    requested: RankIndex<(Reverse<Key>, ObsId)>,
    /// requested by raw contribution, kept only under RankBy::PerUnitCost (for upper_bound)
    requested_raw: RankIndex<(Reverse<Key>, ObsId)>,
    pending: RankIndex<(Key, ObsId)>,
}

impl Rankings {
    /// Empty rankings keyed as `rank_by` says.
    pub(super) fn new(rank_by: RankBy) -> Self {
        Rankings { rank_by, requested: RankIndex::new(), requested_raw: RankIndex::new(), pending: RankIndex::new() }
    }

    /// The ranking key of contribution `c` for the observation of `kept` (its cost is read
    /// only for per-unit-cost keys).
    #[inline]
    pub(super) fn key(&self, kept: &Kept, c: f64) -> Key {
        Key::new(match self.rank_by {
            RankBy::Contribution => c,
            RankBy::PerUnitCost => key_of(RankBy::PerUnitCost, c, kept.cost),
        })
    }

    /// Inserts the observation of `h` into the ranking of its state with the contribution in
    /// `h` (it must not be ranked), keeping where it went in `h`.
    #[inline]
    pub(super) fn insert(&mut self, h: &mut Hot, kept: &Kept) {
        let k = self.key(kept, h.contribution);
        let placed = match h.state {
            ObsState::Requested => {
                let placed = self.requested.insert_near((Reverse(k), h.id), None);
                if self.rank_by != RankBy::Contribution {
                    self.requested_raw.insert((Reverse(Key::new(h.contribution)), h.id));
                }
                placed
            }
            ObsState::Pending => self.pending.insert_near((k, h.id), None),
            _ => None,
        };
        h.set_rank_place(placed);
    }

    /// Removes the observation of `h` from the ranking of its state.
    #[inline]
    pub(super) fn remove(&mut self, h: &Hot, kept: &Kept) {
        let hint = Some(h.rank_place());
        let k = self.key(kept, h.contribution);
        match h.state {
            ObsState::Requested => {
                self.requested.remove_near(&(Reverse(k), h.id), hint);
                if self.rank_by != RankBy::Contribution {
                    self.requested_raw.remove(&(Reverse(Key::new(h.contribution)), h.id));
                }
            }
            ObsState::Pending => {
                self.pending.remove_near(&(k, h.id), hint);
            }
            _ => {}
        }
    }

    /// Sets the contribution of the ranked observation of `h` to `c`, moving its entry.
    #[inline]
    pub(super) fn replace(&mut self, h: &mut Hot, kept: &Kept, c: f64) {
        let hint = Some(h.rank_place());
        let (old, id) = (h.contribution, h.id);
        let (ko, kn) = (self.key(kept, old), self.key(kept, c));
        h.contribution = c;
        let placed = match h.state {
            ObsState::Requested => {
                let placed = self.requested.replace_near(&(Reverse(ko), id), (Reverse(kn), id), hint);
                if self.rank_by != RankBy::Contribution {
                    self.requested_raw.replace(&(Reverse(Key::new(old)), id), (Reverse(Key::new(c)), id));
                }
                placed
            }
            ObsState::Pending => self.pending.replace_near(&(ko, id), (kn, id), hint),
            _ => None,
        };
        h.set_rank_place(placed);
    }

    /// Starts fetching the ranking entry of `h` (where it was last placed) ahead of a
    /// [`Self::replace`].
    #[inline]
    pub(super) fn prefetch(&self, h: &Hot) {
        let place = h.rank_place();
        match h.state {
            ObsState::Requested => self.requested.prefetch(place),
            ObsState::Pending => self.pending.prefetch(place),
            _ => {}
        }
    }

    /// Starts fetching what the schedule of the requested observation of `h` reads of the
    /// rankings: the requested entry it leaves and, when its pending key is known (`executed`,
    /// its kept c(o, E)), the pending entries around where it will go.
    pub(super) fn prefetch_schedule(&self, h: &Hot, kept: &Kept, executed: Option<f64>) {
        self.requested.prefetch_remove(h.rank_place());
        if let Some(c) = executed {
            self.pending.prefetch_insert(&(self.key(kept, c), h.id));
        }
    }

    /// The requested ids, highest key first.
    pub(super) fn requested_ids(&self) -> impl Iterator<Item = ObsId> + '_ {
        self.requested.iter().map(|(_, id)| *id)
    }

    /// The pending ids, lowest key first.
    pub(super) fn pending_ids(&self) -> impl Iterator<Item = ObsId> + '_ {
        self.pending.iter().map(|(_, id)| *id)
    }

    /// The requested (key, id) in ranking order, in the runs the ranking keeps them in (a pick
    /// reads them more than once and copies nothing).
    pub(super) fn requested_runs(&self) -> impl Iterator<Item = &[(Reverse<Key>, ObsId)]> + Clone + '_ {
        self.requested.runs()
    }

    /// The pending (key, id) in ranking order, in runs.
    pub(super) fn pending_runs(&self) -> impl Iterator<Item = &[(Key, ObsId)]> + Clone + '_ {
        self.pending.runs()
    }

    /// How many pending observations are ranked.
    pub(super) fn pending_len(&self) -> usize {
        self.pending.len()
    }

    /// The sum of the `k` largest raw requested contributions.
    pub(super) fn top_requested_sum(&self, k: usize) -> f64 {
        // Under RankBy::Contribution the ranking itself is ordered by raw contribution.
        let raw = match self.rank_by {
            RankBy::Contribution => &self.requested,
            RankBy::PerUnitCost => &self.requested_raw,
        };
        raw.iter().take(k).map(|(Reverse(c), _)| c.0).sum::<f64>()
    }

    /// No requested observation?
    pub(super) fn no_requested(&self) -> bool {
        self.requested.is_empty()
    }

    /// No pending observation?
    pub(super) fn no_pending(&self) -> bool {
        self.pending.is_empty()
    }
}
