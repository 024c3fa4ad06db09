//! `dihgen view`: the HTTP API and its confinement on a rendered dataset, and the front-end in
//! headless chromium over WebDriver.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use dihgen_eval::predictions::{PredictedKeypoint, PredictedPerson, Predictions};
use dihgen_types::sample::SampleMeta;

/// A running `dihgen view`, killed on drop.
struct Server {
    child: Child,
    port: u16,
    stderr: PathBuf,
}

impl Server {
    fn start(data: &Path, results: Option<&Path>, log_dir: &Path) -> Server {
        let stderr = log_dir.join(format!("view-{}.err", std::process::id()));
        let mut cmd = crate::dihgen();
        cmd.arg("view").arg(data).args(["--port", "0"]);
        if let Some(r) = results {
            cmd.arg("--results").arg(r);
        }
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .expect("start dihgen view");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let port = line
            .trim()
            .strip_prefix("dihgen view: serving on http://127.0.0.1:")
            .and_then(|s| s.strip_suffix('/'))
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                panic!(
                    "unexpected first line {line:?}; stderr: {}",
                    std::fs::read_to_string(&stderr).unwrap_or_default()
                )
            });
        Server {
            child,
            port,
            stderr,
        }
    }

    fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }

    /// Sends a raw request target (not normalised in any way) and returns status and body.
    fn get(&self, target: &str) -> (u16, Vec<u8>) {
        self.get_within(target, Duration::from_secs(60))
    }

    /// As [`get`](Self::get), failing when no answer comes within `timeout`.
    fn get_within(&self, target: &str, timeout: Duration) -> (u16, Vec<u8>) {
        let mut s = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        s.set_read_timeout(Some(timeout)).unwrap();
        write!(
            s,
            "GET {target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
        )
        .unwrap();
        let mut raw = Vec::new();
        s.read_to_end(&mut raw)
            .unwrap_or_else(|e| panic!("{target}: no answer within {timeout:?}: {e}"));
        let split = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
        let head = String::from_utf8_lossy(&raw[..split]).to_string();
        let status = head.split(' ').nth(1).unwrap().parse().unwrap();
        (status, raw[split + 4..].to_vec())
    }

    /// GETs `target`, asserting the answer's status (with its body in the message); returns
    /// the body.
    fn expect(&self, target: &str, status: u16) -> Vec<u8> {
        let (got, body) = self.get(target);
        assert_eq!(got, status, "{target}: {}", String::from_utf8_lossy(&body));
        body
    }

    fn json(&self, target: &str) -> Value {
        serde_json::from_slice(&self.expect(target, 200)).unwrap()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn metas(data: &Path) -> Vec<SampleMeta> {
    dihgen_format::manifest::Dataset::open(data)
        .unwrap()
        .samples()
        .map(|r| r.unwrap().meta)
        .collect()
}

/// Predictions from the labels: none for sample 0 (all missed), the truth plus one spurious
/// person for sample 1, the truth shifted by one pixel elsewhere; then `dihgen eval` on them.
fn make_results(data: &Path, metas: &[SampleMeta]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut preds = Predictions::default();
    for (i, m) in metas.iter().enumerate() {
        let mut people: Vec<PredictedPerson> = m
            .people
            .iter()
            .map(|p| {
                let mut keypoints = [None; 17];
                for (slot, k) in keypoints.iter_mut().zip(&p.keypoints) {
                    if k.visibility > 0 {
                        *slot = Some(PredictedKeypoint::new(k.pixel[0] + 1.0, k.pixel[1], 0.9));
                    }
                }
                PredictedPerson {
                    keypoints,
                    score: 10.0,
                }
            })
            .collect();
        if i == 0 {
            people.clear();
        }
        if i == 1 {
            let mut keypoints = [None; 17];
            keypoints[0] = Some(PredictedKeypoint::new(3.0, 3.0, 0.5));
            people.push(PredictedPerson {
                keypoints,
                score: 1.0,
            });
        }
        preds.images.insert(m.key.clone(), people);
    }
    let pred_path = dir.path().join("predictions.json");
    preds.write(&pred_path).unwrap();
    crate::run_ok(
        crate::dihgen()
            .args(["eval", "--data"])
            .arg(data)
            .arg("--predictions")
            .arg(&pred_path)
            .arg("--out")
            .arg(dir.path()),
    );
    dir
}

fn in_image_gt(m: &SampleMeta) -> u64 {
    m.people
        .iter()
        .flat_map(|p| &p.keypoints)
        .filter(|k| k.visibility > 0)
        .count() as u64
}

#[test]
fn server_answers_the_api_and_confines_files() {
    let data = crate::render_dataset(6, 71);
    let metas = metas(data.path());
    let results = make_results(data.path(), &metas);
    let tmp = tempfile::tempdir().unwrap();
    let secret = data
        .path()
        .parent()
        .unwrap()
        .join(format!("view-secret-{}.txt", std::process::id()));
    std::fs::write(&secret, "secret").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(&secret, data.path().join("escape.txt")).unwrap();
    let server = Server::start(data.path(), Some(results.path()), tmp.path());

    let info = server.json("/api/info");
    assert_eq!(info["samples"], 6);
    assert_eq!(info["results"]["predictions"], true);
    assert_eq!(info["results"]["report"], true);
    let page = server.json("/api/samples?offset=2&limit=3");
    assert_eq!(page["total"], 6);
    let keys: Vec<&str> = page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["key"].as_str().unwrap())
        .collect();
    assert_eq!(keys, [&metas[2].key, &metas[3].key, &metas[4].key]);

    // Per-image errors use the protocol's matching: sample 0 misses everything, sample 1 has
    // one spurious keypoint, the others (shifted by one pixel) are exact matches.
    let s0 = server.json("/api/sample/0");
    assert_eq!(s0["summary"]["error"]["missed"], in_image_gt(&metas[0]));
    assert_eq!(s0["summary"]["error"]["spurious"], 0);
    let s1 = server.json("/api/sample/1");
    assert_eq!(s1["summary"]["error"]["missed"], 0);
    assert_eq!(s1["summary"]["error"]["spurious"], 1);
    assert_eq!(s1["meta"]["key"], metas[1].key.as_str());
    assert_eq!(
        s1["predictions"].as_array().unwrap().len(),
        metas[1].people.len() + 1
    );
    let by_error = server.json("/api/samples?sort=error&limit=2");
    assert_eq!(by_error["items"][0]["id"], 0);
    assert_eq!(by_error["items"][1]["id"], 1);
    let report = server.json("/api/report");
    assert_eq!(report["images"], 6);
    assert!(!report["pr_curve"].as_array().unwrap().is_empty());

    let png = server.expect("/img/2.png?size=full&layers=depth,parts,pred&scale=2", 200);
    let img = image::load_from_memory(&png).unwrap();
    assert_eq!(
        (img.width(), img.height()),
        (
            2 * metas[2].intrinsics.width,
            2 * metas[2].intrinsics.height
        )
    );
    let thumb = server.expect("/img/2.png", 200);
    assert_eq!(image::load_from_memory(&thumb).unwrap().width(), 192);
    server.expect("/files/data/manifest.json", 200);
    server.expect("/files/results/report.md", 200);

    let not_found = [
        "/files/data/../manifest.json",
        "/files/data/..%2fmanifest.json",
        "/files/data/%2e%2e/%2e%2e/etc/passwd",
        "/files/data/%2E%2E%2F%2E%2E%2Fetc%2Fpasswd",
        "/files/data/%252e%252e/manifest.json",
        "/files/data//etc/passwd",
        "/files/data/%2fetc%2fpasswd",
        "/files/data/..%5c..%5cetc%5cpasswd",
        "/files/data/escape.txt",
        "/files/results/../../etc/passwd",
        "/files/results/%2e%2e%2fpredictions.json",
        "/files/data/",
        "/files/other/manifest.json",
        "/etc/passwd",
        "/api/sample/6",
        "/img/99999.png",
    ];
    for target in not_found {
        let body = server.expect(target, 404);
        assert!(!String::from_utf8_lossy(&body).contains("secret"));
    }
    let bad = [
        "/api/samples?limit=abc",
        "/api/samples?limit=0",
        "/api/samples?offset=-1",
        "/api/samples?sort=sideways",
        "/api/samples?fold=%zz",
        "/api/samples?visible_min=NaN",
        "/api/samples?people_min=3&people_max=1",
        "/api/samples?character=nobody",
        "/api/samples?limit=1&limit=2",
        "/api/samples?bogus=1",
        "/api/stats?height_min=tall",
        "/api/sample/abc",
        "/api/sample/-1",
        "/img/1.png?layers=depth,x-ray",
        "/img/1.png?size=huge",
        "/img/1.png?scale=9",
        "/api/info?x=1",
    ];
    for target in bad {
        server.expect(target, 400);
    }
    // A malformed request line and a non-GET method: answered, and the server keeps serving.
    let mut s = TcpStream::connect(("127.0.0.1", server.port)).unwrap();
    s.write_all(b"NONSENSE\r\n\r\n").unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    assert!(reply.starts_with("HTTP/1.1 400"), "{reply}");
    let mut s = TcpStream::connect(("127.0.0.1", server.port)).unwrap();
    s.write_all(b"POST /api/info HTTP/1.1\r\nContent-Length: 0\r\n\r\n")
        .unwrap();
    let mut reply = String::new();
    s.read_to_string(&mut reply).unwrap();
    assert!(reply.starts_with("HTTP/1.1 405"), "{reply}");
    assert_eq!(server.json("/api/info")["samples"], 6);
    drop(server);
    std::fs::remove_file(&secret).unwrap();

    // The second start reuses the cached index.
    let again = Server::start(data.path(), None, tmp.path());
    assert_eq!(again.json("/api/info")["results"]["predictions"], false);
    let log = std::fs::read_to_string(&again.stderr).unwrap();
    assert!(log.contains("loaded the index of 6 samples"), "{log}");
}

/// Connections that each sent part of a request head and add one byte every 4 s (never ending
/// it) until dropped.
struct SlowClients {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl SlowClients {
    fn connect(port: u16, n: usize) -> SlowClients {
        let mut conns: Vec<TcpStream> = (0..n)
            .map(|_| {
                let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
                s.write_all(b"GET /api/info HTTP/1.1\r\nX-Slow: ").unwrap();
                s
            })
            .collect();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            while !flag.load(Ordering::SeqCst) {
                for s in &mut conns {
                    let _ = s.write_all(b"a");
                }
                let t = Instant::now();
                while t.elapsed() < Duration::from_secs(4) && !flag.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        });
        SlowClients {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for SlowClients {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.thread.take().unwrap().join();
    }
}

#[test]
fn slow_and_oversized_requests_do_not_stall_the_viewer() {
    let data = crate::render_dataset(2, 77);
    let tmp = tempfile::tempdir().unwrap();
    let server = Server::start(data.path(), None, tmp.path());
    let slow = SlowClients::connect(server.port, 16);
    std::thread::sleep(Duration::from_millis(200));
    // With 16 connections slower than the 4 workers, normal requests are still answered
    // (generous bound: a loaded machine must not make this flaky).
    for i in 0..20 {
        let target = ["/api/info", "/api/samples?offset=0&limit=48"][i % 2];
        let t = Instant::now();
        let (status, body) = server.get_within(target, Duration::from_secs(10));
        assert_eq!(status, 200, "{target}: {}", String::from_utf8_lossy(&body));
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "{target}: {:?}",
            t.elapsed()
        );
    }
    // A 1 MiB request line without a newline is refused as soon as it passes the head limit,
    // not read whole nor waited on.
    let mut s = TcpStream::connect(("127.0.0.1", server.port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut writer = s.try_clone().unwrap();
    let t = Instant::now();
    let feed = std::thread::spawn(move || {
        let _ = writer.write_all(b"GET /");
        let _ = writer.write_all(&vec![b'a'; 1 << 20]);
    });
    let mut reply = Vec::new();
    let _ = s.read_to_end(&mut reply);
    let took = t.elapsed();
    let reply = String::from_utf8_lossy(&reply);
    assert!(reply.starts_with("HTTP/1.1 431 "), "{reply}");
    assert!(took < Duration::from_secs(3), "431 after {took:?}");
    feed.join().unwrap();
    drop(slow);
    assert_eq!(server.json("/api/info")["samples"], 2);
}

#[test]
fn too_many_workers_are_refused_before_serving() {
    let data = tempfile::tempdir().unwrap();
    for workers in ["0", "65", "100000"] {
        let out = crate::dihgen()
            .arg("view")
            .arg(data.path())
            .args(["--port", "0", "--workers", workers])
            .output()
            .unwrap();
        let (stdout, stderr) = (
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr),
        );
        assert!(!out.status.success(), "{stdout}");
        assert!(!stdout.contains("serving on"), "{stdout}");
        dihgen_testkit::assert_mentions(
            &stderr,
            &[&format!("--workers {workers} is out of range"), "1..=64"],
        );
    }
}

/// Overwrites the start of the depth PNG of sample `key` in the dataset's shards (in place:
/// the shard keeps its size and tar structure, the PNG no longer decodes).
fn corrupt_depth_png(data: &Path, key: &str) {
    let name = format!("{key}.depth.png");
    for entry in std::fs::read_dir(data).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "tar") {
            continue;
        }
        let mut bytes = std::fs::read(&path).unwrap();
        // A tar header block starts with the member name; its data follows in the next block.
        let Some(header) = (0..bytes.len())
            .step_by(512)
            .find(|&at| bytes[at..].starts_with(name.as_bytes()) && bytes[at + name.len()] == 0)
        else {
            continue;
        };
        let png = header + 512;
        assert_eq!(&bytes[png..png + 4], b"\x89PNG");
        bytes[png + 8..png + 33].fill(0xab);
        std::fs::write(&path, bytes).unwrap();
        return;
    }
    panic!("no member {name} in {}", data.display());
}

#[test]
fn a_corrupt_png_is_served_as_a_broken_sample() {
    let data = crate::render_dataset(3, 79);
    let metas = metas(data.path());
    corrupt_depth_png(data.path(), &metas[1].key);
    let tmp = tempfile::tempdir().unwrap();
    let server = Server::start(data.path(), None, tmp.path());
    let log = std::fs::read_to_string(&server.stderr).unwrap();
    assert!(log.contains("1 of 3 samples are broken"), "{log}");
    assert!(
        log.contains(&format!("{}.depth.png", metas[1].key)),
        "{log}"
    );
    let page = server.json("/api/samples");
    let broken: Vec<&Value> = page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| &i["broken"])
        .collect();
    assert_eq!(broken, [false, true, false]);
    let (status, body) = server.get("/img/1.png");
    let body = String::from_utf8_lossy(&body);
    assert_eq!(status, 500, "{body}");
    assert!(
        body.contains(&format!(
            "sample 1 ({}) was indexed as broken",
            metas[1].key
        )),
        "{body}"
    );
    assert_eq!(server.get("/img/2.png").0, 200);
    assert_eq!(server.json("/api/sample/1")["summary"]["broken"], true);
    // The cached index keeps the flag.
    drop(server);
    let again = Server::start(data.path(), None, tmp.path());
    assert_eq!(
        again.json("/api/samples?limit=2")["items"][1]["broken"],
        true
    );
    let log = std::fs::read_to_string(&again.stderr).unwrap();
    assert!(log.contains("loaded the index of 3 samples"), "{log}");
    assert!(log.contains("1 of 3 samples are broken"), "{log}");
}

#[test]
fn browser_marks_broken_samples() {
    let Some(browser) = crate::webdriver::browser_or_skip() else {
        return;
    };
    let data = crate::render_dataset(3, 81);
    let metas = metas(data.path());
    corrupt_depth_png(data.path(), &metas[1].key);
    let tmp = tempfile::tempdir().unwrap();
    let server = Server::start(data.path(), None, tmp.path());

    // The gallery marks the broken sample with a badge and requests no image for it.
    let d = open_gallery(&browser, &server);
    assert_eq!(d.find_all(".thumb").len(), 3);
    let broken = d.find_all(".thumb.broken");
    assert_eq!(broken.len(), 1);
    assert_eq!(d.attr(&broken[0], "data-id").as_deref(), Some("1"));
    assert_eq!(d.find_all(".thumb.broken img").len(), 0);
    assert_eq!(d.text(&d.find(".thumb.broken .badge")), "broken");
    d.wait(
        "the other thumbnails",
        "const i = [...document.querySelectorAll('#grid img')]; \
         return i.length === 2 && i.every(i => i.complete && i.naturalWidth > 0);",
        LONG,
    );
    std::fs::write(artifacts().join("view-broken.png"), d.screenshot()).unwrap();

    // Its sample page shows the server's reason instead of an image.
    d.click(&broken[0]);
    d.wait("sample 1", &ready("#/sample/1"), LONG);
    let note = format!("sample 1 ({}) was indexed as broken", metas[1].key);
    d.wait(
        "the reason",
        &format!(
            "const n = document.getElementById('sample-broken'); \
             return !n.hidden && n.textContent.includes({note:?});"
        ),
        LONG,
    );
    assert_eq!(
        d.script(
            "return document.getElementById('sample-img').hidden;",
            json!([])
        ),
        json!(true)
    );
    // The next sample renders again.
    d.click(&d.find("#next"));
    d.wait("sample 2", &ready("#/sample/2"), LONG);
    d.wait(
        "its image",
        "const i = document.getElementById('sample-img'); \
         return !i.hidden && i.complete && i.naturalWidth > 0 && \
         document.getElementById('sample-broken').hidden;",
        LONG,
    );
}

#[test]
fn bench_view_prints_the_open_time() {
    let text = crate::stdout_of(crate::dihgen().args(["bench", "view", "--samples", "3000"]));
    assert!(
        text.starts_with("view: 3000 samples, index ") && text.contains(" = open "),
        "{text}"
    );
    let text = crate::stdout_of(
        crate::dihgen()
            .args(["bench", "view", "--samples", "3000"])
            .args(["--slow-clients", "8", "--requests", "20"]),
    );
    assert!(
        text.starts_with("view: 3000 samples, 4 workers, 8 slow clients: 20 requests, p50 ")
            && text.contains(" ms, p99 ")
            && !text.contains("timed out"),
        "{text}"
    );
}

/// How long the browser tests wait for a page to settle.
const LONG: Duration = Duration::from_secs(60);

/// The script that tells whether the front-end has finished showing the view at `hash`.
fn ready(hash: &str) -> String {
    format!("return document.body.dataset.ready === {hash:?};")
}

/// Starts headless chromium (`browser`: it and its driver) on `server`'s gallery and waits until
/// it is shown.
fn open_gallery(browser: &(PathBuf, PathBuf), server: &Server) -> crate::webdriver::Driver {
    let d = crate::webdriver::Driver::start(&browser.0, &browser.1);
    d.goto(&server.url());
    d.wait("the gallery", &ready("#/gallery"), LONG);
    d
}

fn artifacts() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .unwrap()
        .join("test-artifacts");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn browser_gallery_sample_filters_dashboard_and_results() {
    let Some(browser) = crate::webdriver::browser_or_skip() else {
        return;
    };
    let data = crate::render_dataset(12, 73);
    let metas = metas(data.path());
    let results = make_results(data.path(), &metas);
    let tmp = tempfile::tempdir().unwrap();
    let server = Server::start(data.path(), Some(results.path()), tmp.path());
    let images_loaded = "return [...document.querySelectorAll('#grid img')]\
        .every(i => i.complete && i.naturalWidth > 0);";

    // Gallery: 12 thumbnails, each image loaded, the count and the legend.
    let d = open_gallery(&browser, &server);
    let n = d.script("return document.querySelectorAll('.thumb').length + ' ' + document.body.dataset.ready + ' ' + document.getElementById('error').textContent;", json!([]));
    assert_eq!(d.find_all(".thumb").len(), 12, "{n}");
    assert_eq!(d.text(&d.find("#count")), "12 samples");
    d.wait("thumbnails", images_loaded, LONG);
    assert!(d.text(&d.find("#gallery-legend")).contains(" m"));
    assert_eq!(d.find_all("#gallery-legend .ramp").len(), 1);

    // Click into sample 2: key, facts, JSON, error table, the full-size image.
    let thumbs = d.find_all(".thumb");
    d.click(&thumbs[2]);
    d.wait("sample 2", &ready("#/sample/2"), LONG);
    assert_eq!(d.text(&d.find("#sample-key")), metas[2].key);
    assert_eq!(d.text(&d.find("#sample-pos")), "3 / 12");
    let json = d.script(
        "return document.getElementById('sample-json').textContent;",
        json!([]),
    );
    let shown: Value = serde_json::from_str(json.as_str().unwrap()).unwrap();
    assert_eq!(shown["key"], metas[2].key.as_str());
    assert_eq!(shown["people"][0]["clip"], metas[2].people[0].clip.as_str());
    assert_eq!(d.find_all("#match-table tr").len(), 18);
    let full_loaded = "const i = document.getElementById('sample-img'); \
        return i.complete && i.naturalWidth === 512;";
    d.wait("the full-size image", full_loaded, LONG);

    // Toggle layers: keypoints off changes the image URL; part maps on.
    let src = d.attr(&d.find("#sample-img"), "src").unwrap();
    assert!(src.contains("keypoints"), "{src}");
    d.click(&d.find("#layer-keypoints"));
    d.click(&d.find("#layer-parts"));
    let src = d.attr(&d.find("#sample-img"), "src").unwrap();
    assert!(!src.contains("keypoints") && src.contains("parts"), "{src}");
    d.wait("the re-rendered image", full_loaded, LONG);
    d.click(&d.find("#layer-pred"));
    d.wait(
        "the predictions image",
        "const i = document.getElementById('sample-pred-img'); \
         return !i.hidden && i.complete && i.naturalWidth === 512;",
        LONG,
    );
    std::fs::write(artifacts().join("view-sample.png"), d.screenshot()).unwrap();

    // Next / previous.
    d.click(&d.find("#next"));
    d.wait("sample 3", &ready("#/sample/3"), LONG);
    assert_eq!(d.text(&d.find("#sample-key")), metas[3].key);
    d.click(&d.find("#prev"));
    d.wait("sample 2 again", &ready("#/sample/2"), LONG);

    // Filter by a character and by the visible fraction; counts match the labels.
    d.click(&d.find("#back"));
    d.wait("the gallery", &ready("#/gallery"), LONG);
    let character = metas[0].people[0].character.clone();
    let want = metas
        .iter()
        .filter(|m| m.people.iter().any(|p| p.character == character))
        .count();
    d.script(
        "document.getElementById('f-character').value = arguments[0];",
        json!([character]),
    );
    d.script("document.body.dataset.ready = '';", json!([]));
    d.click(&d.find("#apply"));
    d.wait("the filtered gallery", &ready("#/gallery"), LONG);
    assert_eq!(d.find_all(".thumb").len(), want);
    assert_eq!(d.text(&d.find("#count")), format!("{want} samples"));
    let caps: Vec<String> = d
        .find_all(".thumb .cap")
        .iter()
        .map(|c| d.text(c))
        .collect();
    assert!(caps
        .iter()
        .filter(|c| !c.starts_with("missed"))
        .all(|c| c.contains(&character)));
    d.script("document.body.dataset.ready = '';", json!([]));
    d.click(&d.find("#clear"));
    d.wait("the cleared gallery", &ready("#/gallery"), LONG);
    assert_eq!(d.text(&d.find("#count")), "12 samples");
    let frac = |m: &SampleMeta| {
        let v = m
            .people
            .iter()
            .flat_map(|p| &p.keypoints)
            .filter(|k| k.visibility == 2)
            .count();
        v as f32 / (17 * m.people.len()).max(1) as f32
    };
    let mut fracs: Vec<f32> = metas.iter().map(frac).collect();
    fracs.sort_by(f32::total_cmp);
    let cut = fracs[fracs.len() / 2];
    let want = metas.iter().filter(|m| frac(m) >= cut).count();
    d.send_keys(&d.find("#f-visible_min"), &format!("{cut}"));
    d.script("document.body.dataset.ready = '';", json!([]));
    d.click(&d.find("#apply"));
    d.wait("the visibility filter", &ready("#/gallery"), LONG);
    let q = d.script("return JSON.stringify(state.filters);", json!([]));
    assert_eq!(
        d.text(&d.find("#count")),
        format!("{want} samples"),
        "{q} {fracs:?}"
    );
    assert_eq!(d.find_all(".thumb").len(), want);

    // Sorted by error: sample 0 (everything missed) comes first.
    d.script("document.body.dataset.ready = '';", json!([]));
    d.click(&d.find("#clear"));
    d.wait("the cleared gallery", &ready("#/gallery"), LONG);
    assert_eq!(d.text(&d.find("#count")), "12 samples");
    d.script(
        "document.getElementById('f-sort').value = 'error';",
        json!([]),
    );
    d.script("document.body.dataset.ready = '';", json!([]));
    d.click(&d.find("#apply"));
    d.wait("the error order", &ready("#/gallery"), LONG);
    let first = d.find_all(".thumb")[0].clone();
    assert_eq!(d.attr(&first, "data-id").as_deref(), Some("0"));
    d.wait("thumbnails", images_loaded, LONG);
    std::fs::write(artifacts().join("view-gallery.png"), d.screenshot()).unwrap();

    // Dashboard: 17 visibility bars of 3 parts, 5 histograms, tables of names.
    d.goto(&format!("{}#/dashboard", server.url()));
    d.wait("the dashboard", &ready("#/dashboard"), LONG);
    assert_eq!(d.find_all("#visibility-chart rect").len(), 17 * 3);
    assert_eq!(d.find_all("svg.hist").len(), 5);
    let labels: Vec<Option<String>> = d
        .find_all("svg.hist")
        .iter()
        .map(|h| d.attr(h, "data-label"))
        .collect();
    assert!(
        labels.contains(&Some("camera distance".into())),
        "{labels:?}"
    );
    assert!(d.text(&d.find("#dash-summary")).starts_with("12 samples"));
    let clips: std::collections::BTreeSet<&str> = metas
        .iter()
        .flat_map(|m| m.people.iter().map(|p| p.clip.as_str()))
        .collect();
    assert_eq!(d.find_all("#dash-diversity tr").len(), clips.len() + 1);
    std::fs::write(artifacts().join("view-dashboard.png"), d.screenshot()).unwrap();

    // Results: Table I equivalent and the PR curves.
    d.goto(&format!("{}#/results", server.url()));
    d.wait("the results", &ready("#/results"), LONG);
    assert_eq!(d.find_all("#table-one tr").len(), 3);
    assert_eq!(d.find_all("#per-landmark tr").len(), 18);
    let points = d
        .attr(&d.find("#pr-svg polyline.pr-complete"), "points")
        .unwrap();
    assert!(points.split(' ').count() >= 2, "{points}");
    let shot = d.screenshot();
    assert_eq!(&shot[..8], b"\x89PNG\r\n\x1a\n");
    std::fs::write(artifacts().join("view-results.png"), shot).unwrap();
}
