//! The wire version, the iceoryx2 type names and the service names of an instance (the prefix rule).

#[cfg(doc)]
use crate::*;

/// Version of this wire contract; bumped on any layout or meaning change.
///
/// It is part of every message's iceoryx2 type name (`covrank::v5::…`, the `TYPE_NAME_*`
/// constants), so a host and a service built against different versions cannot attach to each
/// other's services: iceoryx2 refuses to open a service whose payload or header type name
/// differs, and the covrank client and service report that as a wire-version mismatch.
pub const WIRE_VERSION: u32 = 5;

/// iceoryx2 type name of [`ObservationEvent`] (C hosts pass it with the type's size and
/// alignment when they open the `events` service).
pub const TYPE_NAME_OBSERVATION_EVENT: &str = "covrank::v5::ObservationEvent";
/// iceoryx2 type name of [`GridHeader`] (the `grids` service's user header).
pub const TYPE_NAME_GRID_HEADER: &str = "covrank::v5::GridHeader";
/// iceoryx2 type name of [`Request`].
pub const TYPE_NAME_REQUEST: &str = "covrank::v5::Request";
/// iceoryx2 type name of [`Answer`].
pub const TYPE_NAME_ANSWER: &str = "covrank::v5::Answer";
/// iceoryx2 type name of [`RankEntry`] (the `rankings` service's payload element).
pub const TYPE_NAME_RANK_ENTRY: &str = "covrank::v5::RankEntry";
/// iceoryx2 type name of [`RankingHeader`] (the `rankings` service's user header).
pub const TYPE_NAME_RANKING_HEADER: &str = "covrank::v5::RankingHeader";
/// iceoryx2 type name of [`CoverageHeader`] (the coverage services' user header).
pub const TYPE_NAME_COVERAGE_HEADER: &str = "covrank::v5::CoverageHeader";
/// iceoryx2 type name of [`Descriptor`].
pub const TYPE_NAME_DESCRIPTOR: &str = "covrank::v5::Descriptor";
/// iceoryx2 type name of the `f32` element of grid and coverage slices.
pub const TYPE_NAME_F32: &str = "f32";

/// Every type name of the contract, (Rust name, iceoryx2 type name).
pub const TYPE_NAMES: [(&str, &str); 8] = [
    ("ObservationEvent", TYPE_NAME_OBSERVATION_EVENT),
    ("GridHeader", TYPE_NAME_GRID_HEADER),
    ("Request", TYPE_NAME_REQUEST),
    ("Answer", TYPE_NAME_ANSWER),
    ("RankEntry", TYPE_NAME_RANK_ENTRY),
    ("RankingHeader", TYPE_NAME_RANKING_HEADER),
    ("CoverageHeader", TYPE_NAME_COVERAGE_HEADER),
    ("Descriptor", TYPE_NAME_DESCRIPTOR),
];

// ---------------------------------------------------------------------------------------------
// Service names

/// First component of every service name (`covrank/<P>/<stream>`).
pub const SERVICE_ROOT: &str = "covrank";
/// The iceoryx2 `config.global.prefix` is `GLOBAL_PREFIX_HEAD` + instance + `GLOBAL_PREFIX_TAIL`.
pub const GLOBAL_PREFIX_HEAD: &str = "covrank_";
/// See [`GLOBAL_PREFIX_HEAD`].
pub const GLOBAL_PREFIX_TAIL: &str = "_";
/// Stream suffix of [`ServiceNames::descriptor`].
pub const SERVICE_DESCRIPTOR: &str = "descriptor";
/// Stream suffix of [`ServiceNames::events`].
pub const SERVICE_EVENTS: &str = "events";
/// Stream suffix of [`ServiceNames::grids`].
pub const SERVICE_GRIDS: &str = "grids";
/// Stream suffix of [`ServiceNames::requests`].
pub const SERVICE_REQUESTS: &str = "requests";
/// Stream suffix of [`ServiceNames::answers`].
pub const SERVICE_ANSWERS: &str = "answers";
/// Stream suffix of [`ServiceNames::rankings`].
pub const SERVICE_RANKINGS: &str = "rankings";
/// Stream suffix of [`ServiceNames::executed`].
pub const SERVICE_EXECUTED: &str = "coverage/executed";
/// Stream suffix of [`ServiceNames::pending`].
pub const SERVICE_PENDING: &str = "coverage/pending";
/// Stream suffix of [`ServiceNames::wake_service`].
pub const SERVICE_WAKE_SERVICE: &str = "wake/service";
/// Stream suffix of [`ServiceNames::wake_host`].
pub const SERVICE_WAKE_HOST: &str = "wake/host";
/// Longest instance name accepted by [`ServiceNames::new`].
pub const MAX_INSTANCE_LEN: usize = 64;

/// Why an instance name was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InstanceNameError {
    /// Empty or longer than [`MAX_INSTANCE_LEN`].
    BadLength(usize),
    /// A character other than ASCII letters, digits, `-` and `_`.
    BadCharacter(char),
}

impl core::fmt::Display for InstanceNameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadLength(n) => write!(f, "instance name has {n} characters, 1 to {MAX_INSTANCE_LEN} are allowed"),
            Self::BadCharacter(c) => {
                write!(f, "instance name contains {c:?}; only ASCII letters, digits, '-' and '_' are allowed")
            }
        }
    }
}

impl std::error::Error for InstanceNameError {}

/// The names of every service of one covrank instance, all derived from one instance prefix, and
/// the iceoryx2 global prefix (`config.global.prefix`) every side must use, so that instances (and
/// parallel tests) never share a file in `/dev/shm`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// the instance prefix
    pub instance: String,
    /// iceoryx2 `config.global.prefix`: `covrank_<instance>_` (files in /dev/shm start with it)
    pub global_prefix: String,
    /// `covrank/<instance>/descriptor`
    pub descriptor: String,
    /// `covrank/<instance>/events`
    pub events: String,
    /// `covrank/<instance>/grids`
    pub grids: String,
    /// `covrank/<instance>/requests`
    pub requests: String,
    /// `covrank/<instance>/answers`
    pub answers: String,
    /// `covrank/<instance>/rankings`
    pub rankings: String,
    /// `covrank/<instance>/coverage/executed`
    pub executed: String,
    /// `covrank/<instance>/coverage/pending`
    pub pending: String,
    /// `covrank/<instance>/wake/service`: event service the hosts notify
    pub wake_service: String,
    /// `covrank/<instance>/wake/host`: event service the service notifies
    pub wake_host: String,
}

impl ServiceNames {
    /// Names for instance `instance` (ASCII letters, digits, `-`, `_`; 1 to 64 characters).
    pub fn new(instance: &str) -> Result<Self, InstanceNameError> {
        if instance.is_empty() || instance.len() > MAX_INSTANCE_LEN {
            return Err(InstanceNameError::BadLength(instance.chars().count()));
        }
        if let Some(c) = instance.chars().find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_')) {
            return Err(InstanceNameError::BadCharacter(c));
        }
        let name = |suffix: &str| format!("{SERVICE_ROOT}/{instance}/{suffix}");
        Ok(Self {
            instance: instance.to_owned(),
            global_prefix: format!("{GLOBAL_PREFIX_HEAD}{instance}{GLOBAL_PREFIX_TAIL}"),
            descriptor: name(SERVICE_DESCRIPTOR),
            events: name(SERVICE_EVENTS),
            grids: name(SERVICE_GRIDS),
            requests: name(SERVICE_REQUESTS),
            answers: name(SERVICE_ANSWERS),
            rankings: name(SERVICE_RANKINGS),
            executed: name(SERVICE_EXECUTED),
            pending: name(SERVICE_PENDING),
            wake_service: name(SERVICE_WAKE_SERVICE),
            wake_host: name(SERVICE_WAKE_HOST),
        })
    }
}
