//! A spinning thread team for parallel GEMMs called from outside the rayon pool (the usual
//! case: a model's forward and backward run on the user's thread). rayon hands such a call to
//! a pool worker and parks the caller on a condition variable, so every call pays two or three
//! thread wake-ups; on this project's 2-vCPU VM that measured 20-70 us per call (a join of two
//! 100 us halves took 171 us, median of 2000), against ~1 us for a team whose helpers spin a
//! short while between jobs, OpenMP's scheme (the caller takes part in the work, helpers spin,
//! then park). The matmul_256 product (0.2 ms) was slower on two threads than on one.
//!
//! One job runs at a time: a caller that finds the team busy, or that is itself a rayon worker
//! (whose pool is awake and would be oversubscribed), runs the parts through rayon instead;
//! `PTR_CPU_GEMM_TEAM=0` sends every job there (no helper threads are started).

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock, TryLockError};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// How long an idle helper spins for the next job before it parks. GEMMs of one layer follow
/// each other within a few elementwise ops; a parked helper costs a wake-up (tens of us here).
const SPIN: Duration = Duration::from_micros(100);

/// A job: `parts` calls of one closure, claimed one at a time.
type Job<'a> = dyn Fn(usize) + Sync + 'a;

/// Parts per job that fit the claim word (more go to rayon).
const MAX_PARTS: usize = 0xffff;

struct Team {
    /// Held by the caller for the whole job.
    busy: Mutex<()>,
    /// Bumped to publish a job; helpers wait for a change.
    epoch: AtomicU32,
    /// `epoch << 32 | next part << 16 | parts`, claimed by compare-and-swap: with the epoch
    /// and the count in the same word, a helper that slept through a whole job can neither
    /// claim a part of the next one as its own nor read a count of another job.
    claim: AtomicU64,
    finished: AtomicUsize,
    /// The job's closure as the two words of a fat pointer (valid while a part is unfinished).
    job: [AtomicUsize; 2],
    panicked: Mutex<Option<Box<dyn std::any::Any + Send>>>,
    helpers: Vec<Helper>,
}

struct Helper {
    thread: OnceLock<Thread>,
    parked: AtomicBool,
}

fn team() -> &'static Team {
    static TEAM: OnceLock<&'static Team> = OnceLock::new();
    TEAM.get_or_init(|| {
        let enabled = std::env::var("PTR_CPU_GEMM_TEAM").map_or(true, |v| v != "0");
        let n = if enabled {
            rayon::current_num_threads().saturating_sub(1)
        } else {
            0
        };
        let team: &'static Team = Box::leak(Box::new(Team {
            busy: Mutex::new(()),
            epoch: AtomicU32::new(0),
            claim: AtomicU64::new(0),
            finished: AtomicUsize::new(0),
            job: [AtomicUsize::new(0), AtomicUsize::new(0)],
            panicked: Mutex::new(None),
            helpers: (0..n)
                .map(|_| Helper {
                    thread: OnceLock::new(),
                    parked: AtomicBool::new(false),
                })
                .collect(),
        }));
        for (i, helper) in team.helpers.iter().enumerate() {
            let handle = std::thread::Builder::new()
                .name(format!("ptr-gemm-{i}"))
                .spawn(move || helper_loop(team, helper))
                .expect("spawn a GEMM helper thread");
            let _ = helper.thread.set(handle.thread().clone());
        }
        team
    })
}

/// Runs `f(0) .. f(parts - 1)` in parallel on the calling thread and the team's helpers (or
/// on rayon, see the module doc) and returns when all have finished. A panic in any part is
/// resumed on the caller.
pub fn for_each(parts: usize, f: &Job<'_>) {
    if parts <= 1 {
        if parts == 1 {
            f(0);
        }
        return;
    }
    let team = team();
    let guard = if rayon::current_thread_index().is_some()
        || team.helpers.is_empty()
        || parts > MAX_PARTS
    {
        None
    } else {
        match team.busy.try_lock() {
            Ok(guard) => Some(guard),
            // A part panicked under the last caller's guard; the team itself is intact.
            Err(TryLockError::Poisoned(poisoned)) => {
                team.busy.clear_poison();
                Some(poisoned.into_inner())
            }
            Err(TryLockError::WouldBlock) => None,
        }
    };
    let Some(_guard) = guard else {
        return rayon_for_each(0, parts, f);
    };
    // SAFETY: the fat pointer is only dereferenced for a claimed part, and this call returns
    // only after every part has finished, so `f` outlives every use.
    let words: [usize; 2] = unsafe { std::mem::transmute::<&Job<'_>, [usize; 2]>(f) };
    team.job[0].store(words[0], Ordering::Relaxed);
    team.job[1].store(words[1], Ordering::Relaxed);
    team.finished.store(0, Ordering::Relaxed);
    let epoch = team.epoch.load(Ordering::Relaxed).wrapping_add(1);
    team.claim
        .store(u64::from(epoch) << 32 | parts as u64, Ordering::Release);
    team.epoch.store(epoch, Ordering::SeqCst);
    for helper in &team.helpers {
        if helper.parked.load(Ordering::SeqCst) {
            if let Some(t) = helper.thread.get() {
                t.unpark();
            }
        }
    }
    work(team, epoch);
    let mut spins = 0u32;
    while team.finished.load(Ordering::Acquire) < parts {
        spins = spins.wrapping_add(1);
        if spins.is_multiple_of(64) {
            std::thread::yield_now();
        } else {
            std::hint::spin_loop();
        }
    }
    if let Some(payload) = team
        .panicked
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
    {
        resume_unwind(payload);
    }
}

/// Claims and runs parts of job `epoch` until none is left.
fn work(team: &Team, epoch: u32) {
    let mut word = team.claim.load(Ordering::Acquire);
    loop {
        let (job_epoch, next, parts) = ((word >> 32) as u32, (word >> 16) & 0xffff, word & 0xffff);
        if job_epoch != epoch || next >= parts {
            return;
        }
        match team.claim.compare_exchange_weak(
            word,
            word + (1 << 16),
            Ordering::AcqRel,
            Ordering::Acquire,
        ) {
            Ok(_) => {
                let words = [
                    team.job[0].load(Ordering::Relaxed),
                    team.job[1].load(Ordering::Relaxed),
                ];
                // SAFETY: written before this epoch's claim word (release) that the successful
                // swap read (acquire); this epoch's caller waits for the claimed part, so the
                // closure is alive and not yet replaced by the next job.
                let f: &Job<'_> = unsafe { std::mem::transmute::<[usize; 2], &Job<'_>>(words) };
                if let Err(payload) = catch_unwind(AssertUnwindSafe(|| f(next as usize))) {
                    *team.panicked.lock().unwrap_or_else(|e| e.into_inner()) = Some(payload);
                }
                team.finished.fetch_add(1, Ordering::Release);
                word = team.claim.load(Ordering::Acquire);
            }
            Err(now) => word = now,
        }
    }
}

fn helper_loop(team: &'static Team, me: &Helper) {
    let mut seen = 0u32;
    loop {
        let since = Instant::now();
        let mut spins = 0u32;
        loop {
            let epoch = team.epoch.load(Ordering::Acquire);
            if epoch != seen {
                seen = epoch;
                break;
            }
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) {
                std::hint::spin_loop();
            } else if since.elapsed() < SPIN {
                // Let a runnable rayon worker have this core.
                std::thread::yield_now();
            } else {
                me.parked.store(true, Ordering::SeqCst);
                // Re-check after announcing: a caller that bumped the epoch before seeing
                // `parked` does not unpark, so the helper must not sleep through it.
                if team.epoch.load(Ordering::SeqCst) == seen {
                    std::thread::park_timeout(Duration::from_millis(50));
                }
                me.parked.store(false, Ordering::SeqCst);
            }
        }
        work(team, seen);
    }
}

/// The fallback: parts `lo .. hi` by recursive rayon joins.
fn rayon_for_each(lo: usize, hi: usize, f: &Job<'_>) {
    if hi - lo == 1 {
        f(lo);
    } else {
        let mid = lo + (hi - lo) / 2;
        rayon::join(|| rayon_for_each(lo, mid, f), || rayon_for_each(mid, hi, f));
    }
}

#[cfg(test)]
mod tests {
    use super::for_each;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn every_part_runs_once() {
        for parts in [0, 1, 2, 3, 7, 64] {
            for _ in 0..50 {
                let hits: Vec<AtomicUsize> = (0..parts).map(|_| AtomicUsize::new(0)).collect();
                for_each(parts, &|i| {
                    hits[i].fetch_add(1, Ordering::Relaxed);
                });
                assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
            }
        }
    }

    #[test]
    fn nested_and_concurrent_callers_fall_back() {
        let total = AtomicUsize::new(0);
        rayon::scope(|s| {
            for _ in 0..4 {
                s.spawn(|_| {
                    for_each(5, &|_| {
                        total.fetch_add(1, Ordering::Relaxed);
                    })
                });
            }
        });
        std::thread::scope(|s| {
            for _ in 0..3 {
                s.spawn(|| {
                    for _ in 0..20 {
                        for_each(4, &|_| {
                            total.fetch_add(1, Ordering::Relaxed);
                        });
                    }
                });
            }
        });
        assert_eq!(total.load(Ordering::Relaxed), 4 * 5 + 3 * 20 * 4);
    }

    #[test]
    fn a_panicking_part_reaches_the_caller() {
        let caught = std::panic::catch_unwind(|| {
            for_each(4, &|i| {
                if i == 3 {
                    panic!("part 3 failed");
                }
            })
        });
        assert!(caught.is_err());
        // The team still works afterwards, and is not left disabled by a poisoned lock.
        for_each(2, &|_| {});
        assert!(!super::team().busy.is_poisoned());
        let n = std::sync::atomic::AtomicUsize::new(0);
        for_each(4, &|_| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 4);
    }
}
