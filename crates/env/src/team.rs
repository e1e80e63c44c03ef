//! A fixed team of threads that runs one job at a time: what a vector step needs.
//!
//! A vector step is a fork-join of about a millisecond, repeated back to back. On the 2-vCPU
//! virtual machines this project runs on, a vCPU whose thread sleeps is at times (for an hour
//! at a stretch on 2026-12-20) slow to come back, and rayon's pool, whose workers sleep
//! between jobs, then ran such joins serially: two tasks of 1 ms each took 2.2 ms per join,
//! and 64 bodies on two threads stepped at 24.7 k steps/s, below one body on one thread (31 k;
//! `vec_env_step` in `benches/env.rs`). The workers of a [`Team`] wait for the next job
//! spinning, for [`SPIN`], before they sleep, and the caller works too: the same join took
//! 1.01 ms and the 64 bodies stepped at 49.6 k steps/s. When the vCPUs wake promptly, both
//! take 1.0 ms.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering::*};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker spins for the next job before it parks: longer than what a
/// Python loop typically does between two steps (a policy's forward pass on the batch), short
/// enough that an idle batch costs little.
pub const SPIN: Duration = Duration::from_millis(2);

/// One job, run by each thread that joins it with the thread's index (the caller's is 0): it
/// claims parts, its own share first, until none is left. Erased to `'static` while it is
/// published: [`Team::run`] does not return while a worker runs it.
type Job<'a> = &'a (dyn Fn(usize) + Sync);

/// The threads `threads - 1` workers and the caller split a job between.
pub struct Team {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    /// The process the workers run in. A child forked from it (multiprocessing's default on
    /// Linux) has none of them: there the caller runs every part and nothing is joined.
    process: u32,
}

#[derive(Default)]
struct Shared {
    /// Bumped once per job; a worker joins a job when it sees a new value.
    generation: AtomicU64,
    /// The generation of the job that workers may still join; 0 once the caller closed it.
    open: AtomicU64,
    /// Points at the published [`Job`] (a reference on the caller's stack).
    job: AtomicPtr<()>,
    /// Workers inside a job: the caller waits for none before it returns.
    active: AtomicUsize,
    /// Workers parked (or about to park) on `wake`.
    parked: AtomicUsize,
    stop: AtomicBool,
    /// A worker's panic, re-raised by the caller.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    lock: Mutex<()>,
    wake: Condvar,
}

impl Team {
    /// A team of `threads` (at least 1) counting the caller: spawns `threads - 1` workers.
    pub fn new(threads: usize) -> Self {
        let shared = Arc::new(Shared::default());
        let workers = (1..threads.max(1))
            .map(|k| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("coadapt-env-{k}"))
                    .spawn(move || shared.work(k))
                    .expect("spawning a vector-env thread")
            })
            .collect();
        Self { shared, workers, process: std::process::id() }
    }

    /// The workers run in this process (it is not a forked child).
    fn workers_here(&self) -> bool {
        !self.workers.is_empty() && std::process::id() == self.process
    }

    /// Threads that share a job, the caller's included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Runs `f` on every one of `parts`. Thread t (the caller is 0) runs the t-th contiguous
    /// share of them, so the same bodies stay in the same core's cache from step to step,
    /// then claims what is left of the others': a thread the machine holds back delays the
    /// job by one part, not by its share. Returns the error of the first part (in order)
    /// that failed; a panic in any part is re-raised here, after every part has ended.
    /// `&mut`: the team runs one job at a time.
    ///
    /// # Panics
    /// When a part panicked.
    pub fn run<P: Send, E: Send>(&mut self, parts: &mut [P], f: impl Fn(&mut P) -> Result<(), E> + Sync) -> Result<(), E> {
        let first_error: Mutex<Option<(usize, E)>> = Mutex::new(None);
        let (base, len, threads) = (PartsPtr(parts.as_mut_ptr()), parts.len(), self.threads());
        // Thread t's own parts are the t-th contiguous share; `next[t]` is the next unclaimed
        // one of that share.
        let share = |t: usize| t * len / threads..(t + 1) * len / threads;
        let next: Vec<AtomicUsize> = (0..threads).map(|t| AtomicUsize::new(share(t).start)).collect();
        let job = |me: usize| {
            for t in (0..threads).map(|k| (me + k) % threads) {
                loop {
                    let k = next[t].fetch_add(1, Relaxed);
                    if k >= share(t).end {
                        break;
                    }
                    // SAFETY: part k is claimed once, so one thread alone touches it, and
                    // `parts` outlives the job.
                    let part = unsafe { &mut *base.get().add(k) };
                    if let Err(e) = f(part) {
                        let mut first = first_error.lock().unwrap_or_else(PoisonError::into_inner);
                        if first.as_ref().is_none_or(|(j, _)| k < *j) {
                            *first = Some((k, e));
                        }
                    }
                }
            }
        };
        let job: Job<'_> = &job;
        if !self.workers_here() {
            job(0);
        } else {
            let _closed = self.publish(&job);
            job(0);
        }
        if let Some(payload) = self.shared.panic.lock().unwrap_or_else(PoisonError::into_inner).take() {
            resume_unwind(payload);
        }
        match first_error.into_inner().unwrap_or_else(PoisonError::into_inner) {
            Some((_, e)) => Err(e),
            None => Ok(()),
        }
    }

    /// Hands `job` to the workers; the returned guard closes it and waits for the workers
    /// inside it, also when the caller's own parts unwind, so the job never outlives its
    /// borrow.
    fn publish<'a>(&'a self, job: &'a Job<'a>) -> Closed<'a> {
        let shared = &*self.shared;
        let generation = shared.generation.load(Relaxed) + 1;
        // A panic left by a job whose caller unwound first is that job's, not this one's.
        shared.panic.lock().unwrap_or_else(PoisonError::into_inner).take();
        shared.job.store(job as *const Job<'_> as *mut (), Relaxed);
        shared.open.store(generation, SeqCst);
        // SeqCst pairs with the parking worker's: either it sees the new generation or this
        // sees it parked and wakes it.
        shared.generation.store(generation, SeqCst);
        if shared.parked.load(SeqCst) > 0 {
            let _lock = shared.lock.lock().unwrap_or_else(PoisonError::into_inner);
            shared.wake.notify_all();
        }
        Closed(shared)
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        if !self.workers_here() {
            // A forked child's handles name threads it does not have: joining them panics.
            std::mem::forget(std::mem::take(&mut self.workers));
            return;
        }
        self.shared.stop.store(true, SeqCst);
        {
            let _lock = self.shared.lock.lock().unwrap_or_else(PoisonError::into_inner);
            self.shared.wake.notify_all();
        }
        for worker in self.workers.drain(..) {
            // A worker's panic is caught and re-raised by `run`; a join error cannot occur.
            let _ = worker.join();
        }
    }
}

/// Closes the published job on drop and waits until no worker is inside it. A worker that
/// has not joined yet never will, so a thread the machine holds back is not waited for.
struct Closed<'a>(&'a Shared);

impl Drop for Closed<'_> {
    fn drop(&mut self) {
        self.0.open.store(0, SeqCst);
        // Parts are short, so the wait is short: spin.
        let mut round = 0u32;
        while self.0.active.load(SeqCst) != 0 {
            pause(round);
            round = round.wrapping_add(1);
        }
    }
}

impl Shared {
    /// A worker's loop: wait for a job, join it while it is open, until the team is dropped.
    fn work(&self, me: usize) {
        let mut seen = 0;
        while let Some(generation) = self.next_job(seen) {
            seen = generation;
            // SeqCst pairs with `Closed`: either this sees the job closed, or the caller
            // sees this worker inside and waits for it.
            self.active.fetch_add(1, SeqCst);
            if self.open.load(SeqCst) == generation {
                // SAFETY: the job of an open generation is live until `active` is back to 0.
                let job = unsafe { *(self.job.load(Relaxed) as *const Job<'static>) };
                if let Err(payload) = catch_unwind(AssertUnwindSafe(|| job(me))) {
                    *self.panic.lock().unwrap_or_else(PoisonError::into_inner) = Some(payload);
                }
            }
            self.active.fetch_sub(1, SeqCst);
        }
    }

    /// The generation of the next job after `seen`, or `None` once the team stops: spins for
    /// [`SPIN`], then parks.
    fn next_job(&self, seen: u64) -> Option<u64> {
        let (mut since, mut round) = (Instant::now(), 0u32);
        loop {
            if self.stop.load(Acquire) {
                return None;
            }
            let generation = self.generation.load(SeqCst);
            if generation != seen {
                return Some(generation);
            }
            if round % 64 == 63 && since.elapsed() > SPIN {
                self.park(seen);
                since = Instant::now();
            } else {
                pause(round);
            }
            round = round.wrapping_add(1);
        }
    }

    /// Sleeps until a job after `seen` is published or the team stops.
    fn park(&self, seen: u64) {
        let mut lock = self.lock.lock().unwrap_or_else(PoisonError::into_inner);
        self.parked.fetch_add(1, SeqCst);
        while self.generation.load(SeqCst) == seen && !self.stop.load(SeqCst) {
            lock = self.wake.wait(lock).unwrap_or_else(PoisonError::into_inner);
        }
        self.parked.fetch_sub(1, SeqCst);
    }
}

/// One round of a spin wait: a CPU pause, and every 64th round a yield, so that a spinning
/// thread never holds back another one of this machine's.
fn pause(round: u32) {
    if round % 64 == 63 {
        std::thread::yield_now();
    } else {
        std::hint::spin_loop();
    }
}

/// The parts' base pointer, shared by the threads of one job.
struct PartsPtr<P>(*mut P);

// By hand: derived, they would ask `P: Copy`.
impl<P> Clone for PartsPtr<P> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<P> Copy for PartsPtr<P> {}

impl<P> PartsPtr<P> {
    /// The pointer (a method, so that closures capture the `Sync` wrapper, not the field).
    fn get(self) -> *mut P {
        self.0
    }
}

// SAFETY: each thread dereferences only its own part (see `Team::run`); `P: Send` lets that
// part move to another thread.
unsafe impl<P: Send> Sync for PartsPtr<P> {}
unsafe impl<P: Send> Send for PartsPtr<P> {}

#[cfg(test)]
mod tests {
    use super::*;

    /// A part that counts its runs.
    fn count(x: &mut usize) -> Result<(), ()> {
        *x += 1;
        Ok(())
    }

    /// Every part runs exactly once per job, over many back-to-back jobs, with more parts
    /// than threads, fewer, and none.
    #[test]
    fn every_part_runs_once_per_job() {
        let mut team = Team::new(3);
        for n in [0, 1, 2, 3, 17] {
            let mut parts = vec![0usize; n];
            for _ in 0..300 {
                team.run(&mut parts, count).unwrap();
            }
            assert!(parts.iter().all(|&c| c == 300), "{n} parts: {parts:?}");
        }
    }

    /// A part that counts itself in `begun`, then waits (20 s at most) until `all` parts have:
    /// only as many threads at once can finish it.
    fn wait_for_all(begun: &AtomicUsize, all: usize) -> Result<(), &'static str> {
        begun.fetch_add(1, SeqCst);
        let deadline = Instant::now() + Duration::from_secs(20);
        while begun.load(SeqCst) < all {
            if Instant::now() > deadline {
                return Err("the other parts never began");
            }
            std::thread::yield_now();
        }
        Ok(())
    }

    /// The threads run parts at the same time.
    #[test]
    fn the_threads_run_parts_at_once() {
        let mut team = Team::new(3);
        let begun = AtomicUsize::new(0);
        team.run(&mut [(); 3], |_| wait_for_all(&begun, 3)).unwrap();
    }

    /// The error of the lowest failing part is returned, whichever thread finishes first.
    #[test]
    fn first_error_in_part_order() {
        let mut team = Team::new(3);
        let mut parts: Vec<usize> = (0..9).collect();
        let got = team.run(&mut parts, |k| if *k < 4 { Ok(()) } else { Err(*k) });
        assert_eq!(got, Err(4));
    }

    /// Workers that parked after [`SPIN`] wake for the next job.
    #[test]
    fn parked_workers_wake() {
        let mut team = Team::new(2);
        let begun = AtomicUsize::new(0);
        for round in 1..=3 {
            std::thread::sleep(SPIN * 5);
            // Both parts must be under way at once, so the parked worker took one.
            team.run(&mut [(); 2], |_| wait_for_all(&begun, 2 * round)).unwrap();
        }
    }

    /// A worker's panic reaches the caller after the job ended, and the team still works.
    #[test]
    fn a_part_panic_reaches_the_caller() {
        let mut team = Team::new(2);
        let mut parts: Vec<usize> = (0..8).collect();
        let caught = catch_unwind(AssertUnwindSafe(|| {
            team.run(&mut parts, |k| {
                assert_ne!(*k, 5, "part {k} fails");
                Ok::<(), ()>(())
            })
        }));
        assert!(caught.is_err());
        team.run(&mut parts, count).unwrap();
        assert_eq!(parts, [1, 2, 3, 4, 5, 6, 7, 8]);
    }
}
