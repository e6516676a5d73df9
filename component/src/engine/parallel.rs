//! How many threads the engine's bulk work runs on, and the few parallel loops it uses.
//!
//! Bulk work is work made of many independent pieces: the overlays of a batch of adds
//! ([`CoverageEngine::apply_batch`](super::CoverageEngine::apply_batch), which a scenario's
//! build uses), the overlays a terrain patch recomputes, the full re-scores after a terrain or
//! priority patch, and the rows of the synthetic site. Each piece is computed on its own (a
//! pure function of the terrain, the priority, the matrices and one observation, or of one
//! band of rows), and the results are combined in the order the serial loop uses: every
//! floating-point sum adds the same numbers in the same order whatever the thread count, so the
//! answers are bit-identical on 1 thread and on many (property tests compare them bit for bit).
//!
//! The host chooses the thread count ([`Threads`]; a flight computer decides its own cores):
//! by default every core (rayon's global pool, sized by the machine unless the process set
//! `RAYON_NUM_THREADS`); `Threads::count(1)` is the serial path and builds no pool; any other
//! count gets a pool of its own.

use std::num::NonZeroUsize;
use std::sync::Arc;

use rayon::prelude::*;

/// The thread count of an engine's bulk work.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Threads {
    /// Every core: rayon's global pool (or the pool the caller runs in).
    #[default]
    All,
    /// Exactly this many threads: 1 is the serial path (no pool), more a pool of the engine's own.
    Count(NonZeroUsize),
}

impl Threads {
    /// The serial path: one thread, no pool.
    pub const SERIAL: Threads = Threads::Count(NonZeroUsize::MIN);

    /// `n` threads; 0 means every core ([`Threads::All`]).
    pub fn count(n: usize) -> Self {
        NonZeroUsize::new(n).map_or(Threads::All, Threads::Count)
    }
}

/// Where bulk work runs: on the calling thread, in the ambient rayon pool, or in a pool of
/// its own. Cloning shares the pool.
#[derive(Debug, Clone, Default)]
pub struct Workers {
    kind: Kind,
}

#[derive(Debug, Clone, Default)]
enum Kind {
    /// the calling thread only
    Serial,
    /// the rayon pool the caller runs in (the global one, all cores, unless installed otherwise)
    #[default]
    Ambient,
    /// a pool of the given size
    Pool(Arc<rayon::ThreadPool>),
}

impl Workers {
    /// The workers of `threads`. A pool that cannot be made (the system refuses a thread)
    /// leaves the serial path, with a warning: the answers are the same, only slower.
    pub fn new(threads: Threads) -> Self {
        let kind = match threads {
            Threads::All => Kind::Ambient,
            Threads::Count(n) if n.get() == 1 => Kind::Serial,
            Threads::Count(n) => {
                match rayon::ThreadPoolBuilder::new()
                    .num_threads(n.get())
                    .thread_name(|i| format!("covrank-worker-{i}"))
                    .build()
                {
                    Ok(pool) => Kind::Pool(Arc::new(pool)),
                    Err(e) => {
                        tracing::warn!(threads = n.get(), error = %e, "no worker pool; bulk work runs serially");
                        Kind::Serial
                    }
                }
            }
        };
        Workers { kind }
    }

    /// The serial path (no pool).
    pub fn serial() -> Self {
        Workers { kind: Kind::Serial }
    }

    /// How many threads the work can run on.
    pub fn threads(&self) -> usize {
        match &self.kind {
            Kind::Serial => 1,
            Kind::Ambient => rayon::current_num_threads(),
            Kind::Pool(p) => p.current_num_threads(),
        }
    }

    /// Is this the serial path?
    pub fn is_serial(&self) -> bool {
        matches!(self.kind, Kind::Serial)
    }

    /// Runs `f` where the work runs: in the pool when there is one of its own (so rayon work
    /// inside `f` uses it), else on the calling thread.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.kind {
            Kind::Pool(p) => p.install(f),
            Kind::Serial | Kind::Ambient => f(),
        }
    }

    /// `f` applied to every item, results in item order. Each thread gets its own state from
    /// `init` (scratch such as a viewshed's buffers); `f` must not depend on what the state
    /// held before (it is scratch), so the results equal the serial loop's.
    pub fn map<T, S, R>(
        &self,
        items: &[T],
        init: impl Fn() -> S + Sync + Send,
        f: impl Fn(&mut S, &T) -> R + Sync + Send,
    ) -> Vec<R>
    where
        T: Sync,
        R: Send,
    {
        if self.is_serial() || items.len() < 2 {
            let mut state = init();
            return items.iter().map(|t| f(&mut state, t)).collect();
        }
        self.install(|| items.par_iter().map_init(&init, &f).collect())
    }

    /// `f(i, chunk)` for the chunks of `chunk` items of `data` (the last may be shorter), `i`
    /// the chunk's index.
    pub fn for_each_chunk<T: Send>(&self, data: &mut [T], chunk: usize, f: impl Fn(usize, &mut [T]) + Sync + Send) {
        let chunk = chunk.max(1);
        if self.is_serial() || data.len() <= chunk {
            data.chunks_mut(chunk).enumerate().for_each(|(i, c)| f(i, c));
            return;
        }
        self.install(|| data.par_chunks_mut(chunk).enumerate().for_each(|(i, c)| f(i, c)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_counts() {
        assert_eq!(Threads::count(0), Threads::All);
        assert_eq!(Threads::count(1), Threads::SERIAL);
        assert!(Workers::new(Threads::SERIAL).is_serial());
        assert_eq!(Workers::new(Threads::SERIAL).threads(), 1);
        let two = Workers::new(Threads::count(2));
        assert!(!two.is_serial());
        assert_eq!(two.threads(), 2);
        assert!(Workers::default().threads() >= 1);
    }

    #[test]
    fn map_and_chunks_keep_the_serial_order() {
        let items: Vec<u64> = (0..1000).collect();
        for w in [Workers::serial(), Workers::new(Threads::count(3)), Workers::default()] {
            let out = w.map(
                &items,
                || 0u64,
                |calls, &x| {
                    *calls += 1;
                    x * x
                },
            );
            assert_eq!(out, items.iter().map(|x| x * x).collect::<Vec<_>>());
            let mut data = vec![0usize; 103];
            w.for_each_chunk(&mut data, 10, |i, c| c.iter_mut().enumerate().for_each(|(j, v)| *v = i * 10 + j));
            assert_eq!(data, (0..103).collect::<Vec<_>>());
        }
    }
}
