//! What a host must match to attach: QoS of every stream, wake ids and limits.

/// Event id a side notifies after publishing data.
pub const WAKE_DATA: usize = 1;
/// Event id iceoryx2 emits when the other side's notifier died (`notifier_dead_event`).
pub const WAKE_DEAD: usize = 2;
/// Event id a host notifies on `wake/service` to have the descriptor, the full ranking and both
/// full coverage grids published again (a monitor that attaches, or whose view fell behind; needs no
/// control).
pub const WAKE_RESEND: usize = 3;
/// `event_id_max_value` of both event services.
pub const WAKE_MAX_EVENT_ID: usize = 4;

/// Subscriber buffer of `events` (the service's).
pub const EVENT_BUFFER: usize = 256;
/// Subscriber buffer of `grids`; each sample holds up to the working-grid size.
pub const GRID_BUFFER: usize = 2;
/// Subscriber buffer of `requests`.
pub const REQUEST_BUFFER: usize = 16;
/// Subscriber buffer of `answers` (each host's), safe overflow: the oldest is overwritten.
pub const ANSWER_BUFFER: usize = 256;
/// Subscriber buffer of `rankings` (the latest is what matters), safe overflow.
pub const RANKING_BUFFER: usize = 4;
/// Subscriber buffer of `coverage/executed` and `coverage/pending`, safe overflow.
pub const KEYFRAME_BUFFER: usize = 1;
/// Subscriber buffer of `descriptor`, safe overflow.
pub const DESCRIPTOR_BUFFER: usize = 1;
/// History of `coverage/executed`, `coverage/pending` and `descriptor` (the other streams keep
/// none).
pub const STREAM_HISTORY: usize = 1;
/// History of `rankings`: none (a history sample makes every send dearer). A host that attaches
/// gets a ranking by asking: a controlling host by its claim, a monitor by [`WAKE_RESEND`].
pub const RANKING_HISTORY: usize = 0;
/// Borrowed samples per subscriber (every stream but `rankings`).
pub const MAX_BORROWED_SAMPLES: usize = 1;
/// Borrowed samples per subscriber of `rankings`: a host may keep the latest ranking's sample
/// while it receives the next (the covrank client writes the windows' values into its grids
/// straight from shared memory after it has handed out the ranking).
pub const RANKING_BORROWED_SAMPLES: usize = 2;
/// Publishers of each host -> service stream, and the subscribers of each service -> host stream
/// reserved for hosts that may take control: the controller plus one claiming or replacing it.
pub const HOST_SLOTS: usize = 2;
/// `config.defaults.publish_subscribe.subscriber_expired_connection_buffer` of every covrank
/// node: how many disconnected publishers a subscriber keeps while their samples are unread. A
/// subscriber scans these slots and its live connections on every `receive`, so with iceoryx2's
/// default of 128 each poll of an empty stream walks 129 slots; at most [`HOST_SLOTS`]
/// publishers feed a stream, so this many suffice.
pub const EXPIRED_CONNECTION_BUFFER: usize = HOST_SLOTS + MAX_BORROWED_SAMPLES;
/// Monitors a service takes unless configured otherwise (the descriptor says how many).
pub const DEFAULT_MAX_MONITORS: usize = 2;
/// Nodes reserved for the service itself (a running one and one restarting).
pub const SERVICE_NODES: usize = 2;
/// Default of the descriptor's `window_cells`.
pub const DEFAULT_WINDOW_CELLS: usize = 1 << 16;
/// Host -> service streams: `enable_safe_overflow` is off (a full buffer refuses the sample:
/// publish with `BackpressureStrategy::DiscardData` and treat "delivered to 0" as not delivered).
pub const HOST_STREAMS_SAFE_OVERFLOW: u8 = 0;
/// Service -> host streams: `enable_safe_overflow` is on (a slow host loses the oldest sample).
pub const SERVICE_STREAMS_SAFE_OVERFLOW: u8 = 1;

/// Subscribers of a service -> host stream for `max_monitors`.
pub const fn host_subscribers(max_monitors: usize) -> usize {
    HOST_SLOTS + max_monitors
}

/// Nodes of every service for `max_monitors`.
pub const fn max_nodes(max_monitors: usize) -> usize {
    SERVICE_NODES + HOST_SLOTS + max_monitors
}
