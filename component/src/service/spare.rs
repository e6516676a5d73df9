//! The ranking sample loaned ahead. After a batch the service loans a ranking sample and writes it
//! once (so its cache lines are the service core's, not the host's that read the chunk last); the
//! next batch's ranking (ranked entries and the changed windows' values) is written into it when
//! it fits, so the loan (the publisher reclaiming the chunks hosts returned) and the first touch
//! of the chunk happen between batches instead of between an event and its answer. The spare is
//! as long as the longest of the recent rankings (this round of [`HIGH_WATER_ROUNDS`] and the
//! one before), rounded up to [`SPARE_STEP`] elements, within the publisher's slice limit:
//! windows of changing size, an observation's block clipped at the grid's edge or not, still fit,
//! and the slice a host gets may end in unused elements. No longer than that: writing the spare
//! moves each of its cache lines from the host's core (which read the chunk last) to the
//! service's, and the host's next message waits while it does. A ranking that does not fit is
//! loaned when needed.

use covrank_ipc_types as wire;

use super::{Ports, RankingSample};

/// Rankings per round of the spare's high-water mark.
const HIGH_WATER_ROUNDS: u32 = 64;
/// The spare's length is a multiple of this many elements (8 x 24 B: three cache lines).
const SPARE_STEP: usize = 8;

/// The ranking sample loaned ahead and the length to loan next.
pub(super) struct Spares {
    ranking: Option<RankingSample>,
    next_len: usize,
    /// the rankings publisher's slice limit (a longer loan would grow its segment)
    max_len: usize,
    recent: RecentLongest,
}

/// The longest of the recent rankings: of this round of [`HIGH_WATER_ROUNDS`] and the round
/// before it.
#[derive(Debug, Default)]
struct RecentLongest {
    before: usize,
    this_round: usize,
    count: u32,
}

impl RecentLongest {
    /// Notes a ranking of `len` elements; returns the longest recent one.
    fn note(&mut self, len: usize) -> usize {
        self.this_round = self.this_round.max(len);
        let longest = self.this_round.max(self.before);
        self.count += 1;
        if self.count == HIGH_WATER_ROUNDS {
            self.before = std::mem::take(&mut self.this_round);
            self.count = 0;
        }
        longest
    }
}

impl Spares {
    /// No spare yet; spares of at most `max_len` elements.
    pub(super) fn new(max_len: usize) -> Self {
        Self { ranking: None, next_len: 0, max_len, recent: RecentLongest::default() }
    }

    /// The ranking sample loaned ahead when `len` elements fit in it (a smaller one is given
    /// back); the next spare fits the longest recent ranking.
    pub(super) fn ranking(&mut self, len: usize) -> Option<RankingSample> {
        self.next_len = spare_len(self.recent.note(len), self.max_len);
        self.ranking.take().filter(|s| s.payload().len() >= len)
    }

    /// Gives the ranking sample back (before a full ranking, which may need a larger segment).
    pub(super) fn release_ranking(&mut self) {
        self.ranking = None;
    }

    /// Loans what is missing (after a batch, off the path from an event to its answer).
    pub(super) fn refill(&mut self, ports: &Ports) {
        if self.ranking.is_none() && self.next_len > 0 {
            self.ranking = ports
                .rankings
                .loan_slice_uninit(self.next_len)
                .ok()
                .map(|s| s.write_from_fn(|_| wire::RankEntry::default()));
        }
    }
}

/// The spare's length for a ranking of `len` elements: `len` rounded up to [`SPARE_STEP`], within
/// `max_len` (never below `len`).
fn spare_len(len: usize, max_len: usize) -> usize {
    len.max(1).checked_next_multiple_of(SPARE_STEP).unwrap_or(len).min(max_len).max(len)
}

#[cfg(test)]
mod tests {
    use super::{HIGH_WATER_ROUNDS, RecentLongest, spare_len};

    #[test]
    fn the_spare_fits_the_longest_recent_ranking_and_forgets_old_ones() {
        let mut recent = RecentLongest::default();
        assert_eq!(recent.note(240), 240);
        // a shorter ranking (a block clipped at the grid's edge) leaves room for the long one
        assert_eq!(recent.note(100), 240);
        // the long one is remembered through the next round, then forgotten
        for _ in 2..HIGH_WATER_ROUNDS {
            assert_eq!(recent.note(100), 240);
        }
        for _ in 0..HIGH_WATER_ROUNDS {
            assert_eq!(recent.note(100), 240);
        }
        assert_eq!(recent.note(100), 100);
        assert_eq!(recent.note(300), 300);
    }

    #[test]
    fn a_spare_fits_the_ranking_and_stays_within_the_limit() {
        assert_eq!(spare_len(64, 1000), 64);
        assert_eq!(spare_len(65, 1000), 72);
        assert_eq!(spare_len(293, 1000), 296);
        assert_eq!(spare_len(998, 1000), 1000);
        assert_eq!(spare_len(1500, 1000), 1500);
        assert_eq!(spare_len(0, 1000), 8);
    }
}
