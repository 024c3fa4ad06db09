//! A small synchronous HTTP/1.1 server on std: a fixed pool of worker threads accepting on one
//! listener, GET and HEAD only, one request per connection, and confinement of file requests to
//! a root folder.

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use super::query::percent_decode;

/// Longest request head accepted (request line plus headers), bytes.
const MAX_HEAD: usize = 16 * 1024;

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
        431 => "Request Header Fields Too Large",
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

/// Reads the request head from `stream`; `Err(status)` for a malformed or oversized one.
fn read_request(stream: &TcpStream) -> Result<Request, u16> {
    let mut reader = BufReader::new(stream);
    let mut first = String::new();
    let mut total = 0;
    loop {
        let mut line = String::new();
        let n = reader.read_line(&mut line).map_err(|_| 400u16)?;
        total += n;
        if total > MAX_HEAD {
            return Err(431);
        }
        if n == 0 {
            return Err(400);
        }
        if first.is_empty() {
            first = line;
            continue;
        }
        if line == "\r\n" || line == "\n" {
            break;
        }
    }
    parse_request_line(&first).ok_or(400)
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

/// Handles one connection: parse, dispatch (a panicking handler gives 500), answer, close.
fn handle_connection(stream: TcpStream, handler: &(dyn Fn(&Request) -> Response + Sync)) {
    let _ = stream.set_read_timeout(Some(Duration::from_secs(10)));
    let _ = stream.set_write_timeout(Some(Duration::from_secs(30)));
    let req = match read_request(&stream) {
        Ok(r) => r,
        Err(status) => {
            write_response(
                &stream,
                &Response::error(status, "malformed request"),
                false,
            );
            return;
        }
    };
    let head_only = req.method == "HEAD";
    let resp = if req.method != "GET" && !head_only {
        Response::error(405, "only GET and HEAD are served")
    } else {
        catch_unwind(AssertUnwindSafe(|| handler(&req)))
            .unwrap_or_else(|_| Response::error(500, "the handler failed"))
    };
    write_response(&stream, &resp, head_only);
}

/// Serves `listener` with `workers` threads calling `handler`; returns only if every worker
/// stops (which they do not in normal operation).
pub fn serve(
    listener: TcpListener,
    workers: usize,
    handler: Arc<dyn Fn(&Request) -> Response + Send + Sync>,
) -> std::io::Result<()> {
    let mut threads = Vec::new();
    for i in 0..workers.max(1) {
        let listener = listener.try_clone()?;
        let handler = handler.clone();
        threads.push(
            std::thread::Builder::new()
                .name(format!("view-http-{i}"))
                .spawn(move || loop {
                    match listener.accept() {
                        Ok((stream, _)) => handle_connection(stream, handler.as_ref()),
                        Err(_) => std::thread::sleep(Duration::from_millis(10)),
                    }
                })?,
        );
    }
    for t in threads {
        let _ = t.join();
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
