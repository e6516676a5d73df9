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
/// [0, 1). The reference of [`pick_add_in_runs`], which the engine uses.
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
/// [0, 1). The reference of [`pick_shed_in_runs`].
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

/// [`pick_add`] among candidates held in consecutive runs (a ranking's chunks, in ranking
/// order), `key` giving a candidate's key: the candidate picked. One pass sums the keys and
/// notes the running sum at each run's end in `ends`; the walk then reads only the run where the
/// draw falls. When a key is negative the walk's running sum is not the total's (the walk skips
/// such keys), and every candidate is walked as [`pick_add`] walks them. Equal to [`pick_add`]
/// to the candidate (tested).
pub fn pick_add_in_runs<'a, E>(
    runs: impl Iterator<Item = &'a [E]> + Clone,
    key: impl Fn(&E) -> f64 + Copy,
    u: f64,
    ends: &mut Vec<f64>,
) -> Option<&'a E> {
    let first = runs.clone().flatten().next()?;
    let (total, walkable) = sum_runs(runs.clone(), key, ends);
    if total.is_nan() || total <= 0.0 {
        return Some(first);
    }
    if !walkable {
        return pick_weighted_among(runs.flatten().map(|e| (key(e), e)), total, u);
    }
    pick_in_runs(runs, key, total, u, ends)
}

/// [`pick_shed`] among the `n` candidates held in consecutive runs, as [`pick_add_in_runs`]:
/// the mean, then the weights' sum with the running sum at each run's end, then a walk of the
/// one run where the draw falls. Its weights are never negative or NaN (so the walk of every
/// candidate is never needed; it stays for any weights). Equal to [`pick_shed`] to the
/// candidate (tested).
pub fn pick_shed_in_runs<'a, E>(
    runs: impl Iterator<Item = &'a [E]> + Clone,
    key: impl Fn(&E) -> f64 + Copy,
    n: usize,
    u: f64,
    ends: &mut Vec<f64>,
) -> Option<&'a E> {
    if n == 0 {
        return None;
    }
    let mean = runs.clone().flatten().map(key).sum::<f64>() / n as f64;
    if mean.is_nan() || mean <= 0.0 {
        return runs.flatten().nth(((u * n as f64) as usize).min(n - 1));
    }
    let eps = 1e-6 * mean;
    let w = move |e: &E| 1.0 / (key(e).max(0.0) + eps);
    let (total, walkable) = sum_runs(runs.clone(), w, ends);
    if !walkable {
        return pick_weighted_among(runs.flatten().map(|e| (w(e), e)), total, u);
    }
    pick_in_runs(runs, w, total, u, ends)
}

/// The sum of the weights over the runs in order (the fold of [`Iterator::sum`]), the running
/// sum at each run's end in `ends`; and whether every weight is >= 0 (none NaN): then
/// [`pick_weighted`]'s running sum, which skips the weights that are not positive, takes the
/// same values (adding a zero changes no sum's value), so a run's walk can start from the end
/// of the run before.
fn sum_runs<'a, E: 'a>(
    runs: impl Iterator<Item = &'a [E]>,
    weight: impl Fn(&E) -> f64,
    ends: &mut Vec<f64>,
) -> (f64, bool) {
    ends.clear();
    let mut total = -0.0;
    let mut walkable = true;
    for run in runs {
        for e in run {
            let w = weight(e);
            walkable &= w >= 0.0;
            total += w;
        }
        ends.push(total);
    }
    (total, walkable)
}

/// [`pick_weighted`] over runs whose running sums at their ends are `ends` (from [`sum_runs`],
/// every weight >= 0): the first run whose end passes `u * total`, walked from the end of the
/// run before; when rounding pushed the target past the sum, the last candidate with weight
/// (the first when none has any).
fn pick_in_runs<'a, E>(
    runs: impl Iterator<Item = &'a [E]> + Clone,
    weight: impl Fn(&E) -> f64,
    total: f64,
    u: f64,
    ends: &[f64],
) -> Option<&'a E> {
    let target = u * total;
    // (the ends do not decrease: the runs before the pick's end at or below the target)
    let j = ends.partition_point(|&end| end <= target);
    if let Some(run) = runs.clone().nth(j) {
        let mut acc = if j == 0 { 0.0 } else { ends[j - 1] };
        for e in run {
            let w = weight(e);
            if w > 0.0 {
                acc += w;
                if target < acc {
                    return Some(e);
                }
            }
        }
    }
    // (rare: the walk of every candidate passes no target either, and ends at its answer)
    pick_weighted_among(runs.flatten().map(|e| (weight(e), e)), total, u)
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
        /// The picks among candidates in runs equal the definitions' over the list of the keys:
        /// random cuts into runs (empty ones among them); zeros and negative keys among keys of
        /// one scale (1, huge or tiny), and at times one NaN or infinite key.
        #[test]
        fn picks_in_runs_equal_the_definitions(
            unit in proptest::collection::vec(
                proptest::prop_oneof![2 => Just(0.0), 1 => Just(-0.0), 8 => 0.0..1.0f64, 2 => -1.0..0.0f64],
                0..300,
            ),
            scale in proptest::prop_oneof![Just(1.0), Just(1e6), Just(1e-295)],
            odd in proptest::option::of((0usize..300, proptest::prop_oneof![Just(f64::NAN), Just(f64::INFINITY)])),
            cuts in proptest::collection::vec(0usize..60, 0..40),
            u in 0.0..1.0f64,
        ) {
            let mut keys: Vec<f64> = unit.iter().map(|k| k * scale).collect();
            if let Some((at, k)) = odd {
                keys.insert(at.min(keys.len()), k);
            }
            assert_picks_in_runs(&keys, &cuts, u)?;
        }

        /// The same where the draw falls exactly on a run's end: small integer keys whose sum
        /// is a power of two and a draw of a whole number over it (every sum exact).
        #[test]
        fn picks_in_runs_equal_the_definitions_on_run_ends(
            small in proptest::collection::vec(0u8..4, 1..200),
            cuts in proptest::collection::vec(0usize..30, 1..40),
            at_end in 0usize..40,
            whole in 0u32..1024,
        ) {
            let mut keys: Vec<f64> = small.iter().map(|&k| f64::from(k)).collect();
            let sum: f64 = keys.iter().sum();
            let total = (sum + 1.0).log2().ceil().exp2();
            keys.push(total - sum);
            // the draw: the running sum at the end of one of the runs, or any whole number
            let mut end = 0.0;
            let mut at = 0;
            for &c in cuts.iter().take(at_end % cuts.len() + 1) {
                let next = (at + c).min(keys.len());
                end += keys[at..next].iter().sum::<f64>();
                at = next;
            }
            let draw = if whole % 2 == 0 { end } else { f64::from(whole) % total };
            assert_picks_in_runs(&keys, &cuts, draw / total)?;
        }
    }

    /// [`pick_add_in_runs`] and [`pick_shed_in_runs`] over `keys` cut into runs of the lengths
    /// `cuts` (and the rest) pick what [`pick_add`] and [`pick_shed`] pick over `keys`.
    fn assert_picks_in_runs(keys: &[f64], cuts: &[usize], u: f64) -> Result<(), proptest::test_runner::TestCaseError> {
        let entries: Vec<(f64, usize)> = keys.iter().copied().zip(0..).collect();
        let mut runs = Vec::new();
        let mut at = 0;
        for &c in cuts {
            let end = (at + c).min(entries.len());
            runs.push(&entries[at..end]);
            at = end;
        }
        runs.push(&entries[at..]);
        let mut ends = Vec::new();
        let key = |e: &(f64, usize)| e.0;
        let add = pick_add_in_runs(runs.iter().copied(), key, u, &mut ends).map(|e| e.1);
        proptest::prop_assert_eq!(add, pick_add(keys, u), "add, u = {}", u);
        let shed = pick_shed_in_runs(runs.iter().copied(), key, keys.len(), u, &mut ends).map(|e| e.1);
        proptest::prop_assert_eq!(shed, pick_shed(keys, u), "shed, u = {}", u);
        Ok(())
    }

    #[test]
    fn a_negative_key_before_the_run_of_the_pick_is_skipped_as_the_definition_skips_it() {
        let keys = [-0.5, 1.0, 1.0];
        assert_eq!(pick_add(&keys, 0.5), Some(1));
        assert_picks_in_runs(&keys, &[1], 0.5).expect("the definition's picks");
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
