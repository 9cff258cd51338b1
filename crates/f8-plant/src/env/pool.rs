//! The threads that step a large vector env's chunks: a rayon pool kept alive between
//! steps (spawning threads each step would cost an eighth of a 4096-env step), with
//! the stepping thread running the first chunk itself.
//!
//! A forked child has none of its parent's worker threads, only the one that forked:
//! a pool inherited from the parent would wait for ever. So the pool belongs to a
//! process id; a child builds its own on its first large step (the parent's is leaked,
//! never joined). No lock is held across that check, so a fork taken while another
//! thread steps cannot leave the child a locked mutex.

use std::sync::atomic::{AtomicPtr, AtomicU32, Ordering};

static POOL: AtomicPtr<rayon::ThreadPool> = AtomicPtr::new(std::ptr::null_mut());
static POOL_PID: AtomicU32 = AtomicU32::new(0);

/// Cores the chunks split over.
pub fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |t| t.get())
}

/// This process's pool of `threads() - 1` workers, `None` if it cannot be built.
fn pool() -> Option<&'static rayon::ThreadPool> {
    let pid = std::process::id();
    let ptr = POOL.load(Ordering::Acquire);
    if !ptr.is_null() && POOL_PID.load(Ordering::Acquire) == pid {
        // SAFETY: pools stored here are leaked, so they live for the whole process.
        return Some(unsafe { &*ptr });
    }
    let built = rayon::ThreadPoolBuilder::new()
        .num_threads(threads().saturating_sub(1).max(1))
        .thread_name(|i| format!("f8stall-step-{i}"))
        .build()
        .ok()?;
    let leaked: &'static rayon::ThreadPool = Box::leak(Box::new(built));
    POOL_PID.store(0, Ordering::Release);
    POOL.store(leaked as *const _ as *mut _, Ordering::Release);
    POOL_PID.store(pid, Ordering::Release);
    Some(leaked)
}

/// `f` over every job, the first on this thread and the rest on the pool; the
/// results in the jobs' order.
pub(crate) fn run_all<J, R, F>(jobs: Vec<J>, f: F) -> Vec<R>
where
    J: Send,
    R: Send,
    F: Fn(J) -> R + Sync,
{
    if jobs.len() <= 1 {
        return jobs.into_iter().map(f).collect();
    }
    let Some(pool) = pool() else {
        return jobs.into_iter().map(f).collect();
    };
    let mut results: Vec<Option<R>> = (0..jobs.len()).map(|_| None).collect();
    let mut jobs = jobs.into_iter();
    let first = jobs.next().expect("two jobs or more");
    let (head, rest) = results.split_at_mut(1);
    let f = &f;
    pool.in_place_scope(|scope| {
        for (job, slot) in jobs.zip(rest.iter_mut()) {
            scope.spawn(move |_| *slot = Some(f(job)));
        }
        head[0] = Some(f(first));
    });
    results
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}
