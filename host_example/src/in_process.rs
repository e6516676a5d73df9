//! [`InProcessRanker`]: the [`CoverageRanker`] over a [`CoverageEngine`] in this process (the
//! comparison runs, the tests, and `covrank demo --in-process`).

use covrank_component::engine::{BuildError, CoverageEngine, EventError};

use crate::contract::{Event, Grid, GridGeometry, ObsId, ObsState};
use crate::ranker::{CoverageRanker, RankerError, RankingView};

/// The engine, plus the view a service would publish after each event.
#[derive(Debug)]
pub struct InProcessRanker {
    engine: CoverageEngine,
    view: RankingView,
    /// how many requested / pending entries the view keeps (the service's K)
    top_k: usize,
    /// k of the upper bound
    bound_k: usize,
}

impl InProcessRanker {
    /// Wraps an engine; the view keeps the top `top_k` requested and bottom `top_k` pending
    /// entries and the upper bound for `bound_k` more observations.
    pub fn new(engine: CoverageEngine, top_k: usize, bound_k: usize) -> Self {
        let mut r = Self { engine, view: RankingView::default(), top_k, bound_k };
        r.refresh();
        r
    }

    /// The engine (read-only).
    pub fn engine(&self) -> &CoverageEngine {
        &self.engine
    }

    fn refresh(&mut self) {
        let e = &mut self.engine;
        self.view.executed_score = e.executed_score();
        self.view.pending_score = e.pending_score();
        self.view.upper_bound = e.upper_bound(self.bound_k);
        self.view.suggested_add = e.suggest_add();
        self.view.suggested_shed = e.suggest_shed();
        self.view.requested = e.requested_ranking().take(self.top_k).collect();
        self.view.pending = e.pending_ranking().take(self.top_k).collect();
    }
}

/// The wire form of an event the engine refused (its stable code and field).
pub fn rejected(e: &EventError) -> RankerError {
    RankerError::Rejected { code: e.kind().code(), field: e.field().to_string(), message: e.to_string() }
}

/// The wire form of inputs the engine refused to be built on (its stable code and field).
pub fn refused_build(e: &BuildError) -> RankerError {
    RankerError::Rejected { code: e.kind().code(), field: e.field().to_string(), message: e.to_string() }
}

impl CoverageRanker for InProcessRanker {
    fn name(&self) -> &'static str {
        "in-process"
    }

    fn send(&mut self, event: &Event) -> Result<(), RankerError> {
        self.engine.apply(event).map_err(|e| rejected(&e))?;
        self.view.applied += 1;
        self.refresh();
        Ok(())
    }

    fn view(&self) -> &RankingView {
        &self.view
    }

    fn geometry(&self) -> GridGeometry {
        *self.engine.geometry()
    }

    fn executed_matrix(&mut self) -> Result<Grid<f32>, RankerError> {
        Ok(self.engine.executed_matrix().clone())
    }

    fn pending_matrix(&mut self) -> Result<Grid<f32>, RankerError> {
        Ok(self.engine.pending_matrix().clone())
    }

    fn state(&self, id: ObsId) -> Option<ObsState> {
        self.engine.state(id)
    }
}
