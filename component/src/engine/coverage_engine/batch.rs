//! Bulk work on the engine's workers ([`Workers`](crate::engine::parallel::Workers)): the
//! overlays of a batch of events and of a terrain patch, computed in parallel and used in the
//! order the serial path uses them.
//!
//! An overlay is a pure function of the terrain, the priority, the instrument and the spec
//! (the viewshed's buffers are scratch), so overlays computed on any thread, each with a
//! builder of its own, are the serial path's bit for bit. [`CoverageEngine::apply_batch`]
//! cuts the events between two patches (which change terrain or priority) into segments of
//! `SEGMENT_ADDS` adds and pipelines them: while one worker applies segment k's events in
//! order, exactly as [`CoverageEngine::apply`] would, taking each add's overlay from the ones
//! computed for it, the other workers compute segment k + 1's overlays (and the applying one
//! joins them when it is done). The computation reads the terrain, priority and instruments
//! through shared handles, which applying adds and schedules does not change; a patch is
//! applied only once no segment's computation holds them. The state reached is the one the
//! events applied one by one reach, to the bit, whatever the thread count and the segment size
//! (tested): applying stays one ordered pass, only what it consumes was computed earlier.

use std::sync::Arc;

use super::super::event::ObservationSpec;
use super::super::grid::Grid;
use super::super::instrument::Instrument;
use super::super::overlay::{Overlay, OverlayBuilder};
use super::super::parallel::Workers;
use super::{CoverageEngine, EngineViewshed, Event, EventError};

/// Adds per segment of a pipelined batch. The last segment's events are applied with nothing
/// left to compute beside them, so segments are short against a build (a few ms of applying
/// at 10 000 observations); two segments' overlays are held at a time, at most.
pub(super) const SEGMENT_ADDS: usize = 256;

/// Fewer overlays than this are computed on the calling thread (a terrain patch recomputing one
/// or two overlays does not pay for waking the workers).
pub(super) const PARALLEL_OVERLAYS_FROM: usize = 4;

/// A refused event of [`CoverageEngine::apply_batch`]: which one, and why.
#[derive(Debug, thiserror::Error)]
#[error("event {index} of the batch: {reason}")]
pub struct BatchError {
    /// the index of the refused event in the batch (the events before it are applied)
    pub index: usize,
    /// why it was refused
    pub reason: EventError,
}

impl EngineViewshed {
    /// The same viewshed with empty scratch (one per worker).
    fn fresh(&self) -> Self {
        match self {
            Self::Sweep(_) => Self::Sweep(Box::default()),
            Self::Reference(r) => Self::Reference(r.clone()),
        }
    }
}

/// What overlays are computed from: the engine's terrain, priority and instruments of now
/// (shared, not copied) and its kind of viewshed.
struct Site {
    terrain: Arc<Grid<f32>>,
    priority: Arc<Grid<f32>>,
    instruments: Arc<[Instrument]>,
    viewshed: EngineViewshed,
}

impl Site {
    /// The overlays of `specs` in order, on `workers` (each worker with a builder of its own).
    fn overlays(&self, workers: &Workers, specs: &[&ObservationSpec]) -> Vec<Overlay> {
        workers.map(
            specs,
            || OverlayBuilder::new(self.viewshed.fresh()),
            |b, s| {
                let ins = &self.instruments[s.instrument as usize];
                b.compute(&self.terrain, &self.priority, ins, &s.position, s.azimuth_deg)
            },
        )
    }
}

/// Is `e` a patch (an event that changes what overlays are computed from)?
fn is_patch(e: &Event) -> bool {
    matches!(e, Event::TerrainPatch(_) | Event::PriorityPatch(_))
}

impl CoverageEngine {
    /// Applies `events` in order, as [`Self::apply`] one at a time would, and to the same state
    /// bit for bit; the overlays of the adds are computed in parallel on the engine's workers
    /// ([`Self::with_threads`]), ahead of the events that use them. Stops at the first refused
    /// event: it and the events after it change nothing, the events before it stay applied.
    pub fn apply_batch(&mut self, events: &[Event]) -> Result<(), BatchError> {
        if self.workers.is_serial() {
            for (index, e) in events.iter().enumerate() {
                self.apply(e).map_err(|reason| BatchError { index, reason })?;
            }
            return Ok(());
        }
        let workers = self.workers.clone();
        workers.install(|| {
            let mut start = 0;
            while start < events.len() {
                if is_patch(&events[start]) {
                    self.apply(&events[start]).map_err(|reason| BatchError { index: start, reason })?;
                    start += 1;
                    continue;
                }
                // The run of events up to the next patch: the terrain and priority are those of
                // now throughout it.
                let end = events[start..].iter().position(is_patch).map_or(events.len(), |p| start + p);
                self.apply_run(events, start, end)?;
                start = end;
            }
            Ok(())
        })
    }

    /// Applies `events[start..end]` (no patch among them), segment by segment, each segment's
    /// overlays computed while the segment before it is applied.
    fn apply_run(&mut self, events: &[Event], start: usize, end: usize) -> Result<(), BatchError> {
        let per_segment = self.segment_adds.max(1);
        let mut bounds = vec![start];
        let mut adds = 0;
        for (i, e) in events.iter().enumerate().take(end).skip(start) {
            if matches!(e, Event::Add(_)) {
                if adds == per_segment {
                    bounds.push(i);
                    adds = 0;
                }
                adds += 1;
            }
        }
        bounds.push(end);
        // per segment, the adds whose overlays can be computed, in order
        let specs: Vec<Vec<&ObservationSpec>> = bounds
            .windows(2)
            .map(|w| {
                events[w[0]..w[1]]
                    .iter()
                    .filter_map(|e| match e {
                        Event::Add(s) if self.computable(s) => Some(s),
                        _ => None,
                    })
                    .collect()
            })
            .collect();
        if specs.iter().map(Vec::len).sum::<usize>() < self.parallel_from.0 {
            // too few to wake the workers for
            let all = specs.concat();
            let overlays = self.compute_overlays(&all);
            return self.apply_segment(events, start, end, overlays);
        }
        let site = self.site();
        let workers = self.workers.clone();
        let mut overlays = site.overlays(&workers, &specs[0]);
        for (k, w) in bounds.windows(2).enumerate() {
            let now = std::mem::take(&mut overlays);
            let next = specs.get(k + 1);
            let (applied, computed) = rayon::join(
                || self.apply_segment(events, w[0], w[1], now),
                || next.map(|s| site.overlays(&workers, s)),
            );
            applied?;
            overlays = computed.unwrap_or_default();
        }
        Ok(())
    }

    /// Applies `events[start..end]` (no patch among them) in order, each computable add taking
    /// the next of `overlays` (computed for them, in their order).
    fn apply_segment(
        &mut self,
        events: &[Event],
        start: usize,
        end: usize,
        overlays: Vec<Overlay>,
    ) -> Result<(), BatchError> {
        let mut overlays = overlays.into_iter();
        for (index, e) in events.iter().enumerate().take(end).skip(start) {
            let applied = match e {
                Event::Add(spec) => {
                    // the overlays come in the order of the computable adds
                    let ov = if self.computable(spec) { overlays.next() } else { None };
                    self.add_computed(spec, ov)
                }
                other => self.apply(other),
            };
            applied.map_err(|reason| BatchError { index, reason })?;
        }
        Ok(())
    }

    /// What the overlays of now are computed from.
    fn site(&self) -> Site {
        Site {
            terrain: Arc::clone(&self.terrain),
            priority: Arc::clone(&self.priority),
            instruments: Arc::clone(&self.instruments),
            viewshed: self.builder.viewshed().fresh(),
        }
    }

    /// The overlays of `specs` over the terrain and priority of now, in order: on the workers
    /// when there are enough of them, else with the engine's own builder.
    fn compute_overlays(&mut self, specs: &[&ObservationSpec]) -> Vec<Overlay> {
        if self.workers.is_serial() || specs.len() < self.parallel_from.0 {
            return specs
                .iter()
                .map(|s| {
                    let ins = &self.instruments[s.instrument as usize];
                    self.builder.compute(&self.terrain, &self.priority, ins, &s.position, s.azimuth_deg)
                })
                .collect();
        }
        self.site().overlays(&self.workers, specs)
    }

    /// The overlays of the observations in `slots` recomputed over the terrain of now (`None`
    /// for a free slot), in the order of `slots`.
    pub(super) fn recompute_overlays(&mut self, slots: &[u32]) -> Vec<Option<Overlay>> {
        let specs: Vec<Option<ObservationSpec>> =
            slots.iter().map(|&s| self.store.cold(s as usize).map(|c| c.spec.clone())).collect();
        let live: Vec<&ObservationSpec> = specs.iter().flatten().collect();
        let mut computed = self.compute_overlays(&live).into_iter();
        specs.iter().map(|s| s.as_ref().and_then(|_| computed.next())).collect()
    }
}
