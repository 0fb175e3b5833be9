//! The worker pools: heavy work runs on tokio's blocking threads, at most `workers` at once per
//! pool, with at most `queue` more waiting; beyond that a request is refused with 503 at once
//! instead of piling up, its `Retry-After` the time the backlog is expected to take.
//!
//! The service has two pools (two lanes): one for LUT builds (seconds to minutes each) and one
//! for the work on a set already built (bakes, encodes, large radiance requests: milliseconds),
//! so a map of a cached set never waits behind a build.

use super::error::ApiError;
use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;
use tokio::sync::Semaphore;

/// The longest `Retry-After` the service asks for, seconds.
const MAX_RETRY_AFTER_S: f64 = 300.0;

pub struct WorkPool {
    /// What the pool runs, for messages (`LUT builds`, `bakes`).
    name: &'static str,
    permits: Arc<Semaphore>,
    /// Jobs running or waiting for a permit.
    admitted: AtomicUsize,
    workers: usize,
    queue: usize,
    /// Jobs refused because the queue was full.
    pub rejected: AtomicU64,
    /// Jobs that gave up their place before they ran (every client had left).
    pub abandoned: AtomicU64,
    /// A moving mean of the run time of a job, seconds (f64 bits), for `Retry-After`.
    mean_run_s: AtomicU64,
}

/// A place in the pool (running or queued), held until the job ends or is abandoned.
pub struct Ticket {
    pool: Arc<WorkPool>,
}

impl Drop for Ticket {
    fn drop(&mut self) {
        self.pool.admitted.fetch_sub(1, Ordering::AcqRel);
    }
}

/// How a job went: its result, and the seconds it waited for a worker and ran.
pub struct Timed<R> {
    pub value: R,
    pub queue_s: f64,
    pub run_s: f64,
}

impl WorkPool {
    pub fn new(
        name: &'static str,
        workers: usize,
        queue: usize,
        first_guess_s: f64,
    ) -> Arc<WorkPool> {
        let workers = workers.max(1);
        Arc::new(WorkPool {
            name,
            permits: Arc::new(Semaphore::new(workers)),
            admitted: AtomicUsize::new(0),
            workers,
            queue,
            rejected: AtomicU64::new(0),
            abandoned: AtomicU64::new(0),
            mean_run_s: AtomicU64::new(first_guess_s.to_bits()),
        })
    }

    /// Runs `job` here when it is `small` (cheaper than a hop to a worker thread), else on
    /// the pool like any heavy job ([`WorkPool::try_admit`], [`Ticket::run`]).
    pub async fn run_unless_small<R, F>(
        self: &Arc<Self>,
        small: bool,
        job: F,
    ) -> Result<R, ApiError>
    where
        R: Send + 'static,
        F: FnOnce() -> R + Send + 'static,
    {
        if small {
            Ok(job())
        } else {
            self.try_admit()?.run(job).await
        }
    }

    /// Seconds until the backlog (running and queued jobs) is expected to be done: the
    /// jobs ahead per worker times the mean run time, at least 1.
    pub fn retry_after_s(&self) -> u64 {
        let mean = f64::from_bits(self.mean_run_s.load(Ordering::Relaxed));
        let ahead = self.admitted.load(Ordering::Acquire) as f64;
        let s = (ahead / self.workers as f64 * mean).ceil();
        if s.is_finite() {
            s.clamp(1.0, MAX_RETRY_AFTER_S) as u64
        } else {
            1
        }
    }

    fn record_run(&self, seconds: f64) {
        // A moving mean over about the last eight jobs; races only lose a sample.
        let old = f64::from_bits(self.mean_run_s.load(Ordering::Relaxed));
        let new = old + (seconds - old) / 8.0;
        self.mean_run_s.store(new.to_bits(), Ordering::Relaxed);
    }

    /// Takes a place for one job, or refuses with 503 when `workers + queue` are taken.
    pub fn try_admit(self: &Arc<Self>) -> Result<Ticket, ApiError> {
        let limit = self.workers + self.queue;
        let taken = self
            .admitted
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < limit).then_some(n + 1)
            });
        match taken {
            Ok(_) => Ok(Ticket {
                pool: Arc::clone(self),
            }),
            Err(_) => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                Err(ApiError::Busy {
                    detail: format!(
                        "all {} workers for {} are busy and {} jobs are queued; try again shortly",
                        self.workers, self.name, self.queue
                    ),
                    retry_after_s: self.retry_after_s(),
                })
            }
        }
    }

    pub fn workers(&self) -> usize {
        self.workers
    }

    pub fn queue_capacity(&self) -> usize {
        self.queue
    }

    /// Jobs running now.
    pub fn running(&self) -> usize {
        self.workers - self.permits.available_permits().min(self.workers)
    }

    /// Jobs admitted and waiting for a worker.
    pub fn queued(&self) -> usize {
        self.admitted
            .load(Ordering::Acquire)
            .saturating_sub(self.running())
    }
}

impl Ticket {
    /// Waits for a worker, then runs `job` on a blocking thread. The permit and the ticket move
    /// into the job, so a client that goes away does not free a worker that is still busy.
    pub async fn run<R, F>(self, job: F) -> Result<R, ApiError>
    where
        R: Send + 'static,
        F: FnOnce() -> R + Send + 'static,
    {
        match self.run_unless(job, std::future::pending::<()>()).await {
            Some(t) => t.map(|t| t.value),
            None => Err(ApiError::internal("the job was abandoned")),
        }
    }

    /// [`Ticket::run`], but gives up its place (answering `None`) if `abandoned` resolves
    /// while the job still waits for a worker; once running, the job runs to its end.
    pub async fn run_unless<R, F>(
        self,
        job: F,
        abandoned: impl Future<Output = ()>,
    ) -> Option<Result<Timed<R>, ApiError>>
    where
        R: Send + 'static,
        F: FnOnce() -> R + Send + 'static,
    {
        let t0 = Instant::now();
        let permits = Arc::clone(&self.pool.permits);
        let permit = tokio::select! {
            p = permits.acquire_owned() => p,
            _ = abandoned => {
                self.pool.abandoned.fetch_add(1, Ordering::Relaxed);
                return None;
            }
        };
        let permit = match permit {
            Ok(p) => p,
            Err(_) => return Some(Err(ApiError::internal("the worker pool is closed"))),
        };
        let queue_s = t0.elapsed().as_secs_f64();
        let pool = Arc::clone(&self.pool);
        let ran = tokio::task::spawn_blocking(move || {
            let _held = (permit, self);
            let t1 = Instant::now();
            let value = job();
            (value, t1.elapsed().as_secs_f64())
        })
        .await;
        Some(match ran {
            Ok((value, run_s)) => {
                pool.record_run(run_s);
                Ok(Timed {
                    value,
                    queue_s,
                    run_s,
                })
            }
            Err(e) => Err(ApiError::internal(format!("a worker failed: {e}"))),
        })
    }
}
