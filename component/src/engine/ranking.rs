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
//! * Shed: candidate i (pending, in ranking order) has weight w_i = 1 / (1 + key_i / mean(key)),
//!   picked with probability w_i / sum(w). The weight decreases with the key, is 1 for a key of 0
//!   and 1/2 for an average key, does not depend on the unit of the key, and never vanishes
//!   (every candidate keeps a chance, as the paper wants to avoid getting stuck). When every key
//!   is 0 the pick is uniform.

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
    let w = |k: f64| 1.0 / (1.0 + k / mean);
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

#[cfg(test)]
mod tests {
    use super::*;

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
        // mean 1, weights 1/(1+0)=1, 1/(1+2)=1/3; total 4/3
        let keys = [0.0, 2.0];
        assert_eq!(pick_shed(&keys, 0.74), Some(0));
        assert_eq!(pick_shed(&keys, 0.76), Some(1));
        assert_eq!(pick_shed(&[0.0, 0.0, 0.0], 0.5), Some(1), "uniform when all are zero");
    }
}
