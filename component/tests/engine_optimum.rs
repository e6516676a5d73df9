//! Greedy (lazy, CELF) against the exhaustive optimum on small instances: the greedy gain is at
//! least (1 - 1/e) of the optimal gain (monotone submodularity); the upper bound holds.

mod engine_support;

use covrank_component::engine::optimum::{OptimumError, exhaustive, greedy};
use covrank_component::engine::{CoverageEngine, Event, Grid};
use engine_support::{config, instruments, random_terrain, spec};
use proptest::prelude::*;

fn instance(seed: u64, n: usize, planned: usize) -> CoverageEngine {
    let t = random_terrain(28, 28, seed, 0.0);
    let p = Grid::filled(*t.geometry(), 1.0f32);
    let mut e = CoverageEngine::new(t, p, instruments(), config()).expect("engine");
    let mut s = seed | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for id in 0..(n + planned) as u32 {
        let ev =
            Event::Add(spec(id, (next() * 3.0) as u16, 0.5 + 13.0 * next(), 0.5 + 13.0 * next(), 360.0 * next(), 1.0));
        e.apply(&ev).expect("add");
    }
    for id in n as u32..(n + planned) as u32 {
        e.apply(&Event::Schedule(id)).expect("schedule");
    }
    e
}

#[test]
fn greedy_is_within_one_minus_one_over_e_of_the_optimum() {
    let bound = 1.0 - (-1.0f64).exp();
    let mut worst = f64::INFINITY;
    let mut optimal_hits = 0;
    let cases = 12;
    for seed in 0..cases {
        let e = instance(seed * 7919 + 1, 10, 2);
        for k in [1, 2, 3, 4] {
            let g = greedy(&e, k);
            let o = exhaustive(&e, k, 10_000).expect("small");
            let base = e.pending_score();
            let (gg, og) = (g.score - base, o.score - base);
            assert!(og + 1e-6 >= gg, "the optimum is at least greedy: {og} vs {gg}");
            assert!(o.score <= e.upper_bound(k) + 1e-6, "upper bound holds: {} > {}", o.score, e.upper_bound(k));
            if og > 0.0 {
                let ratio = gg / og;
                worst = worst.min(ratio);
                assert!(ratio >= bound - 1e-9, "greedy/optimum {ratio} below 1 - 1/e (seed {seed}, k {k})");
                if ratio > 1.0 - 1e-9 {
                    optimal_hits += 1;
                }
            }
            if k == 1 {
                let top = e.requested_ranking().next().expect("candidates");
                assert!((gg - top.contribution).abs() < 1e-6, "greedy's first pick is the ranking's top");
            }
        }
    }
    // The figure the brief asks for (visible with --nocapture).
    eprintln!("greedy/optimum over {} instances x k=1..4: worst ratio {worst:.4}, optimal in {optimal_hits}", cases);
    assert!(worst.is_finite());
}

#[test]
fn exhaustive_refuses_large_instances() {
    let e = instance(3, 10, 0);
    assert!(matches!(exhaustive(&e, 5, 100), Err(OptimumError::TooLarge { n: 10, k: 5, subsets: 252, .. })));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]
    /// Lazy greedy picks what plain greedy (schedule the top of the ranking, repeat) picks.
    #[test]
    fn lazy_greedy_equals_plain_greedy(seed in any::<u64>(), k in 1usize..5) {
        let mut e = instance(seed, 9, 1);
        let g = greedy(&e, k);
        for (i, &id) in g.ids.iter().enumerate() {
            let top = e.requested_ranking().next().expect("candidate");
            let c = e.contribution(id).expect("known");
            prop_assert!((c - top.contribution).abs() <= 1e-9 * top.contribution.max(1.0), "pick {i}: {id} has {c}, top {}", top.contribution);
            e.apply(&Event::Schedule(id)).expect("schedule");
        }
        prop_assert!((e.pending_score() - g.score).abs() <= 1e-6 * g.score.max(1.0));
    }
}
