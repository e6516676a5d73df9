//! Receiving and waiting: the descriptor, this host's answers and the rankings drained from
//! their streams, the waits on them, and the calls built on the waits.

use std::sync::Arc;
use std::time::{Duration, Instant};

use covrank_ipc_types::{self as wire, RequestKind};

use super::{Client, ClientError, Ranking, Role, WaitMode};
use crate::transport::{self, ipc_err};

/// Spinning rounds of a wait between two looks at the clock (a round takes well under a
/// microsecond, so a deadline is seen within tens of microseconds).
const SPIN_CLOCK_ROUNDS: u32 = 32;

impl Client {
    pub(super) fn note_epoch(&mut self, epoch: u64) {
        if epoch != self.epoch {
            tracing::warn!(old = self.epoch, new = epoch, "service epoch changed");
            self.epoch = epoch;
            self.epoch_changed = true;
            self.held.clear();
        }
    }

    /// Drains what arrived: the descriptor, this host's answers, the full grids and the
    /// rankings (with the windows they carry), after a look at the service's liveness. In a
    /// spinning wait's rounds between two looks at the clock only answers and at most one
    /// ranking (see [`Self::wait_step`]; the next round takes the next).
    pub(super) fn pump(&mut self) -> Result<(), ClientError> {
        let light = std::mem::take(&mut self.light_pump);
        if !light {
            // (a light round leaves the liveness look, a clock read, to the clock's rounds, and
            // looks at the full grids only when a ranking's windows build on one)
            self.check_alive()?;
            self.pump_descriptor()?;
            self.pump_keyframes()?;
        }
        let mut keyframes_pumped = !light;
        self.pump_answers()?;
        // a ranking answered a message whose predecessors' answers may not all have been seen
        let mut look_again = false;
        loop {
            match self.ports.rankings.receive() {
                Ok(Some(s)) => {
                    let header = *s.user_header();
                    self.note_epoch(header.epoch);
                    if let Some(prev) = &self.latest_ranking
                        && prev.header.epoch == header.epoch
                        && header.ranking_number > prev.header.ranking_number + 1
                    {
                        self.rankings_missed += header.ranking_number - prev.header.ranking_number - 1;
                    }
                    let entries = s.payload();
                    let nr = (header.n_requested as usize).min(entries.len());
                    let np = (header.n_pending as usize).min(entries.len() - nr);
                    // the previous ranking's buffers are reused when no one holds it any more
                    if self.latest_ranking.as_mut().and_then(Arc::get_mut).is_none() {
                        self.latest_ranking = Some(Arc::new(Ranking {
                            header,
                            requested: Vec::with_capacity(nr),
                            pending: Vec::with_capacity(np),
                        }));
                    }
                    if let Some(r) = self.latest_ranking.as_mut().and_then(Arc::get_mut) {
                        r.header = header;
                        r.requested.clear();
                        r.requested.extend_from_slice(&entries[..nr]);
                        r.pending.clear();
                        r.pending.extend_from_slice(&entries[nr..nr + np]);
                    }
                    self.take_windows(s, &mut keyframes_pumped)?;
                    if header.flags & wire::RANKING_FLAG_ANSWER != 0
                        && header.host == self.host
                        && self.config.role == Role::Control
                    {
                        // (below the floor no ranking vouches for a message: nothing to look for)
                        look_again |= header.last_sequence > self.ranking_answer_floor;
                        self.answered_by_ranking = Some((header.epoch, header.last_sequence));
                    }
                    if light {
                        break;
                    }
                }
                Ok(None) => break,
                Err(e) => return Err(ipc_err("rankings receive")(e).into()),
            }
        }
        if look_again {
            // every Answer the service sent before that ranking is visible now
            self.pump_answers()?;
        }
        self.settle_full();
        self.apply_held_windows();
        Ok(())
    }

    fn pump_descriptor(&mut self) -> Result<(), ClientError> {
        loop {
            match self.ports.descriptor.receive() {
                Ok(Some(s)) => {
                    let d = *s.payload();
                    self.note_epoch(d.epoch);
                    self.descriptor = d;
                }
                Ok(None) => return Ok(()),
                Err(e) => return Err(ipc_err("descriptor receive")(e).into()),
            }
        }
    }

    /// Drains `answers`, keeping this host's in sequence order.
    fn pump_answers(&mut self) -> Result<(), ClientError> {
        let mut taken = 0;
        loop {
            let Some(answers) = &self.ports.answers else { return Ok(()) };
            match answers.receive() {
                Ok(Some(s)) => {
                    taken += 1;
                    let a = *s.payload();
                    drop(s);
                    if a.host == self.host {
                        self.note_epoch(a.epoch);
                        if a.flags & wire::ANSWER_FLAG_SEQUENCE_GAP != 0 {
                            // the messages skipped before it were never applied
                            self.ranking_answer_floor = self.ranking_answer_floor.max(a.sequence);
                        }
                        let at = self.answers_buffer.partition_point(|b| b.sequence <= a.sequence);
                        self.answers_buffer.insert(at, a);
                    }
                }
                Ok(None) => break,
                Err(e) => return Err(ipc_err("answers receive")(e).into()),
            }
        }
        if taken >= wire::ANSWER_BUFFER {
            // the buffer was full: older answers may have been overwritten
            self.ranking_answer_floor = self.ranking_answer_floor.max(self.next_sequence);
        }
        Ok(())
    }

    /// The answer [`OK`](wire::OK) to message `sequence` that a ranking gave (see
    /// [`wire::RANKING_FLAG_ANSWER`]), when no [`wire::Answer`] for it is held.
    fn ranking_answer(&self, sequence: u64) -> Option<wire::Answer> {
        let (epoch, through) = self.answered_by_ranking?;
        // (sequence 0 is the epoch acknowledgement, a request)
        let covered = sequence != 0 && sequence <= through && sequence >= self.ranking_answer_floor;
        (epoch == self.epoch && covered).then_some(wire::Answer {
            sequence,
            host: self.host,
            epoch,
            expected_sequence: sequence,
            holder: self.host,
            code: wire::OK,
            ..Default::default()
        })
    }

    /// Asks the service for the descriptor and both full grids (at most every 50 ms).
    pub(super) fn ask_resend(&mut self) {
        if self.resend_asked.is_none_or(|t| t.elapsed() >= Duration::from_millis(50)) {
            self.resend_asked = Some(Instant::now());
            tracing::debug!("coverage view behind: asking for full grids");
            let _ = self.ports.notifier.notify_with_custom_event_id(transport::WAKE_RESEND);
        }
    }

    /// One round of a wait, after a [`pump`](Self::pump) (which looked at the service's
    /// liveness, unless it was a light one): `false` once `deadline` has passed; otherwise
    /// sleeps until a notification or the liveness interval ([`WaitMode::Sleep`]), or spins once
    /// ([`WaitMode::Spin`]; the clock is read every [`SPIN_CLOCK_ROUNDS`] rounds, and the pumps
    /// of the rounds between are light: they poll only the answers and the rankings and look at
    /// neither the clock nor the liveness, so a spinning round costs two polls and little more).
    pub(super) fn wait_step(&mut self, deadline: Instant) -> Result<bool, ClientError> {
        // (nothing to take yet: the windows taken go into the views' grids now)
        self.write_taken_windows();
        if self.config.wait == WaitMode::Spin {
            self.spins = self.spins.wrapping_add(1);
            if !self.spins.is_multiple_of(SPIN_CLOCK_ROUNDS) {
                self.light_pump = true;
                core::hint::spin_loop();
                return Ok(true);
            }
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(false);
        }
        match self.config.wait {
            WaitMode::Spin => core::hint::spin_loop(),
            WaitMode::Sleep => {
                let mut dead = false;
                let _ = self.ports.listener.timed_wait(
                    |ev| {
                        if ev.id == transport::WAKE_DEAD {
                            dead = true;
                        }
                    },
                    (deadline - now).min(self.liveness.interval()),
                );
                if dead {
                    // a notifier of the instance died: this service's, or that of a predecessor
                    // whose remains were cleaned up only now (a host that connected to the
                    // restarted service hears of it too), so look at the service itself
                    self.probe_now()?;
                }
            }
        }
        Ok(true)
    }

    /// Waits for this host's answer to message `sequence`.
    pub fn wait_answer(&mut self, sequence: u64, timeout: Duration) -> Result<wire::Answer, ClientError> {
        let deadline = Instant::now() + timeout;
        // an Answer to a later message may be seen before the ranking that answered this one
        // (sent before it): look at the rankings once more before calling this answer lost
        let mut looked_again = false;
        loop {
            self.pump()?;
            while self.answers_buffer.front().is_some_and(|a| a.sequence < sequence) {
                self.answers_buffer.pop_front();
            }
            let held = self.answers_buffer.front().copied();
            let found = match held {
                Some(a) if a.sequence == sequence => {
                    self.answers_buffer.pop_front();
                    Some(a)
                }
                _ => self.ranking_answer(sequence),
            };
            if let Some(a) = found {
                self.ranking_answer_floor = self.ranking_answer_floor.max(sequence.saturating_add(1));
                return Ok(a);
            }
            if held.is_some() {
                if looked_again {
                    return Err(ClientError::AnswerLost(sequence));
                }
                looked_again = true;
                continue;
            }
            if !self.wait_step(deadline)? {
                return Err(ClientError::Timeout(timeout, "an answer"));
            }
        }
    }

    /// Waits for a ranking that reflects this host's message `sequence` (its `last_sequence` >=
    /// `sequence` under this host's control); with `full`, only a full ranking counts. A monitor
    /// takes any ranking of the current epoch whose `last_sequence` >= `sequence`.
    pub fn wait_ranking(&mut self, sequence: u64, full: bool, timeout: Duration) -> Result<Arc<Ranking>, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.pump()?;
            if let Some(r) = self.ranking_for(sequence, full) {
                return Ok(r);
            }
            if !self.wait_step(deadline)? {
                return Err(ClientError::Timeout(timeout, "a ranking"));
            }
        }
    }

    /// The latest ranking received, when it reflects `sequence` as [`Client::wait_ranking`]
    /// requires.
    fn ranking_for(&self, sequence: u64, full: bool) -> Option<Arc<Ranking>> {
        let control = self.config.role == Role::Control;
        self.latest_ranking
            .as_ref()
            .filter(|r| {
                r.header.last_sequence >= sequence
                    && r.header.epoch == self.epoch
                    && (!control || r.header.host == self.host || sequence == 0)
                    && (!full || r.header.flags & wire::RANKING_FLAG_FULL != 0)
            })
            .cloned()
    }

    /// Waits for a ranking newer than the one numbered `after` (or of another epoch); `None` when
    /// none arrived within `timeout` (a monitor's loop).
    pub fn next_ranking(
        &mut self,
        after: Option<(u64, u64)>,
        timeout: Duration,
    ) -> Result<Option<Arc<Ranking>>, ClientError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.pump()?;
            if let Some(r) = &self.latest_ranking
                && after.is_none_or(|(epoch, n)| r.header.epoch != epoch || r.header.ranking_number > n)
            {
                return Ok(Some(Arc::clone(r)));
            }
            if !self.wait_step(deadline)? {
                return Ok(None);
            }
        }
    }

    /// The latest ranking received so far (after draining what arrived).
    pub fn latest_ranking(&mut self) -> Result<Option<Arc<Ranking>>, ClientError> {
        self.pump()?;
        Ok(self.latest_ranking.clone())
    }

    /// Sends a message via `send`, waits for its answer, and when it was applied waits for the
    /// ranking after it. Returns the answer and (if applied) the ranking.
    pub fn call(
        &mut self,
        send: impl FnOnce(&mut Self) -> Result<u64, ClientError>,
        timeout: Duration,
    ) -> Result<(wire::Answer, Option<Arc<Ranking>>), ClientError> {
        let seq = send(self)?;
        let answer = self.wait_answer(seq, timeout)?;
        if answer.code != wire::OK {
            return Ok((answer, None));
        }
        // the service publishes a message's ranking before its answer: it is usually here already
        let ranking = match self.ranking_for(seq, false) {
            Some(r) => r,
            None => self.wait_ranking(seq, false, timeout)?,
        };
        Ok((answer, Some(ranking)))
    }

    /// [`Client::call`], with a refusal as [`ClientError::Refused`].
    pub fn apply(
        &mut self,
        send: impl FnOnce(&mut Self) -> Result<u64, ClientError>,
        timeout: Duration,
    ) -> Result<Arc<Ranking>, ClientError> {
        let (answer, ranking) = self.call(send, timeout)?;
        Self::accepted(&answer)?;
        ranking.ok_or(ClientError::Timeout(timeout, "a ranking"))
    }

    /// Requests and waits for the full ranking.
    pub fn full_ranking(&mut self, timeout: Duration) -> Result<Arc<Ranking>, ClientError> {
        let seq = self.request(RequestKind::FullRanking)?;
        Self::accepted(&self.wait_answer(seq, timeout)?)?;
        self.wait_ranking(seq, true, timeout)
    }

    /// Resynchronises after a new epoch: claims the instance again (a restarted service knows no
    /// controller), new sequence baseline, full ranking, fresh coverage.
    pub fn resync(&mut self, timeout: Duration) -> Result<Arc<Ranking>, ClientError> {
        let seq = self.claim(timeout)?;
        self.wait_ranking(seq, true, timeout)
    }

    /// Gives up control (the instance is free for another host); a dropped controlling client
    /// releases too.
    pub fn release(&mut self, timeout: Duration) -> Result<(), ClientError> {
        let seq = self.request(RequestKind::Release)?;
        Self::accepted(&self.wait_answer(seq, timeout)?)
    }
}
