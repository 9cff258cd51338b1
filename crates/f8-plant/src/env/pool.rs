//! The threads that step a large vector env's chunks: helper threads kept alive
//! between steps (spawning threads each step would cost an eighth of a 4096-env
//! step), which claim chunks beside the stepping thread.
//!
//! The stepping thread claims chunks too, and only waits for chunks a helper has
//! already claimed: on a loaded machine, a helper that was not scheduled in time
//! costs nothing, the stepping thread does its share. (A fork-join pool that hands
//! chunks out ahead, as rayon's scopes do, waits for the helper to start them.)
//!
//! A forked child has none of its parent's helper threads, only the one that forked:
//! so the helpers belong to a process id, and a child starts its own on its first
//! large step (the parent's are leaked, never joined). No lock is taken anywhere, so a
//! fork while another thread steps cannot leave the child a locked mutex.

use std::sync::atomic::{AtomicPtr, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// How long an idle helper spins for the next batch before it parks: longer than
/// the gap between two steps of a training loop, short enough not to hold a core.
const SPIN: Duration = Duration::from_micros(200);

/// Cores the chunks split over.
pub fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |t| t.get())
}

/// One batch of jobs: `run(k)` runs job k (the count is in `Shared::unclaimed`).
struct Batch<'a> {
    run: &'a (dyn Fn(usize) + Sync),
}

struct Shared {
    /// The batch being run (a pointer to the stepping thread's stack, valid while
    /// `epoch` is not `closed`).
    batch: AtomicPtr<Batch<'static>>,
    /// Counts batches; a helper works on a batch when `epoch` has moved on.
    epoch: AtomicU64,
    /// The last batch the stepping thread stopped handing out.
    closed: AtomicU64,
    /// The jobs not yet claimed, `front << 32 | back` (`front..back`): the stepping
    /// thread claims from the front, the helpers from the back, so that each thread
    /// steps the same chunks from one step to the next and finds their data in its own
    /// cache.
    unclaimed: AtomicU64,
    /// Helpers inside a batch: the stepping thread returns only when none are.
    active: AtomicUsize,
    helpers: OnceLock<Vec<Thread>>,
}

static POOL: AtomicPtr<Shared> = AtomicPtr::new(std::ptr::null_mut());
static POOL_PID: AtomicU32 = AtomicU32::new(0);

/// The next job to run, taken from the front or the back of the unclaimed ones.
fn claim(shared: &Shared, from_back: bool) -> Option<usize> {
    let mut word = shared.unclaimed.load(Ordering::Acquire);
    loop {
        let (front, back) = (word >> 32, word & 0xffff_ffff);
        if front >= back {
            return None;
        }
        let (next, k) = if from_back {
            (front << 32 | (back - 1), back - 1)
        } else {
            ((front + 1) << 32 | back, front)
        };
        match shared.unclaimed.compare_exchange_weak(
            word,
            next,
            Ordering::AcqRel,
            Ordering::Acquire,
        ) {
            Ok(_) => return Some(k as usize),
            Err(now) => word = now,
        }
    }
}

/// Claims and runs jobs of `batch` until none are left.
fn work(shared: &Shared, batch: &Batch<'_>, from_back: bool) {
    while let Some(k) = claim(shared, from_back) {
        // A panic in a job leaves its result empty, which `run_all` reports; the
        // helper itself must live on, or the stepping thread would wait for it.
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (batch.run)(k)));
    }
}

fn helper_loop(shared: &'static Shared) {
    let mut seen = 0u64;
    loop {
        let idle_since = Instant::now();
        let epoch = loop {
            let e = shared.epoch.load(Ordering::Acquire);
            if e != seen {
                break e;
            }
            if idle_since.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                std::thread::park_timeout(Duration::from_millis(100));
            }
        };
        seen = epoch;
        // Announce first, then look: the stepping thread closes first, then looks
        // (SeqCst on both sides), so one of the two sees the other.
        shared.active.fetch_add(1, Ordering::SeqCst);
        if shared.closed.load(Ordering::SeqCst) != epoch {
            let ptr = shared.batch.load(Ordering::Acquire);
            // SAFETY: the batch is not closed and this helper is counted active, so
            // the stepping thread is still inside `run_all`, which owns the batch.
            work(shared, unsafe { &*ptr }, true);
        }
        shared.active.fetch_sub(1, Ordering::SeqCst);
    }
}

/// This process's helpers, `None` if they cannot be started.
fn pool() -> Option<&'static Shared> {
    let pid = std::process::id();
    let ptr = POOL.load(Ordering::Acquire);
    if !ptr.is_null() && POOL_PID.load(Ordering::Acquire) == pid {
        // SAFETY: pools stored here are leaked, so they live for the whole process.
        return Some(unsafe { &*ptr });
    }
    static STARTING: Mutex<()> = Mutex::new(());
    // Two threads' first large steps at once start one pool (this lock is never held
    // across a step, only while helpers start).
    let _guard = STARTING.lock().unwrap_or_else(|e| e.into_inner());
    let ptr = POOL.load(Ordering::Acquire);
    if !ptr.is_null() && POOL_PID.load(Ordering::Acquire) == pid {
        // SAFETY: as above.
        return Some(unsafe { &*ptr });
    }
    let shared: &'static Shared = Box::leak(Box::new(Shared {
        batch: AtomicPtr::new(std::ptr::null_mut()),
        epoch: AtomicU64::new(0),
        closed: AtomicU64::new(0),
        unclaimed: AtomicU64::new(0),
        active: AtomicUsize::new(0),
        helpers: OnceLock::new(),
    }));
    let mut helpers = Vec::new();
    for i in 0..threads().saturating_sub(1) {
        let handle = std::thread::Builder::new()
            .name(format!("f8stall-step-{i}"))
            .spawn(move || helper_loop(shared));
        match handle {
            Ok(h) => helpers.push(h.thread().clone()),
            Err(_) => break,
        }
    }
    let _ = shared.helpers.set(helpers);
    POOL_PID.store(0, Ordering::Release);
    POOL.store(shared as *const Shared as *mut Shared, Ordering::Release);
    POOL_PID.store(pid, Ordering::Release);
    Some(shared)
}

/// `f` over every job, on this thread and the helpers; the results in the jobs'
/// order. Calls from several threads at once are serialised by `BUSY`.
pub(crate) fn run_all<J, R, F>(jobs: Vec<J>, f: F) -> Vec<R>
where
    J: Send,
    R: Send,
    F: Fn(J) -> R + Sync,
{
    static BUSY: AtomicU32 = AtomicU32::new(0);
    if jobs.len() <= 1 {
        return jobs.into_iter().map(f).collect();
    }
    let shared = match pool() {
        Some(s) if s.helpers.get().is_some_and(|h| !h.is_empty()) => s,
        _ => return jobs.into_iter().map(f).collect(),
    };
    // One batch at a time in the pool: another thread stepping another vector env
    // meanwhile runs its chunks itself.
    if BUSY
        .compare_exchange(0, 1, Ordering::Acquire, Ordering::Relaxed)
        .is_err()
    {
        return jobs.into_iter().map(f).collect();
    }
    let n = jobs.len();
    let slots: Vec<Mutex<(Option<J>, Option<R>)>> = jobs
        .into_iter()
        .map(|j| Mutex::new((Some(j), None)))
        .collect();
    let run = |k: usize| {
        let mut slot = slots[k].lock().unwrap_or_else(|e| e.into_inner());
        if let Some(job) = slot.0.take() {
            slot.1 = Some(f(job));
        }
    };
    let batch = Batch { run: &run };
    shared.unclaimed.store(n as u64, Ordering::Release);
    shared.batch.store(
        &batch as *const Batch<'_> as *mut Batch<'static>,
        Ordering::Release,
    );
    let epoch = shared.epoch.fetch_add(1, Ordering::AcqRel) + 1;
    for h in shared.helpers.get().into_iter().flatten() {
        h.unpark();
    }
    work(shared, &batch, false);
    shared.closed.store(epoch, Ordering::SeqCst);
    while shared.active.load(Ordering::SeqCst) != 0 {
        std::hint::spin_loop();
    }
    BUSY.store(0, Ordering::Release);
    slots
        .into_iter()
        .map(|s| {
            s.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .1
                .expect("every job ran")
        })
        .collect()
}

/// Zeroes `buffers` on the pool's threads, in pieces of 16 KiB: the N-long zeroed
/// arrays of a large vector's ending step (300 KB at 4096 sub-envs), which one thread
/// zeroing alone made the other wait for.
pub fn zero_all(buffers: Vec<&mut [std::mem::MaybeUninit<u8>]>) {
    const PIECE: usize = 16 * 1024;
    let pieces: Vec<&mut [std::mem::MaybeUninit<u8>]> = buffers
        .into_iter()
        .flat_map(|b| b.chunks_mut(PIECE))
        .collect();
    run_all(pieces, |p| p.fill(std::mem::MaybeUninit::new(0)));
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::MaybeUninit;

    #[test]
    fn zero_all_zeroes_every_byte_of_every_buffer() {
        // Sizes around the 16 KiB pieces, and an empty one.
        let sizes = [0usize, 1, 16 * 1024 - 1, 16 * 1024, 16 * 1024 + 1, 100_000];
        let mut buffers: Vec<Vec<MaybeUninit<u8>>> = sizes
            .iter()
            .map(|&n| vec![MaybeUninit::new(0xAB); n])
            .collect();
        zero_all(buffers.iter_mut().map(|b| b.as_mut_slice()).collect());
        for (b, &n) in buffers.iter().zip(&sizes) {
            assert_eq!(b.len(), n);
            // SAFETY: every byte was written (0xAB, then 0).
            assert!(b.iter().all(|x| unsafe { x.assume_init() } == 0));
        }
    }
}
