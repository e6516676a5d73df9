//! [`IpcRanker`]: the [`CoverageRanker`] over a running `covrank serve`, through the iceoryx2
//! client (`covrank_component::client`). Each event is one `Client::call`: send, wait for its
//! answer, then for the ranking that reflects it.

use std::collections::BTreeMap;
use std::time::Duration;

use covrank_component::client::{Client, ClientConfig, ClientError, Observation, Ranking};
use covrank_ipc_types::{self as wire, GridKind, GridScope, Window};

use crate::contract::{Event, Grid, GridGeometry, ObsId, ObsState, RankEntry};
use crate::ranker::{CoverageRanker, RankerError, RankingView};

/// The service client plus the latest ranking.
pub struct IpcRanker {
    client: Client,
    geometry: GridGeometry,
    view: RankingView,
    states: BTreeMap<ObsId, ObsState>,
    timeout: Duration,
    /// the header of the latest ranking (the coverage versions it belongs to)
    latest: wire::RankingHeader,
}

impl std::fmt::Debug for IpcRanker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IpcRanker").field("geometry", &self.geometry).field("view", &self.view).finish_non_exhaustive()
    }
}

fn transport(e: impl std::fmt::Display) -> RankerError {
    RankerError::Transport(e.to_string())
}

fn state_of(code: u8) -> ObsState {
    match wire::WireState::try_from(code) {
        Ok(wire::WireState::Pending) => ObsState::Pending,
        Ok(wire::WireState::Committed) => ObsState::Committed,
        Ok(wire::WireState::Executed) => ObsState::Executed,
        Ok(wire::WireState::Requested) | Err(_) => ObsState::Requested,
    }
}

/// Sends an engine event through the client: an add as an [`Observation`], a lifecycle step by
/// id, a patch as a grid written into the loan (`GridScope::Full` when it covers the working
/// grid). Returns the sequence number.
pub fn send_event(c: &mut Client, event: &Event) -> Result<u64, ClientError> {
    let patch = |c: &mut Client, kind: GridKind, p: &crate::contract::GridPatch<f32>| {
        let full = window(&p.window) == c.full_window();
        c.send_grid(kind, if full { GridScope::Full } else { GridScope::Patch }, window(&p.window), &p.values)
    };
    match event {
        Event::Add(s) => c.add(&Observation::from(s)),
        Event::Schedule(id) => c.schedule(*id),
        Event::Unschedule(id) => c.unschedule(*id),
        Event::Commit(id) => c.commit(*id),
        Event::Execute(id) => c.execute(*id),
        Event::Rescind(id) => c.rescind(*id),
        Event::Withdraw(id) => c.withdraw(*id),
        Event::TerrainPatch(p) => patch(c, GridKind::Terrain, p),
        Event::PriorityPatch(p) => patch(c, GridKind::Priority, p),
    }
}

fn window(w: &crate::contract::CellWindow) -> Window {
    let n = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    Window { row0: n(w.row0), col0: n(w.col0), rows: n(w.rows), cols: n(w.cols) }
}

fn entry(e: &wire::RankEntry) -> RankEntry {
    RankEntry { id: e.id, contribution: e.contribution, state: state_of(e.state), cost: e.cost }
}

impl IpcRanker {
    /// Connects to the service instance `instance` whose working grid is `geometry` (the host's
    /// map; rows, columns and cell size are checked against what the service announces).
    pub fn connect(instance: &str, geometry: GridGeometry, timeout: Duration) -> Result<Self, RankerError> {
        let mut config = ClientConfig::new(instance);
        config.connect_timeout = timeout;
        let mut client = Client::connect(config).map_err(transport)?;
        let (rows, cols, cell) = client.grid_shape();
        if rows != geometry.rows || cols != geometry.cols || (cell - geometry.cell_size).abs() > 1e-9 {
            return Err(RankerError::Transport(format!(
                "the service's grid is {rows} x {cols} (cell {cell}) but the host's map is {} x {} (cell {})",
                geometry.rows, geometry.cols, geometry.cell_size
            )));
        }
        let first = client.full_ranking(timeout).map_err(transport)?;
        let mut r = Self {
            client,
            geometry,
            view: RankingView::default(),
            states: BTreeMap::new(),
            timeout,
            latest: wire::RankingHeader::default(),
        };
        r.absorb(&first);
        Ok(r)
    }

    fn absorb(&mut self, r: &Ranking) {
        let h = &r.header;
        self.latest = *h;
        self.view.applied = h.last_sequence;
        self.view.executed_score = h.executed_score;
        self.view.pending_score = h.pending_score;
        self.view.upper_bound = h.upper_bound;
        self.view.suggested_add = r.suggested_add();
        self.view.suggested_shed = r.suggested_shed();
        self.view.requested = r.requested.iter().map(entry).collect();
        self.view.pending = r.pending.iter().map(entry).collect();
    }

    fn matrix(&mut self, executed: bool) -> Result<Grid<f32>, RankerError> {
        let g = self.geometry;
        // the grids are published after the ranking: wait for the versions the ranking names
        self.client.wait_coverage(&self.latest, self.timeout).map_err(transport)?;
        let view = if executed { self.client.executed_coverage() } else { self.client.pending_coverage() };
        let v =
            view.map_err(transport)?.ok_or_else(|| RankerError::Transport("no coverage grid published yet".into()))?;
        Grid::from_vec(g, v.values().to_vec()).map_err(transport)
    }
}

impl CoverageRanker for IpcRanker {
    fn name(&self) -> &'static str {
        "iceoryx2"
    }

    fn send(&mut self, event: &Event) -> Result<(), RankerError> {
        let (answer, ranking) = self.client.call(|c| send_event(c, event), self.timeout).map_err(transport)?;
        if answer.code != wire::OK {
            let name = wire::ErrorCode::try_from(answer.code).map_or("unknown", |c| c.name());
            return Err(RankerError::Rejected {
                code: answer.code,
                message: format!("the service refused the event ({name}, code {})", answer.code),
                field: answer.field_name_str().to_owned(),
            });
        }
        if let Some(r) = ranking {
            self.absorb(&r);
        }
        let change = match event {
            Event::Add(s) => Some((s.id, Some(ObsState::Requested))),
            Event::Schedule(id) => Some((*id, Some(ObsState::Pending))),
            Event::Unschedule(id) | Event::Rescind(id) => Some((*id, Some(ObsState::Requested))),
            Event::Commit(id) => Some((*id, Some(ObsState::Committed))),
            Event::Execute(id) => Some((*id, Some(ObsState::Executed))),
            Event::Withdraw(id) => Some((*id, None)),
            Event::TerrainPatch(_) | Event::PriorityPatch(_) => None,
        };
        match change {
            Some((id, Some(s))) => {
                self.states.insert(id, s);
            }
            Some((id, None)) => {
                self.states.remove(&id);
            }
            None => {}
        }
        Ok(())
    }

    fn view(&self) -> &RankingView {
        &self.view
    }

    fn geometry(&self) -> GridGeometry {
        self.geometry
    }

    fn executed_matrix(&mut self) -> Result<Grid<f32>, RankerError> {
        self.matrix(true)
    }

    fn pending_matrix(&mut self) -> Result<Grid<f32>, RankerError> {
        self.matrix(false)
    }

    fn state(&self, id: ObsId) -> Option<ObsState> {
        self.states.get(&id).copied()
    }
}
