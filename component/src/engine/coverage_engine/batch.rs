//! Bulk work on the engine's workers ([`Workers`](crate::engine::parallel::Workers)): the
//! overlays of a batch of events and of a terrain patch, computed in parallel and used in the
//! order the serial path uses them.
//!
//! An overlay is a pure function of the terrain, the priority, the instrument and the spec
//! (the viewshed's buffers are scratch), so overlays computed on any thread, each with a
//! builder of its own, are the serial path's bit for bit. [`CoverageEngine::apply_batch`]
//! computes the overlays of the adds up to the next patch (which changes terrain or priority)
//! in parallel, then applies every event in order exactly as [`CoverageEngine::apply`] would,
//! taking each add's overlay from the batch: the state it reaches is the one the events applied
//! one by one reach, to the bit, whatever the thread count (tested).

use super::super::event::ObservationSpec;
use super::super::overlay::{Overlay, OverlayBuilder};
use super::{CoverageEngine, EngineViewshed, Event, EventError};

/// Adds whose overlays are computed together, at most (bounds the overlays held before they
/// are stored).
const BATCH_OVERLAYS: usize = 4096;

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

impl CoverageEngine {
    /// Applies `events` in order, as [`Self::apply`] one at a time would, and to the same state
    /// bit for bit; the overlays of the adds are computed in parallel on the engine's workers
    /// ([`Self::with_threads`]). Stops at the first refused event: it and the events after it
    /// change nothing, the events before it stay applied.
    pub fn apply_batch(&mut self, events: &[Event]) -> Result<(), BatchError> {
        if self.workers.is_serial() {
            for (index, e) in events.iter().enumerate() {
                self.apply(e).map_err(|reason| BatchError { index, reason })?;
            }
            return Ok(());
        }
        let patch = |e: &Event| matches!(e, Event::TerrainPatch(_) | Event::PriorityPatch(_));
        let mut start = 0;
        while start < events.len() {
            if patch(&events[start]) {
                self.apply(&events[start]).map_err(|reason| BatchError { index: start, reason })?;
                start += 1;
                continue;
            }
            // The run of events up to the next patch or the batch limit of adds: the terrain
            // and priority are those of now throughout it.
            let (mut end, mut adds) = (start, Vec::new());
            while end < events.len() && !patch(&events[end]) && adds.len() < BATCH_OVERLAYS {
                if let Event::Add(spec) = &events[end] {
                    adds.push(spec);
                }
                end += 1;
            }
            let computable: Vec<&ObservationSpec> = adds.iter().copied().filter(|s| self.computable(s)).collect();
            let mut overlays = self.compute_overlays(&computable).into_iter();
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
            start = end;
        }
        Ok(())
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
        let (terrain, priority, instruments) = (&self.terrain, &self.priority, &self.instruments);
        let viewshed = self.builder.viewshed();
        self.workers.map(
            specs,
            || OverlayBuilder::new(viewshed.fresh()),
            |b, s| {
                let ins = &instruments[s.instrument as usize];
                b.compute(terrain, priority, ins, &s.position, s.azimuth_deg)
            },
        )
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
