//! The worker pool: heavy work (LUT builds, bakes, encodes) runs on tokio's blocking threads,
//! at most `workers` at once, with at most `queue` more waiting; beyond that a request is
//! refused with 503 at once instead of piling up.

use super::error::ApiError;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use tokio::sync::Semaphore;

pub struct WorkPool {
    permits: Arc<Semaphore>,
    /// Jobs running or waiting for a permit.
    admitted: AtomicUsize,
    workers: usize,
    queue: usize,
    /// Jobs refused because the queue was full.
    pub rejected: AtomicU64,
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

impl WorkPool {
    pub fn new(workers: usize, queue: usize) -> Arc<WorkPool> {
        let workers = workers.max(1);
        Arc::new(WorkPool {
            permits: Arc::new(Semaphore::new(workers)),
            admitted: AtomicUsize::new(0),
            workers,
            queue,
            rejected: AtomicU64::new(0),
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
                        "all {} workers are busy and {} jobs are queued; try again shortly",
                        self.workers, self.queue
                    ),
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
        let permit = Arc::clone(&self.pool.permits)
            .acquire_owned()
            .await
            .map_err(|_| ApiError::internal("the worker pool is closed"))?;
        tokio::task::spawn_blocking(move || {
            let _held = (permit, self);
            job()
        })
        .await
        .map_err(|e| ApiError::internal(format!("a worker failed: {e}")))
    }
}
