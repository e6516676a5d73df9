//! A hint to the memory system that a value will be read soon.
//!
//! [`prefetch`] asks the core to start bringing the cache line that holds a value into its
//! caches (x86's `prefetcht0`, through `safe_arch`'s safe wrapper, already in the dependency
//! tree through nalgebra). Unlike a load it does not wait for the line: it retires at once, so
//! the work that follows runs while the line is on its way. It reads nothing and changes
//! nothing, so a program computes the same results with or without it; on targets without the
//! instruction it does nothing.

/// Starts fetching the cache line that holds `x` into every cache level; returns at once.
#[inline(always)]
pub fn prefetch<T>(x: &T) {
    #[cfg(all(any(target_arch = "x86", target_arch = "x86_64"), target_feature = "sse"))]
    safe_arch::prefetch_t0(x);
    #[cfg(not(all(any(target_arch = "x86", target_arch = "x86_64"), target_feature = "sse")))]
    let _ = x;
}

/// Prefetches `v[a..b]` (a < b <= v.len()), one element per 64-byte line and the last one.
#[inline]
pub fn prefetch_run<T>(v: &[T], a: usize, b: usize) {
    let Some(run) = v.get(a..b) else { return };
    for x in run.iter().step_by((64 / std::mem::size_of::<T>().max(1)).max(1)) {
        prefetch(x);
    }
    if let Some(last) = run.last() {
        prefetch(last);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefetching_reads_and_changes_nothing() {
        let v: Vec<f32> = (0..100).map(|i| i as f32).collect();
        let before = v.clone();
        prefetch_run(&v, 3, 90);
        // out-of-range and empty runs are ignored, not a panic
        prefetch_run(&v, 90, 200);
        prefetch_run(&v, 5, 5);
        prefetch(&v[0]);
        assert_eq!(v, before);
    }
}
