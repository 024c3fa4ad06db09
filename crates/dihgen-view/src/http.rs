//! A small synchronous HTTP/1.1 server on std: GET and HEAD only, one request per connection,
//! and confinement of file requests to a root folder.
//!
//! Connection model: one acceptor thread gives each connection its own thread (at most
//! [`Limits::max_connections`] open at once; beyond that a 503 at once) that reads the request
//! head within a total deadline from accept (408 when it passes) and a size limit enforced while
//! reading (431 as soon as it is passed). At most [`Limits::workers`] of those threads run the
//! handler at once (a counting semaphore, released before the response is written under its own
//! write timeout), so clients that send slowly hold only their own thread, never a handler.

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use super::query::percent_decode;

/// Longest request head accepted (request line plus headers), bytes.
pub(crate) const MAX_HEAD: usize = 16 * 1024;

/// Time from accept by which the whole request head must have arrived.
pub(crate) const HEAD_DEADLINE: Duration = Duration::from_secs(10);

/// Most handler threads (`--workers`) a server runs.
pub const MAX_WORKERS: usize = 64;

/// Most connections open at once (each holds a thread while its head arrives).
pub(crate) const MAX_CONNECTIONS: usize = 256;

/// Time allowed for writing a response.
const WRITE_TIMEOUT: Duration = Duration::from_secs(30);

/// After a response, input still arriving is read and dropped for this long (at most
/// [`LINGER_BYTES`]) before the socket closes, so that closing with unread input does not reset
/// the connection before the client has read the answer.
const LINGER: Duration = Duration::from_secs(1);
const LINGER_BYTES: usize = 4 << 20;

/// What a server admits at once and how long it waits for a request head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Handlers running at once, 1..=[`MAX_WORKERS`].
    pub workers: usize,
    /// Connections open at once, at least 1; more are answered 503 and closed.
    pub max_connections: usize,
    /// Time from accept to the end of the request head; later heads are answered 408.
    pub head_deadline: Duration,
}

impl Limits {
    /// `workers` handlers with the default connection cap and head deadline.
    pub fn with_workers(workers: usize) -> Limits {
        Limits {
            workers,
            max_connections: MAX_CONNECTIONS,
            head_deadline: HEAD_DEADLINE,
        }
    }
}

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    pub method: String,
    /// Raw (still percent-encoded) path, starting with `/`.
    pub path: String,
    /// Raw query string after `?` (empty when none).
    pub query: String,
}

/// A response.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
    /// Whether the browser may cache the body (immutable content).
    pub cacheable: bool,
}

impl Response {
    /// 200 with a body.
    pub fn ok(content_type: &'static str, body: Vec<u8>) -> Response {
        Response {
            status: 200,
            content_type,
            body,
            cacheable: false,
        }
    }

    /// A plain-text error response.
    pub fn error(status: u16, message: &str) -> Response {
        Response {
            status,
            content_type: "text/plain; charset=utf-8",
            body: format!("{status} {}: {message}\n", reason(status)).into_bytes(),
            cacheable: false,
        }
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        _ => "Internal Server Error",
    }
}

/// Parses the request line of an HTTP request head.
pub(crate) fn parse_request_line(line: &str) -> Option<Request> {
    let mut parts = line.trim_end().split(' ');
    let (method, target, version) = (parts.next()?, parts.next()?, parts.next()?);
    if parts.next().is_some() || !version.starts_with("HTTP/1.") || !target.starts_with('/') {
        return None;
    }
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    Some(Request {
        method: method.to_string(),
        path: path.to_string(),
        query: query.to_string(),
    })
}

/// Reads the request head from `stream` into a buffer of at most [`MAX_HEAD`] bytes, until its
/// blank line; `Err(status)`: 400 for a malformed head or a connection closed before its end,
/// 408 when `deadline` passes first, 431 as soon as [`MAX_HEAD`] bytes hold no end of head.
pub(crate) fn read_request(stream: &TcpStream, deadline: Instant) -> Result<Request, u16> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    let (mut scanned, mut line_start) = (0, 0);
    let mut request_line = None;
    loop {
        while let Some(i) = buf[scanned..].iter().position(|&b| b == b'\n') {
            let end = scanned + i;
            let line = &buf[line_start..end];
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            match request_line {
                None => request_line = Some(line.to_vec()),
                Some(ref first) if line.is_empty() => {
                    let first = std::str::from_utf8(first).map_err(|_| 400u16)?;
                    return parse_request_line(first).ok_or(400);
                }
                Some(_) => {}
            }
            (scanned, line_start) = (end + 1, end + 1);
        }
        scanned = buf.len();
        if buf.len() >= MAX_HEAD {
            return Err(431);
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(408);
        }
        stream.set_read_timeout(Some(left)).map_err(|_| 400u16)?;
        let want = (MAX_HEAD - buf.len()).min(chunk.len());
        match (&*stream).read(&mut chunk[..want]) {
            Ok(0) => return Err(400),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                return Err(408)
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return Err(400),
        }
    }
}

fn write_response(mut stream: &TcpStream, resp: &Response, head_only: bool) {
    let cache = if resp.cacheable {
        "public, max-age=3600"
    } else {
        "no-store"
    };
    let head = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: {cache}\r\n\
         X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        resp.status,
        reason(resp.status),
        resp.content_type,
        resp.body.len()
    );
    let _ = stream.write_all(head.as_bytes());
    if !head_only {
        let _ = stream.write_all(&resp.body);
    }
    let _ = stream.flush();
}

/// Ends a connection after its response: no more output, then unread input dropped for at most
/// [`LINGER`] and [`LINGER_BYTES`] (see there).
fn linger(mut stream: &TcpStream) {
    let _ = stream.shutdown(Shutdown::Write);
    let until = Instant::now() + LINGER;
    let mut sink = [0u8; 8192];
    let mut dropped = 0;
    while dropped < LINGER_BYTES {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() || stream.set_read_timeout(Some(left)).is_err() {
            return;
        }
        match stream.read(&mut sink) {
            Ok(0) | Err(_) => return,
            Ok(n) => dropped += n,
        }
    }
}

/// A counting semaphore of handler slots.
struct Slots {
    free: Mutex<usize>,
    freed: Condvar,
}

/// A taken handler slot, given back on drop.
struct Slot<'a>(&'a Slots);

impl Slots {
    fn take(&self) -> Slot<'_> {
        let mut free = self.free.lock().unwrap_or_else(PoisonError::into_inner);
        while *free == 0 {
            free = self
                .freed
                .wait(free)
                .unwrap_or_else(PoisonError::into_inner);
        }
        *free -= 1;
        Slot(self)
    }
}

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        *self.0.free.lock().unwrap_or_else(PoisonError::into_inner) += 1;
        self.0.freed.notify_one();
    }
}

/// The request handler a server calls, from several threads at once.
pub type Handler = Arc<dyn Fn(&Request) -> Response + Send + Sync>;

/// What the connection threads share.
struct Shared {
    handler: Handler,
    slots: Slots,
    /// Connections open now.
    open: AtomicUsize,
    head_deadline: Duration,
}

/// One open connection, counted in [`Shared::open`] until dropped.
struct Open(Arc<Shared>);

impl Drop for Open {
    fn drop(&mut self) {
        self.0.open.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Handles one connection accepted at `accepted`: read the head, dispatch in a handler slot (a
/// panicking handler gives 500), answer, close.
fn handle_connection(stream: TcpStream, accepted: Instant, shared: &Shared) {
    let _ = stream.set_write_timeout(Some(WRITE_TIMEOUT));
    let (resp, head_only) = match read_request(&stream, accepted + shared.head_deadline) {
        Ok(req) => {
            let head_only = req.method == "HEAD";
            let resp = if req.method != "GET" && !head_only {
                Response::error(405, "only GET and HEAD are served")
            } else {
                let _slot = shared.slots.take();
                catch_unwind(AssertUnwindSafe(|| (shared.handler)(&req)))
                    .unwrap_or_else(|_| Response::error(500, "the handler failed"))
            };
            (resp, head_only)
        }
        Err(408) => (
            Response::error(
                408,
                &format!(
                    "the request head did not arrive within {:.1} s",
                    shared.head_deadline.as_secs_f64()
                ),
            ),
            false,
        ),
        Err(431) => (
            Response::error(
                431,
                &format!("the request head is longer than {MAX_HEAD} bytes"),
            ),
            false,
        ),
        Err(status) => (Response::error(status, "malformed request"), false),
    };
    write_response(&stream, &resp, head_only);
    linger(&stream);
}

/// Answers 503 on a connection over the cap, from the acceptor (a short write to a fresh
/// socket, bounded by a timeout all the same).
fn refuse(stream: TcpStream, max_connections: usize) {
    let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
    let resp = Response::error(
        503,
        &format!("{max_connections} connections are open; try again"),
    );
    write_response(&stream, &resp, false);
    let _ = stream.shutdown(Shutdown::Both);
}

/// Serves `listener` with `limits`, calling `handler`; returns only on an invalid limit or an
/// error starting a thread (it serves until the process ends).
pub fn serve(listener: TcpListener, limits: Limits, handler: Handler) -> std::io::Result<()> {
    serve_until(listener, limits, handler, &AtomicBool::new(false))
}

/// As [`serve`], returning once `stop` is set and the next connection (which is dropped) has
/// been accepted; connections already open are still answered by their threads.
pub(crate) fn serve_until(
    listener: TcpListener,
    limits: Limits,
    handler: Handler,
    stop: &AtomicBool,
) -> std::io::Result<()> {
    let invalid = |what: String| std::io::Error::new(ErrorKind::InvalidInput, what);
    if !(1..=MAX_WORKERS).contains(&limits.workers) {
        return Err(invalid(format!(
            "{} HTTP workers (expected 1..={MAX_WORKERS})",
            limits.workers
        )));
    }
    if limits.max_connections == 0 {
        return Err(invalid("a connection cap of 0".into()));
    }
    let shared = Arc::new(Shared {
        handler,
        slots: Slots {
            free: Mutex::new(limits.workers),
            freed: Condvar::new(),
        },
        open: AtomicUsize::new(0),
        head_deadline: limits.head_deadline,
    });
    let mut serial = 0u64;
    while !stop.load(Ordering::SeqCst) {
        let stream = match listener.accept() {
            Ok((stream, _)) => stream,
            // Out of file descriptors or an aborted connection: wait a little, go on.
            Err(_) => {
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
        };
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let accepted = Instant::now();
        if shared.open.fetch_add(1, Ordering::SeqCst) >= limits.max_connections {
            shared.open.fetch_sub(1, Ordering::SeqCst);
            refuse(stream, limits.max_connections);
            continue;
        }
        let open = Open(shared.clone());
        serial += 1;
        let spawned = std::thread::Builder::new()
            .name(format!("view-http-{serial}"))
            .spawn(move || handle_connection(stream, accepted, &open.0));
        if spawned.is_err() {
            // The connection (and its count) went with the closure; let threads end first.
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    Ok(())
}

/// Resolves the percent-encoded relative path `raw` inside `root`: the file it names if that is
/// a regular file within `root` after resolving symlinks; `None` for `..`, `.`, empty or
/// absolute components, backslashes, NUL bytes, bad escapes, and anything leaving `root`.
pub(crate) fn resolve_within(root: &Path, raw: &str) -> Option<PathBuf> {
    let rel = percent_decode(raw, false).ok()?;
    if rel.is_empty() || rel.contains('\0') || rel.contains('\\') || rel.starts_with('/') {
        return None;
    }
    if rel
        .split('/')
        .any(|c| c.is_empty() || c == "." || c == "..")
    {
        return None;
    }
    let rel_path = Path::new(&rel);
    if !rel_path
        .components()
        .all(|c| matches!(c, Component::Normal(_)))
    {
        return None;
    }
    let root = root.canonicalize().ok()?;
    let full = root.join(rel_path).canonicalize().ok()?;
    (full.starts_with(&root) && full.is_file()).then_some(full)
}

/// Content type by file extension (unknown: octet stream).
pub(crate) fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).unwrap_or("") {
        "json" => "application/json",
        "csv" => "text/csv; charset=utf-8",
        "md" | "txt" => "text/plain; charset=utf-8",
        "png" => "image/png",
        "html" => "text/html; charset=utf-8",
        _ => "application/octet-stream",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A connected client socket and the server's side of it.
    fn pair() -> (TcpStream, TcpStream) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let client = TcpStream::connect(listener.local_addr().unwrap()).unwrap();
        (client, listener.accept().unwrap().0)
    }

    /// What [`read_request`] makes of `bytes` sent at once (the client stays connected), and
    /// how long it took.
    fn head_of(bytes: &[u8], deadline: Duration) -> (Result<Request, u16>, Duration) {
        let (mut client, server) = pair();
        let bytes = bytes.to_vec();
        let writer = std::thread::spawn(move || {
            let _ = client.write_all(&bytes);
            client
        });
        let t = Instant::now();
        let got = read_request(&server, t + deadline);
        let took = t.elapsed();
        drop(server);
        drop(writer.join());
        (got, took)
    }

    #[test]
    fn head_reader_parses_a_head_and_refuses_malformed_ones() {
        let long = Duration::from_secs(10);
        let (r, _) = head_of(b"GET /a?b=1 HTTP/1.1\r\nHost: x\r\n\r\nbody", long);
        let r = r.unwrap();
        assert_eq!((r.path.as_str(), r.query.as_str()), ("/a", "b=1"));
        assert_eq!(
            head_of(b"HEAD / HTTP/1.0\n\n", long).0.unwrap().method,
            "HEAD"
        );
        assert_eq!(head_of(b"NONSENSE\r\n\r\n", long).0, Err(400));
        assert_eq!(head_of(b"GET /\xff HTTP/1.1\r\n\r\n", long).0, Err(400));
        // The connection closes before the blank line.
        let (mut client, server) = pair();
        client.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n").unwrap();
        client.shutdown(Shutdown::Write).unwrap();
        assert_eq!(read_request(&server, Instant::now() + long), Err(400));
    }

    #[test]
    fn head_reader_enforces_the_size_limit_while_reading() {
        let long = Duration::from_secs(10);
        let line = b"GET / HTTP/1.1\r\n";
        let end = b"\r\n";
        // A head of exactly MAX_HEAD bytes is read; one more byte is refused.
        for (extra, want) in [(0, None), (1, Some(431))] {
            let mut head = line.to_vec();
            let pad = MAX_HEAD + extra - line.len() - end.len() - 5;
            head.extend(b"X: ");
            head.extend(std::iter::repeat_n(b'a', pad));
            head.extend(b"\r\n\r\n");
            assert_eq!(head.len(), MAX_HEAD + extra);
            assert_eq!(head_of(&head, long).0.err(), want, "{} bytes", head.len());
        }
        // A request line or a header without end is refused once MAX_HEAD bytes have come, with
        // the client still connected and sending nothing more (no waiting for a line end).
        let mut header = line.to_vec();
        header.extend(std::iter::repeat_n(b'a', MAX_HEAD));
        for bytes in [vec![b'G'; MAX_HEAD], header, vec![b'a'; 1 << 20]] {
            let (got, took) = head_of(&bytes, long);
            assert_eq!(got, Err(431));
            assert!(took < Duration::from_secs(2), "431 after {took:?}");
        }
    }

    #[test]
    fn head_reader_gives_408_when_the_deadline_passes() {
        let (mut client, server) = pair();
        // One byte every 50 ms: each read is quick, the whole head never comes.
        let trickle = std::thread::spawn(move || {
            for &b in b"GET / HTTP/1.1\r\nX: ".iter().chain([b'a'; 200].iter()) {
                if client.write_all(&[b]).is_err() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
        });
        let t = Instant::now();
        assert_eq!(
            read_request(&server, t + Duration::from_millis(400)),
            Err(408)
        );
        let took = t.elapsed();
        assert!(
            took >= Duration::from_millis(400) && took < Duration::from_secs(3),
            "{took:?}"
        );
        drop(server);
        trickle.join().unwrap();
    }

    /// A server on 127.0.0.1 with `limits` and a handler that echoes the path (`/panic`
    /// panics), stopped on drop.
    struct TestServer {
        addr: std::net::SocketAddr,
        stop: Arc<AtomicBool>,
        thread: Option<std::thread::JoinHandle<std::io::Result<()>>>,
    }

    impl TestServer {
        fn start(limits: Limits) -> TestServer {
            let listener = TcpListener::bind("127.0.0.1:0").unwrap();
            let addr = listener.local_addr().unwrap();
            let stop = Arc::new(AtomicBool::new(false));
            let flag = stop.clone();
            let handler: Handler = Arc::new(|req: &Request| {
                assert!(req.path != "/panic", "asked to panic");
                Response::ok("text/plain", req.path.clone().into_bytes())
            });
            let thread = std::thread::spawn(move || serve_until(listener, limits, handler, &flag));
            TestServer {
                addr,
                stop,
                thread: Some(thread),
            }
        }

        /// Sends `head` and reads the whole answer.
        fn send(&self, head: &[u8]) -> String {
            let mut s = TcpStream::connect(self.addr).unwrap();
            s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
            s.write_all(head).unwrap();
            let mut reply = String::new();
            s.read_to_string(&mut reply).unwrap();
            reply
        }

        /// A connection that has sent part of a request head.
        fn slow(&self) -> TcpStream {
            let mut s = TcpStream::connect(self.addr).unwrap();
            s.write_all(b"GET /slow HTTP/1.1\r\nX-Slow: ").unwrap();
            s
        }
    }

    impl Drop for TestServer {
        fn drop(&mut self) {
            self.stop.store(true, Ordering::SeqCst);
            drop(TcpStream::connect(self.addr));
            let result = self.thread.take().unwrap().join().unwrap();
            if !std::thread::panicking() {
                result.unwrap();
            }
        }
    }

    #[test]
    fn slow_clients_do_not_hold_the_workers() {
        let server = TestServer::start(Limits::with_workers(2));
        let slow: Vec<TcpStream> = (0..16).map(|_| server.slow()).collect();
        std::thread::sleep(Duration::from_millis(100));
        for i in 0..10 {
            let t = Instant::now();
            let reply = server.send(format!("GET /n{i} HTTP/1.1\r\n\r\n").as_bytes());
            assert!(reply.starts_with("HTTP/1.1 200 ") && reply.ends_with(&format!("/n{i}")));
            assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
        }
        drop(slow);
    }

    #[test]
    fn connections_over_the_cap_get_503_and_late_heads_408() {
        let server = TestServer::start(Limits {
            workers: 1,
            max_connections: 3,
            head_deadline: Duration::from_millis(500),
        });
        let mut slow: Vec<TcpStream> = (0..3).map(|_| server.slow()).collect();
        std::thread::sleep(Duration::from_millis(100));
        let reply = server.send(b"GET /x HTTP/1.1\r\n\r\n");
        assert!(reply.starts_with("HTTP/1.1 503 "), "{reply}");
        assert!(reply.contains("3 connections"), "{reply}");
        for s in &mut slow {
            s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
            let mut reply = String::new();
            s.read_to_string(&mut reply).unwrap();
            assert!(reply.starts_with("HTTP/1.1 408 "), "{reply}");
            assert!(reply.contains("within 0.5 s"), "{reply}");
        }
        drop(slow);
        std::thread::sleep(Duration::from_millis(100));
        assert!(server
            .send(b"GET /x HTTP/1.1\r\n\r\n")
            .starts_with("HTTP/1.1 200 "));
        assert!(server
            .send(b"GET /panic HTTP/1.1\r\n\r\n")
            .starts_with("HTTP/1.1 500 "));
        let reply = server.send(b"POST /x HTTP/1.1\r\nContent-Length: 0\r\n\r\n");
        assert!(reply.starts_with("HTTP/1.1 405 "), "{reply}");
        let reply = server.send(b"HEAD /abc HTTP/1.1\r\n\r\n");
        assert!(
            reply.starts_with("HTTP/1.1 200 ") && reply.ends_with("\r\n\r\n"),
            "{reply}"
        );
        let reply = server.send(&vec![b'a'; MAX_HEAD + 1]);
        assert!(reply.starts_with("HTTP/1.1 431 "), "{reply}");
    }

    #[test]
    fn worker_count_is_bounded() {
        for workers in [0, MAX_WORKERS + 1, 100_000] {
            let listener = TcpListener::bind("127.0.0.1:0").unwrap();
            let handler: Handler = Arc::new(|_: &Request| Response::ok("text/plain", Vec::new()));
            let err = serve(listener, Limits::with_workers(workers), handler).unwrap_err();
            assert_eq!(err.kind(), ErrorKind::InvalidInput);
            assert!(
                err.to_string().contains(&format!("{workers} HTTP workers")),
                "{err}"
            );
        }
    }

    #[test]
    fn request_line_parsing() {
        let r = parse_request_line("GET /api/samples?page=2 HTTP/1.1\r\n").unwrap();
        assert_eq!(
            (r.method.as_str(), r.path.as_str()),
            ("GET", "/api/samples")
        );
        assert_eq!(r.query, "page=2");
        assert!(parse_request_line("GET http://x/ HTTP/1.1").is_none());
        assert!(parse_request_line("GET / HTTP/1.1 extra").is_none());
        assert!(parse_request_line("garbage").is_none());
    }

    #[test]
    fn traversal_attempts_are_refused() {
        let base = tempfile::tempdir().unwrap();
        let root = base.path().join("root");
        std::fs::create_dir_all(root.join("sub")).unwrap();
        std::fs::write(root.join("sub/a.json"), "{}").unwrap();
        std::fs::write(base.path().join("secret.txt"), "x").unwrap();
        assert!(resolve_within(&root, "sub/a.json").is_some());
        assert!(resolve_within(&root, "sub%2Fa.json").is_some());
        for bad in [
            "../secret.txt",
            "sub/../../secret.txt",
            "%2e%2e/secret.txt",
            "%2E%2E%2Fsecret.txt",
            "sub/%2e%2e/%2e%2e/secret.txt",
            "..%5csecret.txt",
            "/etc/passwd",
            "%2fetc%2fpasswd",
            "sub//a.json",
            "./sub/a.json",
            "sub/a.json%00",
            "%zz",
            "sub",
            "",
            "missing.json",
        ] {
            assert_eq!(resolve_within(&root, bad), None, "{bad}");
        }
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(base.path().join("secret.txt"), root.join("link.txt"))
                .unwrap();
            std::os::unix::fs::symlink(base.path(), root.join("up")).unwrap();
            assert_eq!(resolve_within(&root, "link.txt"), None);
            assert_eq!(resolve_within(&root, "up/secret.txt"), None);
            std::os::unix::fs::symlink(root.join("sub/a.json"), root.join("inside.json")).unwrap();
            assert!(resolve_within(&root, "inside.json").is_some());
        }
    }
}
