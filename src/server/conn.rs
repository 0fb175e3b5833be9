//! Connections: the accept loop, and what bounds each connection before a request reaches the
//! router — the header-read timeout, the idle keep-alive timeout, the connection cap, and the
//! shutdown deadline. `axum::serve` offers none of these, so the loop is hyper's HTTP/1
//! connection builder driven by hand (docs/reliability.md §2).
//!
//! - **Header-read timeout** (hyper's own): a request head not complete within it closes the
//!   connection (slowloris).
//! - **Idle timeout**: a connection that has moved no byte either way for that long is asked to
//!   close (at once when idle between requests; after its answer when one is being made); one
//!   still silent after twice as long is dropped (a reader that never reads). While more than
//!   three quarters of the cap are taken, idle connections get the header-read timeout
//!   instead, so idle clients cannot keep others out.
//! - **Connection cap**: at most `max_connections` at once, never more than the open-file
//!   limit allows (some descriptors stay for the listener, logs and work); one more is answered
//!   503 with a problem body and closed, never left waiting in the kernel's queue.
//! - **Shutdown**: no new connections; every connection is asked to close after its current
//!   answer; what is still open after the grace is dropped, and counted in the log.
//! - **Both `Content-Length` and `Transfer-Encoding`** on the first request of a connection:
//!   hyper drops the length (and closes after the answer) before the router sees it, so the
//!   socket reads the first head itself and marks the request ([`BothLengths`]); the router
//!   answers it 400. (On later requests of a keep-alive connection hyper's own handling
//!   stands: chunked framing wins and the connection closes after the answer.)
//! - **Errors hyper answers itself** (a head too large, a URI too long, a head that cannot be
//!   parsed) come with an empty body; [`Tracked`] rewrites them into problems, like every
//!   other error the service answers.

use super::error::ApiError;
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, watch};

/// Descriptors kept free below the open-file limit: the listener, logs, and the files and
/// sockets the service opens itself.
const RESERVED_FDS: usize = 64;
/// How often a connection checks whether it has been idle too long.
const IDLE_CHECK: Duration = Duration::from_millis(250);

/// The limits of [`serve_connections`].
#[derive(Clone, Debug)]
pub struct ConnLimits {
    pub header_read_timeout: Duration,
    pub idle_timeout: Duration,
    pub max_connections: usize,
    pub shutdown_grace: Duration,
    /// Largest request head (request line and headers) hyper buffers.
    pub max_head_bytes: usize,
}

/// The connection cap actually used: the one asked for, but never more than the open-file
/// limit leaves room for (Linux: read from `/proc/self/limits`; elsewhere as asked).
pub fn effective_cap(asked: usize) -> usize {
    let soft = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3).map(str::to_string))
        })
        .and_then(|v| v.parse::<usize>().ok());
    match soft {
        Some(n) => asked.min(n.saturating_sub(RESERVED_FDS).max(1)),
        None => asked.max(1),
    }
}

/// Milliseconds since `epoch`, as stored in the activity clock of a connection.
fn ms_since(epoch: Instant) -> u64 {
    epoch.elapsed().as_millis() as u64
}

/// A socket that records when it last moved a byte, and rewrites hyper's bodiless error
/// answers into problems.
struct Tracked {
    inner: TcpStream,
    epoch: Instant,
    last: Arc<AtomicU64>,
    /// A replacement answer still to be written (its unwritten rest).
    pending: Vec<u8>,
    /// The first request head as read so far, until it is complete (then emptied).
    head: Vec<u8>,
    head_done: bool,
    /// Set when that head has both `Content-Length` and `Transfer-Encoding`: hyper drops the
    /// length before the router could see it, so the socket notices.
    smuggled: Arc<AtomicBool>,
}

/// Marks a request whose head had both `Content-Length` and `Transfer-Encoding`.
#[derive(Clone, Copy, Debug)]
pub struct BothLengths;

/// Whether a complete request head names both framings.
fn names_both_lengths(head: &[u8]) -> bool {
    let text = String::from_utf8_lossy(head).to_ascii_lowercase();
    let has = |name: &str| text.split("\r\n").skip(1).any(|l| l.starts_with(name));
    has("content-length:") && has("transfer-encoding:")
}

/// hyper's own error answer (status 400, 414 or 431, empty body), as it writes it: one
/// slice, the whole head. The service's own answers with these statuses always have a body.
fn hyper_error_status(buf: &[u8]) -> Option<u16> {
    let rest = buf.strip_prefix(b"HTTP/1.1 ")?;
    let status = match rest.get(..4)? {
        b"400 " => 400,
        b"414 " => 414,
        b"431 " => 431,
        _ => return None,
    };
    let head_end = buf.windows(4).position(|w| w == b"\r\n\r\n")?;
    // Only a complete head with nothing after it.
    if head_end + 4 != buf.len() {
        return None;
    }
    let head = String::from_utf8_lossy(&buf[..head_end]).to_ascii_lowercase();
    head.contains("\r\ncontent-length: 0").then_some(status)
}

/// The problem that replaces hyper's bodiless answer.
fn problem_bytes(status: u16) -> Vec<u8> {
    let error = match status {
        414 => ApiError::UriTooLong,
        431 => ApiError::HeadersTooLarge,
        _ => ApiError::Malformed {
            detail: "the request head could not be parsed as HTTP/1.1".into(),
        },
    };
    let problem = error.problem_json();
    let mut out = format!(
        "HTTP/1.1 {}\r\ncontent-type: application/problem+json\r\ncontent-length: {}\r\nconnection: close\r\nserver: {}\r\n\r\n",
        error.status(),
        problem.len(),
        super::version::SERVER_HEADER
    )
    .into_bytes();
    out.extend_from_slice(&problem);
    out
}

impl Tracked {
    fn touch(&self) {
        self.last.store(ms_since(self.epoch), Ordering::Relaxed);
    }

    /// Writes what is left of a replacement answer; Ready once it is all written.
    fn poll_pending(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        while !self.pending.is_empty() {
            match Pin::new(&mut self.inner).poll_write(cx, &self.pending) {
                Poll::Ready(Ok(0)) => return Poll::Ready(Err(io::ErrorKind::WriteZero.into())),
                Poll::Ready(Ok(n)) => {
                    self.pending.drain(..n);
                    self.touch();
                }
                Poll::Ready(Err(e)) => return Poll::Ready(Err(e)),
                Poll::Pending => return Poll::Pending,
            }
        }
        Poll::Ready(Ok(()))
    }
}

impl AsyncRead for Tracked {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.touch();
            if !self.head_done {
                let this = &mut *self;
                this.head.extend_from_slice(&buf.filled()[before..]);
                if let Some(end) = this.head.windows(4).position(|w| w == b"\r\n\r\n") {
                    if names_both_lengths(&this.head[..end]) {
                        this.smuggled.store(true, Ordering::Relaxed);
                    }
                    this.head_done = true;
                    this.head = Vec::new();
                } else if this.head.len() > 1 << 20 {
                    // hyper refuses a head this long itself.
                    this.head_done = true;
                    this.head = Vec::new();
                }
            }
        }
        r
    }
}

impl AsyncWrite for Tracked {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = &mut *self;
        if !this.pending.is_empty() {
            // A replacement is being written: what hyper sends after it is dropped (it
            // closes the connection after its error answer).
            return match this.poll_pending(cx) {
                Poll::Ready(Ok(())) => Poll::Ready(Ok(buf.len())),
                Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
                Poll::Pending => Poll::Pending,
            };
        }
        if let Some(status) = hyper_error_status(buf) {
            this.pending = problem_bytes(status);
            return match this.poll_pending(cx) {
                Poll::Ready(Err(e)) => Poll::Ready(Err(e)),
                // Written or under way: hyper's buffer counts as written either way.
                _ => Poll::Ready(Ok(buf.len())),
            };
        }
        let r = Pin::new(&mut this.inner).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            this.touch();
        }
        r
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = &mut *self;
        let mut filled = bufs.iter().filter(|b| !b.is_empty());
        // hyper's own error answer is its head alone: one slice.
        if !this.pending.is_empty()
            || matches!((filled.next(), filled.next()), (Some(b), None) if hyper_error_status(b).is_some())
        {
            let one = bufs
                .iter()
                .find(|b| !b.is_empty())
                .map_or(&[][..], |b| &b[..]);
            return Pin::new(this).poll_write(cx, one);
        }
        let r = Pin::new(&mut this.inner).poll_write_vectored(cx, bufs);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            this.touch();
        }
        r
    }

    fn is_write_vectored(&self) -> bool {
        true
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = &mut *self;
        match this.poll_pending(cx) {
            Poll::Ready(Ok(())) => Pin::new(&mut this.inner).poll_flush(cx),
            other => other,
        }
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = &mut *self;
        match this.poll_pending(cx) {
            Poll::Ready(Ok(())) => Pin::new(&mut this.inner).poll_shutdown(cx),
            other => other,
        }
    }
}

/// Answers a connection over the cap with a 503 problem and closes it.
async fn refuse(mut stream: TcpStream, cap: usize) {
    let e = ApiError::Busy {
        detail: format!(
            "the server holds its limit of {cap} connections (--max-connections); try again shortly"
        ),
        retry_after_s: 1,
    };
    let body = e.problem_json();
    let head = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/problem+json\r\ncontent-length: {}\r\nretry-after: 1\r\nconnection: close\r\nserver: {}\r\n\r\n",
        body.len(),
        super::version::SERVER_HEADER
    );
    let write = async {
        stream.write_all(head.as_bytes()).await?;
        stream.write_all(&body).await?;
        stream.shutdown().await
    };
    let _ = tokio::time::timeout(Duration::from_secs(1), write).await;
}

/// Serves `listener` with `app` until `shutdown` resolves, then drains for at most the grace.
/// Returns the number of connections still open at the deadline (dropped).
pub async fn serve_connections(
    listener: TcpListener,
    app: Router,
    limits: ConnLimits,
    shutdown: impl Future<Output = ()> + Send + 'static,
    on_connection: impl Fn(bool) + Send + Sync + 'static,
) -> usize {
    let cap = effective_cap(limits.max_connections);
    if cap < limits.max_connections {
        tracing::warn!(
            asked = limits.max_connections,
            cap,
            "the open-file limit allows fewer connections than --max-connections"
        );
    }
    let slots = Arc::new(Semaphore::new(cap));
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        .max_buf_size(limits.max_head_bytes.max(8192))
        // Vectored writes: hyper queues a body's `Bytes` as they are instead of copying them
        // into its own buffer, so clients of one cached image share its one buffer.
        .writev(true)
        .keep_alive(true);
    let http = Arc::new(http);
    let on_connection = Arc::new(on_connection);
    let epoch = Instant::now();
    tokio::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            biased;
            _ = &mut shutdown => break,
            a = listener.accept() => a,
        };
        let (stream, _peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of descriptors or a connection reset before it was accepted: wait a
                // moment rather than spin, and go on serving.
                tracing::warn!(error = %e, "accept failed");
                tokio::time::sleep(Duration::from_millis(20)).await;
                continue;
            }
        };
        let Ok(slot) = Arc::clone(&slots).try_acquire_owned() else {
            on_connection(false);
            tokio::spawn(refuse(stream, cap));
            continue;
        };
        on_connection(true);
        let _ = stream.set_nodelay(true);
        let last = Arc::new(AtomicU64::new(ms_since(epoch)));
        let smuggled = Arc::new(AtomicBool::new(false));
        let io = TokioIo::new(Tracked {
            inner: stream,
            epoch,
            last: Arc::clone(&last),
            pending: Vec::new(),
            head: Vec::new(),
            head_done: false,
            smuggled: Arc::clone(&smuggled),
        });
        let inner = TowerToHyperService::new(app.clone());
        let service = hyper::service::service_fn(
            move |mut req: axum::http::Request<hyper::body::Incoming>| {
                if smuggled.load(Ordering::Relaxed) {
                    req.extensions_mut().insert(BothLengths);
                }
                hyper::service::Service::call(&inner, req)
            },
        );
        let http = Arc::clone(&http);
        let mut stop = stop_rx.clone();
        let slots_seen = Arc::clone(&slots);
        let limits = limits.clone();
        tokio::spawn(async move {
            let _slot = slot;
            let conn = http.serve_connection(io, service);
            tokio::pin!(conn);
            let mut closing = false;
            let mut tick = tokio::time::interval(IDLE_CHECK);
            loop {
                tokio::select! {
                    _ = conn.as_mut() => break,
                    _ = stop.wait_for(|s| *s), if !closing => {
                        conn.as_mut().graceful_shutdown();
                        closing = true;
                    }
                    _ = tick.tick() => {
                        let silent = Duration::from_millis(ms_since(epoch).saturating_sub(last.load(Ordering::Relaxed)));
                        let crowded = slots_seen.available_permits() < cap / 4;
                        let limit = if crowded {
                            limits.header_read_timeout.min(limits.idle_timeout)
                        } else {
                            limits.idle_timeout
                        };
                        if !closing && silent >= limit {
                            conn.as_mut().graceful_shutdown();
                            closing = true;
                        } else if silent >= 2 * limits.idle_timeout {
                            // Still silent long after it was asked to close: a peer that
                            // neither reads nor sends.
                            break;
                        }
                    }
                }
            }
        });
    }
    drop(listener);
    let _ = stop_tx.send(true);
    let open = cap - slots.available_permits();
    if open > 0 {
        tracing::info!(
            connections = open,
            grace_s = limits.shutdown_grace.as_secs_f64(),
            "draining"
        );
    }
    let all = u32::try_from(cap).unwrap_or(u32::MAX);
    match tokio::time::timeout(limits.shutdown_grace, slots.acquire_many(all)).await {
        Ok(_) => 0,
        Err(_) => cap - slots.available_permits(),
    }
}
