//! The HTTP layer, built to survive hostile clients on the same machine or network.
//!
//! - A request line and headers over [`MAX_HEAD`] bytes get 431 and the connection closes;
//!   no more than that is ever buffered for a request's head.
//! - A connection that sends no complete head within [`HEADER_TIMEOUT`] (when it opens, or
//!   idle between requests) is closed.
//! - The `Host` check, then the token check come before any byte of a body is read; a
//!   declared body over [`MAX_BODY`] gets 413 unread. Refusals that leave a body unread
//!   close the connection rather than drain it. An accepted body must arrive within
//!   [`BODY_TIMEOUT`].
//! - Open connections are capped well below the descriptor limit ([`connection_cap`]): a new
//!   one over the cap closes the oldest connection with no request in progress. When
//!   `accept` fails all the same, an idle connection is closed (on EMFILE the cap goes down
//!   too) and the server tries again, after a moment when nothing could be freed; the
//!   listener is never given up.
//! - Rendering runs on at most [`WORKERS`] blocking threads at once.
//!
//! No signal is handled here: Ctrl-C ends the process wherever it is.

use super::api::{self, Reply, MAX_BODY};
use super::state::State;
use bytes::Bytes;
use http_body_util::{BodyExt, Full, Limited};
use hyper::body::{Body, Incoming};
use hyper::header::{HeaderName, HeaderValue, CONNECTION, COOKIE, HOST};
use hyper::{Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::BTreeMap;
use std::convert::Infallible;
use std::future::{poll_fn, Future};
use std::net::{IpAddr, SocketAddr};
use std::pin::pin;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::Poll;
use std::time::{Duration, Instant};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, Semaphore};

/// Requests rendered at once (each may use rayon's threads as well).
pub const WORKERS: usize = 4;
/// Most bytes of a request line and headers together.
pub const MAX_HEAD: usize = 16 << 10;
/// Time a connection has to send a complete request head.
pub const HEADER_TIMEOUT: Duration = Duration::from_secs(10);
/// Time an accepted request body has to arrive in full.
pub const BODY_TIMEOUT: Duration = Duration::from_secs(10);
/// Pause after an `accept` error that is not about one connection (EMFILE, ENFILE, ENOMEM).
const ACCEPT_BACKOFF: Duration = Duration::from_millis(50);
/// The connection cap never goes below this (a page loads several resources at once).
const MIN_CAP: usize = 4;
/// `errno` of "too many open files" for this process (the same on Linux, macOS and BSDs).
const EMFILE: i32 = 24;
/// Pending connections the kernel queues: enough that a flood does not make a real client's
/// connect wait for a SYN retry.
const BACKLOG: u32 = 1024;

/// The most connections held open: half the soft descriptor limit less a margin (for the
/// listener, the runtime, standard streams, exports), between 8 and 512.
pub fn connection_cap(soft_nofile: Option<u64>) -> usize {
    let soft = soft_nofile.unwrap_or(256);
    ((soft / 2).saturating_sub(16)).clamp(8, 512) as usize
}

/// The soft `RLIMIT_NOFILE` of this process (Linux: from `/proc/self/limits`).
pub fn soft_nofile() -> Option<u64> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits.lines().find(|l| l.starts_with("Max open files"))?;
    let soft = line["Max open files".len()..].split_whitespace().next()?;
    if soft == "unlimited" {
        return Some(u64::MAX);
    }
    soft.parse().ok()
}

/// One open connection, as the cap sees it.
struct Conn {
    /// Requests of this connection in progress (between the head and the response).
    busy: AtomicUsize,
    /// Closes the connection.
    kill: Notify,
}

/// The open connections, oldest first.
struct Conns {
    /// The most held open; lowered when `accept` runs out of descriptors all the same.
    cap: AtomicUsize,
    next: Mutex<(u64, BTreeMap<u64, Arc<Conn>>)>,
}

impl Conns {
    /// Registers a new connection. Over the cap, the oldest idle one is told to close
    /// (`evicted`); with none idle, `None`: the new one is refused.
    fn admit(&self) -> Option<(u64, Arc<Conn>, bool)> {
        let mut g = self.next.lock().unwrap_or_else(|e| e.into_inner());
        let (next, open) = &mut *g;
        let mut evicted = false;
        if open.len() >= self.cap.load(Ordering::SeqCst) {
            if !Self::evict_locked(open) {
                return None;
            }
            evicted = true;
        }
        let id = *next;
        *next += 1;
        let conn = Arc::new(Conn {
            busy: AtomicUsize::new(0),
            kill: Notify::new(),
        });
        open.insert(id, Arc::clone(&conn));
        Some((id, conn, evicted))
    }

    /// Out of descriptors with the connections open now: holds one fewer from now on (at
    /// least [`MIN_CAP`]) and tells the oldest idle one to close (false when every one is
    /// busy). The new cap.
    fn out_of_descriptors(&self) -> (usize, bool) {
        let mut g = self.next.lock().unwrap_or_else(|e| e.into_inner());
        let cap = g.1.len().saturating_sub(1).max(MIN_CAP);
        let cap = self.cap.fetch_min(cap, Ordering::SeqCst).min(cap);
        (cap, Self::evict_locked(&mut g.1))
    }

    /// Tells the oldest idle connection to close; false when every one is busy.
    fn evict_oldest_idle(&self) -> bool {
        let mut g = self.next.lock().unwrap_or_else(|e| e.into_inner());
        Self::evict_locked(&mut g.1)
    }

    fn evict_locked(open: &mut BTreeMap<u64, Arc<Conn>>) -> bool {
        let Some(id) = open
            .iter()
            .find(|(_, c)| c.busy.load(Ordering::SeqCst) == 0)
            .map(|(&id, _)| id)
        else {
            return false;
        };
        if let Some(c) = open.remove(&id) {
            c.kill.notify_one();
        }
        true
    }

    fn remove(&self, id: u64) {
        let mut g = self.next.lock().unwrap_or_else(|e| e.into_inner());
        g.1.remove(&id);
    }
}

/// Marks a connection busy while a request is in progress.
struct Busy(Arc<Conn>);

impl Busy {
    fn new(c: &Arc<Conn>) -> Self {
        c.busy.fetch_add(1, Ordering::SeqCst);
        Busy(Arc::clone(c))
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.busy.fetch_sub(1, Ordering::SeqCst);
    }
}

/// What every request needs.
struct Ctx {
    state: Arc<State>,
    /// The address the server listens on (its port is part of every valid `Host`).
    local: SocketAddr,
    /// `--host`.
    host: IpAddr,
    renders: Arc<Semaphore>,
    conns: Conns,
}

/// Binds `host:port` (backlog [`BACKLOG`]); call inside the runtime.
pub fn bind(host: IpAddr, port: u16) -> std::io::Result<TcpListener> {
    let addr = SocketAddr::new(host, port);
    let socket = match addr {
        SocketAddr::V4(_) => tokio::net::TcpSocket::new_v4()?,
        SocketAddr::V6(_) => tokio::net::TcpSocket::new_v6()?,
    };
    #[cfg(unix)]
    socket.set_reuseaddr(true)?;
    socket.bind(addr)?;
    socket.listen(BACKLOG)
}

/// The runtime the server runs on: one network thread, [`WORKERS`] threads for rendering.
pub fn runtime() -> std::io::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .max_blocking_threads(WORKERS)
        .thread_name("hdrtm-view")
        .build()
}

/// Serves until the process ends.
pub async fn serve(listener: TcpListener, state: Arc<State>, host: IpAddr) -> ! {
    let local = listener
        .local_addr()
        .unwrap_or_else(|_| SocketAddr::new(host, 0));
    let cap = connection_cap(soft_nofile());
    let ctx = Arc::new(Ctx {
        state,
        local,
        host,
        renders: Arc::new(Semaphore::new(WORKERS)),
        conns: Conns {
            cap: AtomicUsize::new(cap),
            next: Mutex::new((0, BTreeMap::new())),
        },
    });
    let mut last_report: Option<Instant> = None;
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                use std::io::ErrorKind::*;
                // Errors about one connection: go on with the next.
                if matches!(e.kind(), ConnectionAborted | ConnectionReset | Interrupted) {
                    continue;
                }
                // Out of this process's descriptors: hold fewer connections, free an idle
                // one and go on (wait first when none could be freed). Out of the system's
                // descriptors or memory: free an idle one, wait, go on.
                let report = last_report.is_none_or(|t| t.elapsed() > Duration::from_secs(10));
                if report {
                    last_report = Some(Instant::now());
                }
                if e.raw_os_error() == Some(EMFILE) {
                    let (cap, freed) = ctx.conns.out_of_descriptors();
                    if report {
                        super::note(&format!(
                            "accept: {e}; holding at most {cap} connections from now on"
                        ));
                    }
                    if freed {
                        tokio::task::yield_now().await;
                        continue;
                    }
                } else {
                    if report {
                        super::note(&format!("accept: {e} (retrying)"));
                    }
                    ctx.conns.evict_oldest_idle();
                }
                tokio::time::sleep(ACCEPT_BACKOFF).await;
                continue;
            }
        };
        let Some((id, conn, evicted)) = ctx.conns.admit() else {
            drop(stream);
            continue;
        };
        tokio::spawn(connection(stream, id, conn, Arc::clone(&ctx)));
        if evicted {
            // Let the evicted connection close (and free its descriptor) first.
            tokio::task::yield_now().await;
        }
    }
}

/// Removes a connection from the registry when its task ends.
struct Registered(u64, Arc<Ctx>);

impl Drop for Registered {
    fn drop(&mut self) {
        self.1.conns.remove(self.0);
    }
}

async fn connection(stream: TcpStream, id: u64, conn: Arc<Conn>, ctx: Arc<Ctx>) {
    let _registered = Registered(id, Arc::clone(&ctx));
    let _ = stream.set_nodelay(true);
    let service = {
        let (conn, ctx) = (Arc::clone(&conn), Arc::clone(&ctx));
        hyper::service::service_fn(move |req| {
            let busy = Busy::new(&conn);
            let ctx = Arc::clone(&ctx);
            async move {
                let r = handle(&ctx, req).await;
                drop(busy);
                Ok::<_, Infallible>(r)
            }
        })
    };
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(HEADER_TIMEOUT)
        .max_buf_size(MAX_HEAD)
        .max_header_size(MAX_HEAD);
    let mut serving = pin!(http.serve_connection(TokioIo::new(stream), service));
    let mut killed = pin!(conn.kill.notified());
    // Ends with the connection or when it is evicted (dropping it closes the socket).
    poll_fn(|cx| {
        if killed.as_mut().poll(cx).is_ready() {
            return Poll::Ready(());
        }
        serving.as_mut().poll(cx).map(|_| ())
    })
    .await;
}

/// Whether `value` (a `Host` header or a URI's authority) names this server: `localhost`, a
/// loopback address or `--host`, with the listening port (implied 80 when absent). When
/// `--host` is unspecified (0.0.0.0, ::), any IP address: DNS rebinding needs a name.
fn host_ok(value: &str, host: IpAddr, port: u16) -> bool {
    let (name, port_str) = if let Some(rest) = value.strip_prefix('[') {
        let Some((ip, after)) = rest.split_once(']') else {
            return false;
        };
        match after {
            "" => (ip, None),
            p => match p.strip_prefix(':') {
                Some(p) => (ip, Some(p)),
                None => return false,
            },
        }
    } else {
        match value.rsplit_once(':') {
            Some((n, p)) => (n, Some(p)),
            None => (value, None),
        }
    };
    let port_ok = match port_str {
        None => port == 80,
        Some(p) => p.parse::<u16>().is_ok_and(|p| p == port) && !p.starts_with('+'),
    };
    if !port_ok {
        return false;
    }
    if name.eq_ignore_ascii_case("localhost") {
        return true;
    }
    // IPv6 only in brackets, IPv4 never in them.
    let bracketed = value.starts_with('[');
    match name.parse::<IpAddr>() {
        Ok(ip) if ip.is_ipv6() == bracketed => {
            ip.is_loopback() || ip == host || host.is_unspecified()
        }
        _ => false,
    }
}

fn into_response(r: Reply, close: bool) -> Response<Full<Bytes>> {
    let mut res = Response::new(Full::new(Bytes::from(r.body)));
    *res.status_mut() = StatusCode::from_u16(r.status).unwrap_or(StatusCode::OK);
    let h = res.headers_mut();
    for (k, v) in r.headers {
        if let (Ok(k), Ok(v)) = (
            HeaderName::from_bytes(k.as_bytes()),
            HeaderValue::try_from(v),
        ) {
            h.append(k, v);
        }
    }
    if close {
        h.insert(CONNECTION, HeaderValue::from_static("close"));
    }
    res
}

/// One request: `Host`, token, body size, body (bounded in size and time), then the route
/// on a blocking thread.
async fn handle(ctx: &Ctx, req: Request<Incoming>) -> Response<Full<Bytes>> {
    // A refusal with the body unread closes the connection (no draining).
    let unread = !req.body().is_end_stream();
    let refuse = |r: Reply| into_response(r, unread);
    let hosts: Vec<&HeaderValue> = req.headers().get_all(HOST).iter().collect();
    let [host_value] = hosts[..] else {
        return refuse(api::text(
            400,
            "bad request: exactly one Host header is needed",
        ));
    };
    let port = ctx.local.port();
    let names_us = |v: &str| host_ok(v, ctx.host, port);
    let host_good = host_value.to_str().is_ok_and(names_us)
        && req.uri().authority().is_none_or(|a| names_us(a.as_str()));
    if !host_good {
        return refuse(api::text(
            403,
            "forbidden: bad Host header (open the URL the server printed)",
        ));
    }
    let cookies = req
        .headers()
        .get_all(COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok());
    let q = match api::authorise(&ctx.state, req.uri().query().unwrap_or(""), cookies) {
        Ok(q) => q,
        Err(r) => return refuse(r),
    };
    let method = req.method().clone();
    let path = req.uri().path().to_string();
    let body = if method == hyper::Method::POST {
        let too_big = || api::text(413, &format!("request body over {MAX_BODY} bytes"));
        if req.body().size_hint().lower() > MAX_BODY as u64 {
            return refuse(too_big());
        }
        let read = Limited::new(req.into_body(), MAX_BODY).collect();
        match tokio::time::timeout(BODY_TIMEOUT, read).await {
            Ok(Ok(b)) => Some(b.to_bytes()),
            Ok(Err(e)) if e.is::<http_body_util::LengthLimitError>() => {
                return into_response(too_big(), true)
            }
            Ok(Err(e)) => {
                return into_response(
                    api::text(400, &format!("cannot read the request body: {e}")),
                    true,
                )
            }
            Err(_) => {
                return into_response(
                    api::text(
                        408,
                        &format!(
                            "the request body did not arrive within {} s",
                            BODY_TIMEOUT.as_secs()
                        ),
                    ),
                    true,
                )
            }
        }
    } else {
        None
    };
    let Ok(permit) = Arc::clone(&ctx.renders).acquire_owned().await else {
        return into_response(api::text(503, "shutting down"), true);
    };
    let state = Arc::clone(&ctx.state);
    let work = tokio::task::spawn_blocking(move || {
        // Held until the work ends, even when the client has gone.
        let _permit = permit;
        api::respond(&state, &method, &path, &q, body.as_deref())
    });
    match work.await {
        Ok(r) => into_response(r, unread),
        Err(_) => into_response(api::text(500, "internal error"), true),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_naming_this_server() {
        let lo: IpAddr = "127.0.0.1".parse().unwrap();
        for ok in [
            "127.0.0.1:8080",
            "localhost:8080",
            "LocalHost:8080",
            "[::1]:8080",
        ] {
            assert!(host_ok(ok, lo, 8080), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "evil.example",
            "127.0.0.1",
            "127.0.0.1:8081",
            "127.0.0.1:+8080",
            "localhost.evil.example:8080",
            "192.168.1.2:8080",
            "::1:8080",
            "[127.0.0.1]:8080",
            "[::1]8080",
            "",
        ] {
            assert!(!host_ok(bad, lo, 8080), "{bad}");
        }
        // Port 80 may be left out.
        assert!(host_ok("localhost", lo, 80));
        // --host: that address; unspecified: any address, still no name.
        let lan: IpAddr = "192.168.1.2".parse().unwrap();
        assert!(host_ok("192.168.1.2:8080", lan, 8080));
        assert!(!host_ok("192.168.1.3:8080", lan, 8080));
        let any: IpAddr = "0.0.0.0".parse().unwrap();
        assert!(host_ok("192.168.1.3:8080", any, 8080));
        assert!(!host_ok("evil.example:8080", any, 8080));
    }

    #[test]
    fn connection_cap_stays_below_the_descriptor_limit() {
        assert_eq!(connection_cap(Some(256)), 112);
        assert_eq!(connection_cap(Some(1024)), 496);
        assert_eq!(connection_cap(Some(1 << 20)), 512);
        assert_eq!(connection_cap(Some(20)), 8);
        assert!(connection_cap(None) < 256);
    }

    fn conns(cap: usize) -> Conns {
        Conns {
            cap: AtomicUsize::new(cap),
            next: Mutex::new((0, BTreeMap::new())),
        }
    }

    #[test]
    fn eviction_takes_the_oldest_idle_connection() {
        let conns = conns(2);
        let (_, a, evicted) = conns.admit().unwrap();
        assert!(!evicted);
        let (_, b, _) = conns.admit().unwrap();
        let busy = Busy::new(&a);
        // At the cap, a busy: b goes (only the registry and this test held it).
        let (_, c, evicted) = conns.admit().unwrap();
        assert!(evicted);
        assert_eq!(Arc::strong_count(&b), 1);
        assert_eq!(Arc::strong_count(&a), 3);
        drop(busy);
        // a idle again, and older than c: a goes.
        let (_, d, _) = conns.admit().unwrap();
        assert_eq!(Arc::strong_count(&a), 1);
        let _busy = (Busy::new(&c), Busy::new(&d));
        // Every connection busy: the new one is refused.
        assert!(conns.admit().is_none());
    }

    #[test]
    fn running_out_of_descriptors_lowers_the_cap() {
        let conns = conns(10);
        let held: Vec<_> = (0..6).map(|_| conns.admit().unwrap().1).collect();
        // Six open: five from now on, and the oldest idle goes.
        assert_eq!(conns.out_of_descriptors(), (5, true));
        assert_eq!(Arc::strong_count(&held[0]), 1);
        // Never below MIN_CAP, never up again.
        assert_eq!(conns.out_of_descriptors(), (MIN_CAP, true));
        conns.cap.store(2, Ordering::SeqCst);
        assert_eq!(conns.out_of_descriptors().0, 2);
        // Nothing idle: nothing freed.
        let _busy: Vec<_> = held.iter().map(Busy::new).collect();
        assert!(!conns.out_of_descriptors().1);
    }
}
