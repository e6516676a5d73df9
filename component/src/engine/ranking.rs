//! Ranking vocabulary: totally ordered keys, configuration and the probabilistic pick formulas
//! (the ordered index itself is [`super::rank_index::RankIndex`]).
//!
//! * Requested observations are ordered by key highest first, ties by lower id first.
//! * Pending observations are ordered by key lowest first, ties by lower id first.
//! * The key is the contribution (c(o, P) for requested; c(o, E) or the removal loss for pending)
//!   or, under [`RankBy::PerUnitCost`], that contribution divided by the observation's cost
//!   (applied to both rankings; [`RankEntry::contribution`] stays the raw contribution).
//! * Keys are ordered by `f64::total_cmp` with -0.0 normalised to 0.0 ([`Key`]), so equal
//!   contributions tie and the id decides.
//! * Only pending observations are ranked for shedding (committed ones are in P but never
//!   offered). Under [`ShedMode::RemovalLoss`] the key is score(P) - score(P without o), the
//!   true loss; the paper's rule, the default, is c(o, E).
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
//!   A flatter weight such as 1 / (1 + key / mean) would shed good observations about as often
//!   as poor ones, which a planner that repairs often cannot afford.

use std::cmp::Ordering;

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

impl RankBy {
    /// The name as used on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            RankBy::Contribution => "contribution",
            RankBy::PerUnitCost => "per_unit_cost",
        }
    }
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

/// The add pick, as defined: index into `keys` (in ranking order) for a uniform draw `u` in
/// [0, 1). The reference of [`pick_add_among`], which the engine uses.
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

/// The shed pick, as defined: index into `keys` (in ranking order) for a uniform draw `u` in
/// [0, 1). The reference of [`pick_shed_among`].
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

/// [`pick_add`] among `(key, candidate)` pairs in ranking order: the candidate picked. The
/// pairs are read twice (the sum, then the walk to the pick) and never copied, so that the
/// engine passes its ranking's own iterator instead of a list of every key; the arithmetic is
/// [`pick_add`]'s, in the same order (equal to the bit, tested).
pub fn pick_add_among<T: Copy>(candidates: impl Iterator<Item = (f64, T)> + Clone, u: f64) -> Option<T> {
    let (_, first) = candidates.clone().next()?;
    let total: f64 = candidates.clone().map(|(k, _)| k).sum();
    if total.is_nan() || total <= 0.0 {
        return Some(first);
    }
    pick_weighted_among(candidates, total, u)
}

/// [`pick_shed`] among the `n` `(key, candidate)` pairs in ranking order: the candidate picked
/// (read three times, never copied; see [`pick_add_among`]).
pub fn pick_shed_among<T: Copy>(candidates: impl Iterator<Item = (f64, T)> + Clone, n: usize, u: f64) -> Option<T> {
    if n == 0 {
        return None;
    }
    let mean = candidates.clone().map(|(k, _)| k).sum::<f64>() / n as f64;
    if mean.is_nan() || mean <= 0.0 {
        return candidates.map(|(_, c)| c).nth(((u * n as f64) as usize).min(n - 1));
    }
    let eps = 1e-6 * mean;
    let w = move |k: f64| 1.0 / (k.max(0.0) + eps);
    let total: f64 = candidates.clone().map(|(k, _)| w(k)).sum();
    pick_weighted_among(candidates.map(|(k, c)| (w(k), c)), total, u)
}

/// [`pick_weighted`] among candidates: the first at which the running sum of the weights passes
/// `u * total`; when rounding pushed the target past the sum, the last with weight (the first
/// when none has any).
fn pick_weighted_among<T: Copy>(weighted: impl Iterator<Item = (f64, T)>, total: f64, u: f64) -> Option<T> {
    let target = u * total;
    let mut acc = 0.0;
    let (mut first, mut last_positive) = (None, None);
    for (w, c) in weighted {
        first.get_or_insert(c);
        if w > 0.0 {
            last_positive = Some(c);
            acc += w;
            if target < acc {
                return Some(c);
            }
        }
    }
    last_positive.or(first)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::Just;

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(512))]
        /// The picks among candidates equal the definitions' over a list of the keys, to the
        /// candidate: zeros, ties, a single candidate, tiny and huge keys.
        #[test]
        fn picks_among_candidates_equal_the_definitions(
            keys in proptest::collection::vec(
                proptest::prop_oneof![Just(0.0), 0.0..1.0f64, 0.0..1e6f64, 1e-300..1e-290f64, Just(f64::NAN)],
                0..300,
            ),
            u in 0.0..1.0f64,
        ) {
            let candidates = keys.iter().copied().zip(100u32..);
            let id = |i: Option<usize>| i.map(|i| 100 + i as u32);
            proptest::prop_assert_eq!(pick_add_among(candidates.clone(), u), id(pick_add(&keys, u)));
            proptest::prop_assert_eq!(pick_shed_among(candidates, keys.len(), u), id(pick_shed(&keys, u)));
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
