//! The engine's own tests: behaviour through the public surface, and the invariants of the
//! slot store, the delta re-scores and the prefetch passes through its internals.

use super::rescore::REFRESH_AFTER_DELTAS;
use super::slots::Neighbour;
use super::*;
use crate::engine::coverage::{contribution, contribution_of};
use crate::engine::event::same_bits;
use crate::engine::grid::{CellWindow, GridPatch};
use crate::engine::math::Point2;
use crate::engine::ranking::{RankBy, ShedMode};

fn flat(n: usize) -> CoverageEngine {
    let g = GridGeometry::new(n, n, 0.5, 0.0, n as Real * 0.5).expect("valid");
    CoverageEngine::new(Grid::filled(g, 0.0), Grid::filled(g, 1.0), vec![Instrument::navcam()], EngineConfig::default())
        .expect("engine")
}

fn at(id: ObsId, x: Real, y: Real) -> Event {
    Event::Add(ObservationSpec { id, instrument: 0, position: Point2::new(x, y), azimuth_deg: 0.0, cost: 1.0 })
}

#[test]
fn identical_observations_add_nothing_to_each_other() {
    let mut e = flat(48);
    e.apply(&at(1, 12.1, 12.1)).expect("add");
    e.apply(&at(2, 12.1, 12.1)).expect("add");
    let total = e.overlay(1).expect("exists").total();
    assert!(total > 0.0);
    assert_eq!(e.contribution(1), Some(total));
    e.apply(&Event::Schedule(1)).expect("schedule");
    assert!((e.pending_score() - total).abs() < 1e-9);
    assert_eq!(e.contribution(2), Some(0.0), "a copy of a planned panorama adds nothing");
    assert_eq!(e.contribution(1), Some(total), "c(o, E) with E empty");
    assert_eq!(e.upper_bound(5), e.pending_score());
    e.apply(&Event::Commit(1)).expect("commit");
    assert_eq!(e.pending_ranking().count(), 0, "committed observations are not offered for shedding");
    e.apply(&Event::Execute(1)).expect("execute");
    assert_eq!(e.executed_score(), e.pending_score());
    e.apply(&Event::Withdraw(2)).expect("withdraw");
    assert_eq!(e.counts(), StateCounts { requested: 0, pending: 0, committed: 0, executed: 1 });
}

#[test]
fn the_matrix_versions_move_exactly_when_the_matrices_change() {
    let mut e = flat(48);
    let versions = |e: &CoverageEngine| (e.executed_version(), e.pending_version());
    let (mut last_e, mut last_p) = (e.executed_matrix().clone(), e.pending_matrix().clone());
    let mut last = versions(&e);
    let events = [
        at(1, 12.1, 12.1),
        at(2, 12.1, 12.1),
        at(3, 14.6, 12.1),
        Event::Schedule(1),
        // a copy of a planned panorama raises no cell of P
        Event::Schedule(2),
        Event::Commit(1),
        Event::Execute(1),
        Event::Schedule(3),
        Event::Unschedule(3),
        // P keeps 1's cells through 2 (and E): no cell of P falls
        Event::Unschedule(2),
        Event::TerrainPatch(GridPatch {
            window: CellWindow { row0: 20, col0: 30, rows: 3, cols: 3 },
            values: vec![1.5; 9],
        }),
        Event::PriorityPatch(GridPatch {
            window: CellWindow { row0: 20, col0: 20, rows: 2, cols: 2 },
            values: vec![0.5; 4],
        }),
    ];
    let mut moved = (0, 0);
    for ev in &events {
        e.apply(ev).expect("valid");
        let now = versions(&e);
        let (e_changed, p_changed) =
            (!same_bits(&last_e, e.executed_matrix()), !same_bits(&last_p, e.pending_matrix()));
        assert_eq!(now.0 > last.0, e_changed, "E version after {ev:?}");
        assert_eq!(now.1 > last.1, p_changed, "P version after {ev:?}");
        assert!(now.0 >= last.0 && now.1 >= last.1, "versions never fall");
        // every cell the event changed lies in the block it reports (none after a patch)
        let block = e.last_event_block();
        assert_eq!(block.is_none(), matches!(ev, Event::TerrainPatch(_) | Event::PriorityPatch(_)), "{ev:?}");
        if let Some(b) = block {
            let g = *e.geometry();
            for (before, after) in [(&last_e, e.executed_matrix()), (&last_p, e.pending_matrix())] {
                for (k, (x, y)) in before.data().iter().zip(after.data()).enumerate() {
                    let (row, col) = (k / g.cols, k % g.cols);
                    let inside = (b.row0..b.row0 + b.rows).contains(&row) && (b.col0..b.col0 + b.cols).contains(&col);
                    assert!(inside || x.to_bits() == y.to_bits(), "{ev:?} changed ({row}, {col}) outside {b:?}");
                }
            }
        }
        moved = (moved.0 + usize::from(e_changed), moved.1 + usize::from(p_changed));
        (last_e, last_p, last) = (e.executed_matrix().clone(), e.pending_matrix().clone(), now);
    }
    assert!(moved.0 >= 2 && moved.1 >= 3, "the sequence changes E and P several times ({moved:?})");
    assert!(moved.1 < events.len(), "and leaves P alone on some events");
}

#[test]
fn a_terrain_patch_under_the_observer_changes_its_own_ground() {
    let mut e = flat(48);
    e.apply(&at(1, 12.1, 12.1)).expect("add");
    e.apply(&Event::Schedule(1)).expect("schedule");
    let before = e.pending_score();
    let (r, c) = e.geometry().cell_of(&Point2::new(12.1, 12.1)).expect("inside");
    let w = CellWindow { row0: r, col0: c, rows: 1, cols: 1 };
    e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![f32::NAN] })).expect("unknown is allowed");
    assert_eq!(e.pending_score(), 0.0, "no ground, no eye, no coverage");
    e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![-3.0] })).expect("a pit");
    assert!(e.pending_score() < before, "an eye 3 m lower sees less");
    e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![0.0] })).expect("restored");
    assert!((e.pending_score() - before).abs() < 1e-6 * before);
}

#[test]
fn a_priority_patch_reweights_the_stored_quality() {
    let mut e = flat(48);
    e.apply(&at(1, 12.1, 12.1)).expect("add");
    let q = e.overlay(1).expect("exists").quality.clone();
    let w = e.overlay(1).expect("exists").window;
    let patch = GridPatch { window: w, values: vec![0.25; w.len()] };
    e.apply(&Event::PriorityPatch(patch)).expect("valid weights");
    let ov = e.overlay(1).expect("exists");
    assert_eq!(ov.quality, q, "visibility and quality are kept");
    assert!(ov.value.iter().zip(&q).all(|(v, q)| *v == q * 0.25));
    assert!((e.contribution(1).expect("exists") - ov.total()).abs() < 1e-9);
}

#[test]
fn removal_loss_counts_only_what_nobody_else_covers() {
    let g = GridGeometry::new(48, 48, 0.5, 0.0, 24.0).expect("valid");
    let config = EngineConfig { shed_mode: ShedMode::RemovalLoss, ..EngineConfig::default() };
    let mut e = CoverageEngine::new(Grid::filled(g, 0.0), Grid::filled(g, 1.0), vec![Instrument::navcam()], config)
        .expect("engine");
    e.apply(&at(1, 12.1, 12.1)).expect("add");
    e.apply(&at(2, 12.1, 12.1)).expect("add");
    e.apply(&Event::Schedule(1)).expect("schedule");
    let alone = e.contribution(1).expect("exists");
    assert!(alone > 0.0);
    e.apply(&Event::Schedule(2)).expect("schedule");
    assert_eq!(e.contribution(1), Some(0.0), "its twin covers everything");
    assert_eq!(e.contribution(2), Some(0.0));
    e.apply(&Event::Withdraw(2)).expect("withdraw");
    assert_eq!(e.contribution(1), Some(alone));
}

#[test]
fn delta_updates_stay_equal_to_full_sums_past_the_refresh() {
    let mut e = flat(48);
    e.apply(&at(1, 12.1, 12.1)).expect("add");
    e.apply(&at(2, 14.3, 11.2)).expect("add");
    e.apply(&at(3, 9.7, 13.9)).expect("add");
    e.apply(&Event::Schedule(3)).expect("schedule");
    for i in 0..3 * REFRESH_AFTER_DELTAS + 5 {
        e.apply(&Event::Schedule(2)).expect("schedule");
        let full = contribution(e.overlay(1).expect("exists"), e.pending_matrix());
        let kept = e.contribution(1).expect("exists");
        assert!((kept - full).abs() <= 1e-9 * full.max(1.0), "step {i}: kept {kept} vs full {full}");
        e.apply(&Event::Unschedule(2)).expect("unschedule");
    }
    let deltas = e.store.slot(1).map(|s| e.store.hot[s].deltas).expect("exists");
    assert!(deltas < REFRESH_AFTER_DELTAS, "the running sum was refreshed ({deltas} deltas pending)");
}

/// Executes move the kept c(o, E) of their neighbours by the exact change (whatever their
/// state), drop it once it took REFRESH_AFTER_DELTAS moves, and the pending ranking reads
/// it: scheduling the observation at any point ranks it by the full c(o, E).
#[test]
fn kept_exec_contributions_follow_executes_and_are_dropped_past_the_refresh() {
    let mut e = flat(64);
    e.apply(&at(1, 16.1, 15.9)).expect("add");
    let s1 = e.store.slot(1).expect("exists");
    let (mut moved, mut dropped) = (0usize, false);
    for k in 0..2 * REFRESH_AFTER_DELTAS as u32 + 8 {
        let a = (k as Real * 7.3).to_radians();
        let id = 100 + k;
        e.apply(&at(id, 16.0 + 10.0 * a.cos(), 16.0 + 10.0 * a.sin())).expect("add");
        for ev in [Event::Schedule(id), Event::Commit(id), Event::Execute(id)] {
            e.apply(&ev).expect("lifecycle");
        }
        let h = e.store.kept[s1];
        let full = contribution(e.overlay(1).expect("exists"), e.executed_matrix());
        if !h.knows_executed() {
            dropped = true;
        } else {
            assert!(h.executed_moves < REFRESH_AFTER_DELTAS, "step {k}: {} moves", h.executed_moves);
            assert!(
                (h.executed_contribution - full).abs() <= 1e-12 * full.max(1.0),
                "step {k}: kept {} vs {full}",
                h.executed_contribution
            );
            moved = moved.max(usize::from(h.executed_moves));
        }
        if k % 9 == 4 {
            // ranked as pending by c(o, E), then back
            e.apply(&Event::Schedule(1)).expect("schedule");
            let got = e.pending_ranking().find(|r| r.id == 1).expect("ranked").contribution;
            assert!((got - full).abs() <= 1e-12 * full.max(1.0), "step {k}: ranked {got} vs {full}");
            e.apply(&Event::Unschedule(1)).expect("unschedule");
        }
    }
    assert!(moved > 4, "executes moved the kept c(o, E) ({moved} moves at most)");
    assert!(dropped, "the kept c(o, E) was dropped past the refresh");
    e.apply(&Event::Schedule(1)).expect("schedule");
    assert!(e.store.kept[s1].knows_executed(), "summed again when needed");
}

/// The arena copy of every live overlay equals the overlay and every neighbour list equals
/// the index query around the block, through withdrawals (freed
/// slots reused, the arena compacted), terrain and priority patches.
#[test]
fn the_value_arena_and_the_neighbour_lists_follow_the_overlays() {
    let apart = std::cell::Cell::new(0usize);
    let check = |e: &CoverageEngine| {
        for (h, c) in e.store.live() {
            assert_eq!(h.window(), c.overlay().window, "observation {}", h.id);
            let s = e.store.slot(h.id).expect("live");
            let v = e.store.values(s);
            assert!(v.iter().zip(&c.overlay().value).all(|(a, b)| a.to_bits() == b.to_bits()), "observation {}", h.id);
            assert_eq!(e.store.hot[s].id, h.id);
            let mut want = Vec::new();
            e.index.query(&h.window(), &mut want);
            want.retain(|&x| x as usize != s);
            want.sort_unstable();
            let mut got: Vec<u32> = e.store.neighbours(s).iter().map(|n| n.slot()).collect();
            got.sort_unstable();
            assert_eq!(got, want, "neighbours of observation {}", h.id);
            for n in e.store.neighbours(s) {
                let x = n.slot() as usize;
                assert!(e.store.neighbours(x).contains(&Neighbour::new(s as u32, n.apart())), "symmetric lists");
                if n.apart() {
                    apart.set(apart.get() + 1);
                    // no cell has a non-zero value in both overlays
                    let (hx, vx) = (&e.store.hot[x], e.store.values(x));
                    let (hw, xw) = (h.window(), hx.window());
                    let i = hw.intersection(&xw).expect("block neighbours overlap");
                    for r in i.row0..i.row_end() {
                        for col in i.col0..i.col_end() {
                            let a = v[(r - hw.row0) * hw.cols + col - hw.col0];
                            let b = vx[(r - xw.row0) * xw.cols + col - xw.col0];
                            assert!(a == 0.0 || b == 0.0, "observations {} and {} apart", h.id, hx.id);
                        }
                    }
                }
            }
            let k = e.store.kept[s];
            assert_eq!(k.cost.to_bits(), c.spec.cost.to_bits(), "cost of observation {}", h.id);
            if k.knows_executed() {
                // to the bit as summed, and within rounding once moved by executes
                let full = contribution_of(&h.window(), v, e.executed_matrix());
                assert!(k.executed_moves < REFRESH_AFTER_DELTAS, "kept c(o, E) of {} refreshed", h.id);
                if k.executed_moves == 0 {
                    assert_eq!(
                        k.executed_contribution.to_bits(),
                        full.to_bits(),
                        "kept c(o, E) of observation {}",
                        h.id
                    );
                } else {
                    let tol = 1e-12 * full.abs().max(1.0);
                    assert!(
                        (k.executed_contribution - full).abs() <= tol,
                        "kept c(o, E) of {}: {} vs {}",
                        h.id,
                        k.executed_contribution,
                        full
                    );
                }
            }
        }
        let (garbage, arena) = (e.store.garbage(), e.store.arena().len());
        assert!(garbage * 2 < arena.max(1), "compacted: {} of {}", garbage, arena);
    };
    let mut e = flat(64);
    for id in 0..12u32 {
        e.apply(&at(id, 3.1 + 2.3 * id as Real, 5.2 + 1.7 * id as Real)).expect("add");
    }
    for id in [1, 4, 7, 9, 10] {
        e.apply(&Event::Schedule(id)).expect("schedule");
    }
    check(&e);
    for ev in [Event::Commit(9), Event::Execute(9), Event::Unschedule(4), Event::Schedule(4)] {
        e.apply(&ev).expect("lifecycle");
        check(&e);
    }
    let kept = |e: &CoverageEngine| {
        e.store.live().map(|(h, _)| e.store.kept[e.store.slot(h.id).expect("live")]).collect::<Vec<_>>()
    };
    assert!(kept(&e).iter().any(|k| k.knows_executed()), "some c(o, E) is kept");
    assert!(kept(&e).iter().any(|k| k.knows_executed() && k.executed_moves > 0), "an execute moved a kept c(o, E)");
    for id in [0, 1, 2, 3, 5, 6, 8] {
        e.apply(&Event::Withdraw(id)).expect("withdraw");
        check(&e);
    }
    assert!(e.store.arena().len() < 12 * e.overlay(4).expect("exists").window.len(), "the arena shrank");
    for id in 20..26u32 {
        e.apply(&at(id, 4.4 + 3.1 * (id - 20) as Real, 20.3)).expect("add");
    }
    assert_eq!(e.store.hot.len(), 12, "freed slots are reused");
    let w = CellWindow { row0: 20, col0: 10, rows: 6, cols: 5 };
    e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![0.9; w.len()] })).expect("patch");
    e.apply(&Event::PriorityPatch(GridPatch { window: w, values: vec![0.5; w.len()] })).expect("patch");
    check(&e);
    // A rock 2 m south of the executed observation 9 (at 23.8, 20.5): its overlay and E
    // change in the rock's shadow, which observation 30's block reaches although the rock
    // is outside 30's terrain dependency (its overlay is not recomputed; only the rebuild
    // of E can tell it that its c(o, E) moved).
    e.apply(&at(30, 31.5, 3.0)).expect("add");
    let executed = e.executed_score();
    let w = CellWindow { row0: 26, col0: 46, rows: 3, cols: 3 };
    e.apply(&Event::TerrainPatch(GridPatch { window: w, values: vec![2.0; w.len()] })).expect("patch");
    assert_ne!(e.executed_score(), executed, "the patch changed E");
    check(&e);
    for (h, c) in e.store.live() {
        if h.state == ObsState::Requested {
            let full = contribution(c.overlay(), e.pending_matrix());
            assert!((h.contribution - full).abs() <= 1e-9 * full.max(1.0), "observation {}", h.id);
        }
    }
    assert!(apart.get() > 0, "some block neighbours have ranges apart");
}

#[test]
fn loading_ahead_of_a_schedule_changes_nothing() {
    // The same events on an engine that always runs prefetch_schedule and on one that never
    // does: the states are equal to the bit after every event.
    let (mut with, mut without) = (flat(64), flat(64));
    with.prefetch_above = 0;
    without.prefetch_above = usize::MAX;
    let mut events = Vec::new();
    for id in 0..16u32 {
        events.push(at(id, 3.1 + 1.9 * id as Real, 5.2 + 1.3 * (id % 5) as Real));
    }
    for id in [1, 4, 7, 9, 10, 12] {
        events.push(Event::Schedule(id));
    }
    events.extend([Event::Commit(9), Event::Execute(9), Event::Unschedule(4), Event::Schedule(4)]);
    events.extend([Event::Schedule(3), Event::Schedule(5), Event::Withdraw(7), Event::Rescind(9)]);
    events.extend([Event::Commit(10), Event::Rescind(10), Event::Schedule(2), Event::Unschedule(1)]);
    // enough schedules around the same neighbours for their delta counts to reach a refresh
    for _ in 0..REFRESH_AFTER_DELTAS {
        events.extend([Event::Schedule(6), Event::Unschedule(6)]);
    }
    for ev in &events {
        assert_eq!(with.apply(ev).is_ok(), without.apply(ev).is_ok(), "{ev:?}");
        assert!(with.snapshot() == without.snapshot(), "after {ev:?}");
    }
    // every event ranks at most one observation of its own: the rest are refreshes
    assert!(with.work().full_rescores > events.len() as u64, "neighbours reached a refresh");
    assert_eq!(without.prefetch_passes, 0);
    assert!(with.prefetch_passes >= 6, "the pass ran on the schedules ({})", with.prefetch_passes);
}

#[test]
fn leaving_the_plan_rebuilds_where_it_held_p_to_the_bit_of_the_whole_block_rebuild() {
    // The same random events on an engine that rebuilds P over the whole block of an
    // observation leaving the plan and on one that rebuilds only the box of the cells where it
    // held P's value: the states, versions and changed windows are equal to the bit after every
    // event, in both shed modes.
    for shed_mode in [ShedMode::Contribution, ShedMode::RemovalLoss] {
        let config = EngineConfig { shed_mode, ..EngineConfig::default() };
        let (mut held, mut whole) = (random_events_site(config), random_events_site(config));
        whole.rebuild_whole_block = true;
        let mut events = ChaCha8Rng::seed_from_u64(31);
        let (mut leaving, mut smaller, mut none) = (0u32, 0u32, 0u32);
        for step in 0..1500u32 {
            let ev = match random_event(&mut events, 120) {
                Event::Commit(id) if events.random_bool(0.4) => Event::Rescind(id),
                ev => ev,
            };
            let planned = match ev {
                Event::Unschedule(id) | Event::Withdraw(id) | Event::Rescind(id) => held
                    .store
                    .slot(id)
                    .filter(|&s| matches!(held.store.hot[s].state, ObsState::Pending | ObsState::Committed)),
                _ => None,
            };
            let box_of = planned.map(|s| {
                let block = held.store.hot[s].window();
                (block, held.held_window(s, &block))
            });
            let ok = held.apply(&ev).is_ok();
            assert_eq!(ok, whole.apply(&ev).is_ok(), "step {step}: {ev:?}");
            if let (true, Some((block, window))) = (ok, box_of) {
                leaving += 1;
                match window {
                    Some(w) => smaller += u32::from(w.len() < block.len()),
                    None => none += 1,
                }
            }
            assert!(held.snapshot() == whole.snapshot(), "step {step}: after {ev:?}");
            assert_eq!(
                (held.executed_version(), held.pending_version(), held.last_event_windows()),
                (whole.executed_version(), whole.pending_version(), whole.last_event_windows()),
                "step {step}: after {ev:?}"
            );
        }
        // most observations leaving the plan held P's value in part of their block only
        assert!(leaving > 50 && smaller > leaving / 2, "{shed_mode:?}: {leaving} left, {smaller} smaller, {none} none");
    }
}

#[test]
fn ties_rank_lower_ids_first_and_picks_replay_from_the_seed() {
    let mut e = flat(64);
    for (id, x, y) in [(5, 10.1, 10.1), (3, 10.1, 10.1), (9, 0.6, 0.6), (7, 25.3, 25.3)] {
        e.apply(&at(id, x, y)).expect("add");
    }
    let order: Vec<ObsId> = e.requested_ranking().map(|r| r.id).collect();
    assert_eq!(&order[..2], &[3, 5], "equal contributions: lower id first");
    let picks = |e: &mut CoverageEngine| (0..50).map(|_| e.suggest_add().expect("candidates")).collect::<Vec<_>>();
    let mut twin = flat(64);
    for (id, x, y) in [(5, 10.1, 10.1), (3, 10.1, 10.1), (9, 0.6, 0.6), (7, 25.3, 25.3)] {
        twin.apply(&at(id, x, y)).expect("add");
    }
    assert_eq!(picks(&mut e), picks(&mut twin), "same seed, same picks");
    // Schedule 3: its twin 5 now adds nothing and must never be suggested for adding.
    e.apply(&Event::Schedule(3)).expect("schedule");
    assert_eq!(e.contribution(5), Some(0.0));
    assert!((0..200).all(|_| e.suggest_add() != Some(5)));
    e.apply(&Event::Schedule(5)).expect("schedule");
    e.apply(&Event::Schedule(9)).expect("schedule");
    // Pending by c(o, E) with E empty: 9 sits in the corner (a clipped block, a quarter of
    // the others' coverage); the shed pick favours it.
    let smallest = e.pending_ranking().next().expect("pending").id;
    assert_eq!(smallest, 9);
    let largest = e.pending_ranking().last().expect("pending").id;
    let n = 3000;
    let (mut lo, mut hi) = (0, 0);
    for _ in 0..n {
        match e.suggest_shed() {
            Some(id) if id == smallest => lo += 1,
            Some(id) if id == largest => hi += 1,
            _ => {}
        }
    }
    // The smallest key contributes a quarter of the largest: w = 1 / c gives it 4x the odds.
    assert!(lo > 2 * hi, "shed weight decreases with contribution: {lo} vs {hi}");
}

/// The pick the formulas of [`crate::engine::ranking`] make over a ranking read out in full (the
/// keys copied into a list, the candidate found by its index), for the draw `u`.
fn reference_pick(entries: &[RankEntry], rank_by: RankBy, u: f64, shed: bool) -> Option<ObsId> {
    use crate::engine::ranking::{Key, key_of, pick_add, pick_shed};
    let keys: Vec<f64> = entries.iter().map(|e| Key::new(key_of(rank_by, e.contribution, e.cost)).0).collect();
    let i = if shed { pick_shed(&keys, u) } else { pick_add(&keys, u) }?;
    entries.get(i).map(|e| e.id)
}

/// A random event on a 32 m x 32 m site for ids 1..=`ids` (a fifth of the adds at one place,
/// whose copies contribute exactly 0).
fn random_event(events: &mut ChaCha8Rng, ids: u32) -> Event {
    let id = events.random_range(1..=ids);
    match events.random_range(0..8u32) {
        0 | 1 => Event::Add(ObservationSpec {
            id,
            instrument: 0,
            position: if id % 5 == 0 {
                Point2::new(16.1, 16.1)
            } else {
                Point2::new(events.random_range(0.3..31.7), events.random_range(0.3..31.7))
            },
            azimuth_deg: events.random_range(0.0..360.0),
            cost: events.random_range(0.5..4.0),
        }),
        2 | 3 => Event::Schedule(id),
        4 => Event::Unschedule(id),
        5 => Event::Commit(id),
        6 => Event::Execute(id),
        _ => Event::Withdraw(id),
    }
}

/// An engine of [`random_event`]'s site: flat, priority 1, one navcam.
fn random_events_site(config: EngineConfig) -> CoverageEngine {
    let g = GridGeometry::new(64, 64, 0.5, 0.0, 32.0).expect("valid");
    CoverageEngine::new(Grid::filled(g, 0.0), Grid::filled(g, 1.0), vec![Instrument::navcam()], config).expect("engine")
}

#[test]
fn ranked_entries_are_the_first_k_of_each_ranking() {
    let mut events = ChaCha8Rng::seed_from_u64(12);
    let mut e = random_events_site(EngineConfig { rank_by: RankBy::PerUnitCost, ..EngineConfig::default() });
    let mut longest = [0usize; 2];
    for step in 0..1200u32 {
        let ev = random_event(&mut events, 160);
        let _ = e.apply(&ev);
        // (k around the batches of 16 the records are read in)
        for k in [0, 1, 15, 16, 17, 32, 33, 47, usize::MAX] {
            let mut want: Vec<RankEntry> = e.requested_ranking().take(k).collect();
            let requested = want.len();
            want.extend(e.pending_ranking().take(k));
            let mut got = Vec::new();
            let n = e.ranked_entries(k, |entry| got.push(entry));
            assert_eq!((n, got), (requested, want), "step {step}, k = {k}, after {ev:?}");
        }
        longest[0] = longest[0].max(e.requested_ranking().count());
        longest[1] = longest[1].max(e.pending_ranking().count());
    }
    assert!(longest.iter().all(|&n| n > 33), "rankings longer than two batches ({longest:?})");
}

#[test]
fn suggestions_are_the_formulas_picks_over_the_rankings_read_out_in_full() {
    let mut events = ChaCha8Rng::seed_from_u64(11);
    for (rank_by, shed_mode) in [
        (RankBy::Contribution, ShedMode::Contribution),
        (RankBy::PerUnitCost, ShedMode::Contribution),
        (RankBy::Contribution, ShedMode::RemovalLoss),
    ] {
        let mut e = random_events_site(EngineConfig { rank_by, shed_mode, seed: 5 });
        let mut picks = [0usize; 2];
        for step in 0..600u32 {
            let ev = random_event(&mut events, 60);
            let _ = e.apply(&ev);
            let requested: Vec<RankEntry> = e.requested_ranking().collect();
            let pending: Vec<RankEntry> = e.pending_ranking().collect();
            // the draws the engine makes next: one for the add pick (when there are candidates),
            // then one for the shed pick
            let mut rng = e.rng.clone();
            let want_add = (!requested.is_empty()).then(|| rng.random::<f64>());
            let want_shed = (!pending.is_empty()).then(|| rng.random::<f64>());
            let want = (
                want_add.and_then(|u| reference_pick(&requested, rank_by, u, false)),
                want_shed.and_then(|u| reference_pick(&pending, rank_by, u, true)),
            );
            let got = (e.suggest_add(), e.suggest_shed());
            assert_eq!(got, want, "step {step}, {rank_by:?} / {shed_mode:?}, after {ev:?}");
            picks[0] += usize::from(got.0.is_some_and(|id| Some(&id) != requested.first().map(|r| &r.id)));
            picks[1] += usize::from(got.1.is_some_and(|id| Some(&id) != pending.first().map(|r| &r.id)));
        }
        assert!(picks.iter().all(|&n| n > 50), "picks other than the first candidate ({picks:?})");
    }
}

/// The bounding box of the cells whose bits differ between `before` and `after` (`None`: none).
fn changed_cells_box(before: &Grid<f32>, after: &Grid<f32>) -> Option<CellWindow> {
    let cols = before.geometry().cols;
    let mut bounds: Option<(usize, usize, usize, usize)> = None;
    for (k, (x, y)) in before.data().iter().zip(after.data()).enumerate() {
        if x.to_bits() != y.to_bits() {
            let (r, c) = (k / cols, k % cols);
            bounds = Some(bounds.map_or((r, r, c, c), |(r0, r1, c0, c1)| (r0.min(r), r1.max(r), c0.min(c), c1.max(c))));
        }
    }
    bounds.map(|(r0, r1, c0, c1)| CellWindow { row0: r0, col0: c0, rows: r1 + 1 - r0, cols: c1 + 1 - c0 })
}

/// Does `outer` hold all of `inner`?
fn holds(outer: &CellWindow, inner: &CellWindow) -> bool {
    outer.intersection(inner) == Some(*inner)
}

#[test]
fn event_windows_hold_every_changed_cell_and_are_the_changed_box_where_cells_were_compared() {
    for shed_mode in [ShedMode::Contribution, ShedMode::RemovalLoss] {
        let mut events = ChaCha8Rng::seed_from_u64(29);
        let mut e = random_events_site(EngineConfig { shed_mode, ..EngineConfig::default() });
        let mut smaller = [0usize; 2];
        let mut exact = [0usize; 2];
        for step in 0..1500u32 {
            let ev = random_event(&mut events, 120);
            let before = [e.executed_matrix().clone(), e.pending_matrix().clone()];
            if e.apply(&ev).is_err() {
                assert_eq!(e.last_event_windows(), [None; 2], "refused {ev:?}");
                continue;
            }
            let block = e.last_event_block().expect("an observation event");
            let after = [e.executed_matrix(), e.pending_matrix()];
            for (i, window) in e.last_event_windows().into_iter().enumerate() {
                let window = window.expect("an observation event's windows");
                assert!(holds(&block, &window), "step {step}: {window:?} outside the block {block:?} ({ev:?})");
                let Some(changed) = changed_cells_box(&before[i], after[i]) else { continue };
                assert!(holds(&window, &changed), "step {step}: matrix {i} changed {changed:?} outside {window:?}");
                // the cell-by-cell rewrites report the changed box itself
                let compared = match ev {
                    Event::Schedule(_) | Event::Unschedule(_) | Event::Withdraw(_) => i == 1,
                    Event::Execute(_) => i == 0 && shed_mode == ShedMode::Contribution,
                    _ => false,
                };
                if compared {
                    assert_eq!(window, changed, "step {step}: matrix {i} after {ev:?}");
                    exact[i] += 1;
                }
                smaller[i] += usize::from(window.len() < block.len());
            }
        }
        assert!(exact[1] > 100 && smaller[1] > 50, "{shed_mode:?}: P's boxes {exact:?}, smaller {smaller:?}");
        if shed_mode == ShedMode::Contribution {
            assert!(exact[0] > 10, "E's boxes {exact:?}");
        }
    }
}
