//! [`IpcRanker`]: the [`CoverageRanker`] over a running `covrank serve`, through the iceoryx2
//! client (`covrank_component::client`). Each event is one `Client::call`: send, wait for its
//! answer, then for the ranking that reflects it.

use std::collections::BTreeMap;
use std::time::Duration;

use covrank_component::client::{Client, ClientConfig, Ranking};
use covrank_ipc_types as wire;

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
    match code {
        wire::STATE_PENDING => ObsState::Pending,
        wire::STATE_COMMITTED => ObsState::Committed,
        wire::STATE_EXECUTED => ObsState::Executed,
        _ => ObsState::Requested,
    }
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
        let (answer, ranking) = self
            .client
            .call(
                |c| match event {
                    Event::Add(s) => c.add(s.id, s.instrument, s.position.x, s.position.y, s.azimuth_deg, s.cost),
                    Event::Schedule(id) => c.schedule(*id),
                    Event::Unschedule(id) => c.unschedule(*id),
                    Event::Commit(id) => c.commit(*id),
                    Event::Execute(id) => c.execute(*id),
                    Event::Rescind(id) => c.rescind(*id),
                    Event::Withdraw(id) => c.withdraw(*id),
                    Event::TerrainPatch(p) => c.send_grid(wire::GRID_TERRAIN, wire::GRID_PATCH, p.window, &p.values),
                    Event::PriorityPatch(p) => c.send_grid(wire::GRID_PRIORITY, wire::GRID_PATCH, p.window, &p.values),
                },
                self.timeout,
            )
            .map_err(transport)?;
        if answer.code != wire::OK {
            let field = String::from_utf8_lossy(&answer.field_name).trim_end_matches('\0').to_string();
            return Err(RankerError::Rejected {
                code: answer.code,
                message: format!("the service refused the event (code {})", answer.code),
                field,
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
