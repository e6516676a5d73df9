//! The observation lifecycle (the paper's Fig. 3):
//!
//! ```text
//! requested --schedule--> pending --commit--> committed --execute--> executed
//!     ^                      |                    |
//!     +-----unschedule-------+                    |
//!     +-----rescind-------------------------------+
//! any state but executed --withdraw--> gone
//! ```
//!
//! Anything else is an invalid transition: an error, and nothing changes.

use serde::{Deserialize, Serialize};

/// Where an observation is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum ObsState {
    /// known, not in the plan
    Requested = 0,
    /// in the plan, may still be shed
    Pending = 1,
    /// in the plan, committed to execution (not shed by the engine)
    Committed = 2,
    /// done; its coverage is in E
    Executed = 3,
}

impl ObsState {
    /// The state's name as in scenario files ("requested", ...).
    pub const fn name(self) -> &'static str {
        match self {
            ObsState::Requested => "requested",
            ObsState::Pending => "pending",
            ObsState::Committed => "committed",
            ObsState::Executed => "executed",
        }
    }

    /// Is the observation part of P (pending or committed)?
    pub const fn in_plan(self) -> bool {
        matches!(self, ObsState::Pending | ObsState::Committed)
    }

    /// From the wire integer.
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(ObsState::Requested),
            1 => Some(ObsState::Pending),
            2 => Some(ObsState::Committed),
            3 => Some(ObsState::Executed),
            _ => None,
        }
    }
}

impl std::fmt::Display for ObsState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A lifecycle transition (the id-carrying events).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transition {
    /// requested -> pending
    Schedule,
    /// pending -> requested
    Unschedule,
    /// pending -> committed
    Commit,
    /// committed -> executed
    Execute,
    /// committed -> requested
    Rescind,
    /// any state but executed -> gone
    Withdraw,
}

impl Transition {
    /// Every transition, in the order of the lifecycle.
    pub const ALL: [Transition; 6] = [
        Transition::Schedule,
        Transition::Unschedule,
        Transition::Commit,
        Transition::Execute,
        Transition::Rescind,
        Transition::Withdraw,
    ];

    /// The engine event that asks for this transition of observation `id`.
    pub const fn event(self, id: super::event::ObsId) -> super::event::Event {
        use super::event::Event;
        match self {
            Transition::Schedule => Event::Schedule(id),
            Transition::Unschedule => Event::Unschedule(id),
            Transition::Commit => Event::Commit(id),
            Transition::Execute => Event::Execute(id),
            Transition::Rescind => Event::Rescind(id),
            Transition::Withdraw => Event::Withdraw(id),
        }
    }

    /// The event's name ("schedule", ...).
    pub const fn name(self) -> &'static str {
        match self {
            Transition::Schedule => "schedule",
            Transition::Unschedule => "unschedule",
            Transition::Commit => "commit",
            Transition::Execute => "execute",
            Transition::Rescind => "rescind",
            Transition::Withdraw => "withdraw",
        }
    }

    /// The state after the transition from `from` (`Ok(None)` = gone), or `Err(())` when the
    /// transition is not allowed from `from`.
    #[allow(clippy::result_unit_err)]
    pub const fn apply(self, from: ObsState) -> Result<Option<ObsState>, ()> {
        use ObsState::*;
        match (self, from) {
            (Transition::Schedule, Requested) => Ok(Some(Pending)),
            (Transition::Unschedule, Pending) => Ok(Some(Requested)),
            (Transition::Commit, Pending) => Ok(Some(Committed)),
            (Transition::Execute, Committed) => Ok(Some(Executed)),
            (Transition::Rescind, Committed) => Ok(Some(Requested)),
            (Transition::Withdraw, Requested | Pending | Committed) => Ok(None),
            _ => Err(()),
        }
    }
}

/// Is `from -> to` one step of the lifecycle, `None` meaning not added yet (before) or gone
/// (after)? An add (`None -> requested`) or one of the [`Transition`]s.
pub fn allows(from: Option<ObsState>, to: Option<ObsState>) -> bool {
    match from {
        None => to == Some(ObsState::Requested),
        Some(from) => Transition::ALL.iter().any(|t| t.apply(from) == Ok(to)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exactly_the_designed_transitions_are_allowed() {
        use ObsState::*;
        use Transition::*;
        let states = [Requested, Pending, Committed, Executed];
        let mut allowed = Vec::new();
        for t in [Schedule, Unschedule, Commit, Execute, Rescind, Withdraw] {
            for s in states {
                if let Ok(to) = t.apply(s) {
                    allowed.push((t, s, to));
                }
            }
        }
        assert_eq!(
            allowed,
            vec![
                (Schedule, Requested, Some(Pending)),
                (Unschedule, Pending, Some(Requested)),
                (Commit, Pending, Some(Committed)),
                (Execute, Committed, Some(Executed)),
                (Rescind, Committed, Some(Requested)),
                (Withdraw, Requested, None),
                (Withdraw, Pending, None),
                (Withdraw, Committed, None),
            ]
        );
        for s in states {
            assert_eq!(ObsState::from_u8(s as u8), Some(s));
        }
        assert_eq!(ObsState::from_u8(4), None);
    }

    #[test]
    fn a_step_is_an_add_or_a_transition() {
        use ObsState::*;
        let all = [None, Some(Requested), Some(Pending), Some(Committed), Some(Executed)];
        let steps: Vec<_> =
            all.iter().flat_map(|&a| all.iter().map(move |&b| (a, b))).filter(|&(a, b)| allows(a, b)).collect();
        assert_eq!(
            steps,
            vec![
                (None, Some(Requested)),
                (Some(Requested), None),
                (Some(Requested), Some(Pending)),
                (Some(Pending), None),
                (Some(Pending), Some(Requested)),
                (Some(Pending), Some(Committed)),
                (Some(Committed), None),
                (Some(Committed), Some(Requested)),
                (Some(Committed), Some(Executed)),
            ]
        );
    }
}
