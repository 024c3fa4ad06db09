//! `dihgen view`: a local web viewer for QA of datasets and evaluation results.
//!
//! The server ([`http`]) answers a single-page front-end shipped in the binary (`web/view/`) and
//! a small JSON API over the dataset's [`index`]: paged, filtered and sorted sample lists
//! ([`query`]), dashboard statistics, each sample's JSON, and PNG renderings of samples
//! ([`draw`]) made on demand from byte ranges of the tar shards and kept in a bounded cache.
//! With a results folder ([`results`]) it adds predictions, per-image errors and the report.
//!
//! API (all GET; malformed or unknown parameters give 400, unknown ids or paths 404; a broken
//! sample, see [`index`], is listed with `"broken": true` and its image is a 500 naming it):
//! - `/api/info`: dataset name, sample count, fold/character/clip names, the gallery's depth
//!   range, the layer names, how many samples have a part map and the part legend
//!   (`part_colors`: id, name, `#rrggbb`), what results are loaded;
//! - `/api/samples?<filters>&sort=index|error|visible&offset=N&limit=N`: `{total, items}`;
//! - `/api/stats?<filters>`: [`query::Stats`];
//! - `/api/sample/<id>`: the sample JSON, its depth range, predictions and error counts (the
//!   summary, also in `/api/samples`, says `has_part_map`);
//! - `/api/report`: `report.json` of the results;
//! - `/img/<id>.png?size=thumb|full&layers=<list>&scale=1..3`: a rendering; the layers are
//!   `depth`, `mask`, `segments` (the body-part map; nothing without one), `outline`,
//!   `keypoints`, `limbs`, `bbox`, `parts` (part confidence maps) and `pred`;
//! - `/files/data/<path>`, `/files/results/<path>`: files inside the two folders only.

pub mod draw;
pub mod http;
pub mod index;
pub mod preview;
pub mod query;
pub mod results;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{ErrorKind, Read, Seek, SeekFrom, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, ensure, Context, Result};
use draw::{Layers, Planes, Scene};
use http::{Request, Response};
use index::{Index, Span};
use query::{BadRequest, Filter, Query, FILTER_PARAMS};
use results::Results;
use serde_json::json;

const INDEX_HTML: &str = include_str!("../web/view/index.html");
const APP_JS: &str = include_str!("../web/view/app.js");
const STYLE_CSS: &str = include_str!("../web/view/style.css");

/// Width of gallery thumbnails, pixels.
pub(crate) const THUMB_WIDTH: u32 = 192;

/// Bytes of rendered PNGs kept in memory.
pub(crate) const CACHE_BYTES: usize = 48 << 20;

/// Largest file served from `/files/...` (keeps memory bounded; shards are not downloads).
pub(crate) const MAX_FILE_BYTES: u64 = 64 << 20;

/// HTTP handler threads of `dihgen view` unless `--workers` says otherwise.
pub const DEFAULT_WORKERS: usize = 4;

/// Largest page of `/api/samples`.
pub(crate) const MAX_LIMIT: u64 = 500;

/// Reads `span` (offset, length) of `path`.
pub(crate) fn read_span(path: &Path, span: Span) -> Result<Vec<u8>> {
    let mut f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    f.seek(SeekFrom::Start(span[0]))
        .with_context(|| format!("{}: seeking to {}", path.display(), span[0]))?;
    let mut buf = vec![0; span[1] as usize];
    f.read_exact(&mut buf).with_context(|| {
        format!(
            "{}: reading {} bytes at {} (shard changed since indexing?)",
            path.display(),
            span[1],
            span[0]
        )
    })?;
    Ok(buf)
}

/// Least-recently-used cache of rendered PNGs, bounded in bytes.
struct PngCache {
    map: BTreeMap<String, (u64, Arc<Vec<u8>>)>,
    bytes: usize,
    tick: u64,
}

impl PngCache {
    fn get(&mut self, key: &str) -> Option<Arc<Vec<u8>>> {
        self.tick += 1;
        let tick = self.tick;
        self.map.get_mut(key).map(|(t, v)| {
            *t = tick;
            v.clone()
        })
    }

    fn put(&mut self, key: String, png: Arc<Vec<u8>>) {
        self.tick += 1;
        self.bytes += png.len();
        if let Some((_, old)) = self.map.insert(key, (self.tick, png)) {
            self.bytes -= old.len();
        }
        while self.bytes > CACHE_BYTES && self.map.len() > 1 {
            let oldest = self
                .map
                .iter()
                .min_by_key(|(_, (t, _))| *t)
                .map(|(k, _)| k.clone())
                .expect("non-empty cache");
            if let Some((_, v)) = self.map.remove(&oldest) {
                self.bytes -= v.len();
            }
        }
    }
}

/// Outcome of a handler: a response, a client error (400) or a missing thing (404).
enum Fail {
    Bad(String),
    NotFound(String),
    Internal(anyhow::Error),
}

impl From<BadRequest> for Fail {
    fn from(e: BadRequest) -> Fail {
        Fail::Bad(e.0)
    }
}

impl From<anyhow::Error> for Fail {
    fn from(e: anyhow::Error) -> Fail {
        Fail::Internal(e)
    }
}

/// The viewer: a dataset's index, optional results, and the rendering cache.
pub(crate) struct Viewer {
    dir: PathBuf,
    index: Index,
    results: Option<Results>,
    /// Depth range of the gallery's colormap, meters.
    depth_range: [f32; 2],
    cache: Mutex<PngCache>,
}

fn percentile(mut v: Vec<f32>, q: f32) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[((v.len() - 1) as f32 * q).round() as usize])
}

impl Viewer {
    /// Opens a dataset (building or loading its cached index) and an optional results folder.
    /// The flag tells whether the index was built rather than loaded.
    pub fn open(dataset: &Path, results: Option<&Path>) -> Result<(Viewer, bool)> {
        let (index, built) = Index::open(dataset)?;
        let results = results
            .map(|r| Results::load(r, &index, dataset))
            .transpose()?;
        Ok((Viewer::from_index(dataset, index, results), built))
    }

    /// A viewer over an index already in memory.
    pub(crate) fn from_index(dir: &Path, index: Index, results: Option<Results>) -> Viewer {
        // Figure `i` of the samples' depths (`depth_m`: min, median, max), where known.
        let depths = |i: usize| {
            let known = index.entries.iter().filter_map(|e| e.depth_m);
            known.map(|d| d[i]).collect()
        };
        let lo = percentile(depths(0), 0.05);
        let hi = percentile(depths(2), 0.95);
        let (lo, hi) = (lo.unwrap_or(0.5), hi.unwrap_or(8.0));
        Viewer {
            dir: dir.to_path_buf(),
            index,
            results,
            depth_range: [lo, hi.max(lo + 0.1)],
            cache: Mutex::new(PngCache {
                map: BTreeMap::new(),
                bytes: 0,
                tick: 0,
            }),
        }
    }

    /// Answers one request; never panics on bad input (errors map to 400/404/500).
    pub fn handle(&self, req: &Request) -> Response {
        match self.route(req) {
            Ok(r) => r,
            Err(Fail::Bad(m)) => Response::error(400, &m),
            Err(Fail::NotFound(m)) => Response::error(404, &m),
            Err(Fail::Internal(e)) => Response::error(500, &format!("{e:#}")),
        }
    }

    fn route(&self, req: &Request) -> Result<Response, Fail> {
        let q = Query::parse(&req.query)?;
        let p = req.path.as_str();
        let text = |ct: &'static str, s: &str| {
            q.only(&[])?;
            Ok(Response::ok(ct, s.as_bytes().to_vec()))
        };
        match p {
            "/" | "/index.html" => text("text/html; charset=utf-8", INDEX_HTML),
            "/app.js" => text("text/javascript; charset=utf-8", APP_JS),
            "/style.css" => text("text/css; charset=utf-8", STYLE_CSS),
            "/api/info" => {
                q.only(&[])?;
                self.info()
            }
            "/api/samples" => self.samples(&q),
            "/api/stats" => {
                q.only(&FILTER_PARAMS)?;
                let ids = Filter::parse(&q, &self.index)?.select(&self.index);
                json_response(&query::stats(&self.index, &ids))
            }
            "/api/report" => {
                q.only(&[])?;
                match self.results.as_ref().and_then(|r| r.report.as_ref()) {
                    Some(r) => json_response(r),
                    None => Err(Fail::NotFound("no report.json loaded".into())),
                }
            }
            _ => {
                if let Some(id) = p.strip_prefix("/api/sample/") {
                    q.only(&[])?;
                    self.sample(self.id(id)?)
                } else if let Some(id) =
                    p.strip_prefix("/img/").and_then(|s| s.strip_suffix(".png"))
                {
                    self.image(self.id(id)?, &q)
                } else if let Some(rel) = p.strip_prefix("/files/data/") {
                    q.only(&[])?;
                    serve_file(&self.dir, rel)
                } else if let Some(rel) = p.strip_prefix("/files/results/") {
                    q.only(&[])?;
                    match &self.results {
                        Some(r) => serve_file(&r.dir, rel),
                        None => Err(Fail::NotFound("no results loaded".into())),
                    }
                } else {
                    Err(Fail::NotFound(format!("no such page {p:?}")))
                }
            }
        }
    }

    fn id(&self, s: &str) -> Result<usize, Fail> {
        let id: usize = s
            .parse()
            .map_err(|_| Fail::Bad(format!("sample id {s:?} is not a number")))?;
        if id >= self.index.entries.len() {
            return Err(Fail::NotFound(format!("no sample {id}")));
        }
        Ok(id)
    }

    fn info(&self) -> Result<Response, Fail> {
        let r = self.results.as_ref();
        json_response(&json!({
            "name": self.index.name,
            "samples": self.index.entries.len(),
            "shards": self.index.shards.len(),
            "folds": self.index.folds,
            "characters": self.index.characters,
            "clips": self.index.clips,
            "depth_range": self.depth_range,
            "layers": draw::LAYER_NAMES,
            "part_maps": self.index.entries.iter().filter(|e| e.parts.is_some()).count(),
            "part_colors": dihgen_types::part::Part::ALL.iter().map(|p| {
                let [r, g, b] = draw::PART_COLORS[p.id() as usize - 1];
                json!({"id": p.id(), "name": p.name(), "color": format!("#{r:02x}{g:02x}{b:02x}")})
            }).collect::<Vec<_>>(),
            "results": {
                "report": r.is_some_and(|r| r.report.is_some()),
                "predictions": r.is_some_and(|r| r.predictions.is_some()),
                "error_kappa": results::ERROR_KAPPA,
            },
        }))
    }

    fn error_of(&self, id: usize) -> Option<(u32, u32)> {
        let m = self.results.as_ref()?.errors.get(id)?.as_ref()?;
        Some((m.missed_total(), m.spurious_total()))
    }

    fn samples(&self, q: &Query) -> Result<Response, Fail> {
        let mut allowed = FILTER_PARAMS.to_vec();
        allowed.extend(["sort", "offset", "limit"]);
        q.only(&allowed)?;
        let mut ids = Filter::parse(q, &self.index)?.select(&self.index);
        match q.str("sort").unwrap_or("index") {
            "index" => {}
            "error" => {
                if self
                    .results
                    .as_ref()
                    .is_none_or(|r| r.predictions.is_none())
                {
                    return Err(Fail::Bad(
                        "sort=error needs --results with predictions".into(),
                    ));
                }
                ids.sort_by_key(|&id| {
                    let e = self
                        .error_of(id as usize)
                        .map_or(-1, |(m, s)| (m + s) as i64);
                    (std::cmp::Reverse(e), id)
                });
            }
            "visible" => ids.sort_by(|&a, &b| {
                let f = |id: u32| self.index.entries[id as usize].visible_fraction();
                f(a).total_cmp(&f(b)).then(a.cmp(&b))
            }),
            other => {
                return Err(Fail::Bad(format!(
                    "sort={other:?} (expected index, error or visible)"
                )))
            }
        }
        let offset = q.int("offset", 0, 0, u32::MAX as u64)? as usize;
        let limit = q.int("limit", 48, 1, MAX_LIMIT)? as usize;
        let items: Vec<_> = ids
            .iter()
            .skip(offset)
            .take(limit)
            .map(|&id| self.summary(id as usize))
            .collect();
        json_response(&json!({ "total": ids.len(), "offset": offset, "items": items }))
    }

    fn summary(&self, id: usize) -> serde_json::Value {
        let e = &self.index.entries[id];
        let ix = &self.index;
        let names =
            |f: &dyn Fn(&index::PersonEntry) -> String| e.people.iter().map(f).collect::<Vec<_>>();
        json!({
            "id": id,
            "key": e.key,
            "fold": e.fold.map(|f| ix.folds[f as usize].clone()),
            "people": e.people.len(),
            "visible": e.visible_fraction(),
            "characters": names(&|p| ix.characters[p.character as usize].clone()),
            "clips": names(&|p| ix.clips[p.clip as usize].clone()),
            "height_px": e.people.iter().map(|p| p.height_px).collect::<Vec<_>>(),
            "broken": e.broken,
            "has_part_map": e.parts.is_some(),
            "error": self.error_of(id).map(|(m, s)| json!({"missed": m, "spurious": s})),
        })
    }

    fn sample(&self, id: usize) -> Result<Response, Fail> {
        let e = &self.index.entries[id];
        let path = self.dir.join(&self.index.shards[e.shard as usize]);
        let raw = read_span(&path, e.json)?;
        let meta: serde_json::Value = serde_json::from_slice(&raw)
            .with_context(|| format!("{}: member {}.json", path.display(), e.key))?;
        let r = self.results.as_ref();
        let preds = r.and_then(|r| r.people(id)).map(|people| {
            people
                .iter()
                .map(|p| {
                    json!({
                        "score": p.score,
                        "keypoints": p.keypoints.iter().map(|k| k.map(|k| [k.x, k.y, k.score])).collect::<Vec<_>>(),
                    })
                })
                .collect::<Vec<_>>()
        });
        let matching = r.and_then(|r| r.errors.get(id)).and_then(|m| m.as_ref());
        json_response(&json!({
            "summary": self.summary(id),
            "shard": self.index.shards[e.shard as usize],
            "depth_range": self.sample_range(id),
            "person_depth_m": e.depth_m,
            "camera_height": e.camera_height,
            "persons": e.people.iter().map(|p| json!({
                "distance_m": p.distance, "azimuth_deg": p.azimuth, "height_px": p.height_px,
            })).collect::<Vec<_>>(),
            "meta": meta,
            "predictions": preds,
            "match": matching,
        }))
    }

    fn sample_range(&self, id: usize) -> [f32; 2] {
        match self.index.entries[id].depth_m {
            Some(d) => [d[0], d[2].max(d[0] + 0.1)],
            None => self.depth_range,
        }
    }

    fn image(&self, id: usize, q: &Query) -> Result<Response, Fail> {
        q.only(&["size", "layers", "scale"])?;
        let layers = match q.str("layers") {
            Some(l) => Layers::parse(l)?,
            None if q.has("layers") => Layers::parse("")?,
            None => Layers::default_set(),
        };
        let thumb = match q.str("size").unwrap_or("thumb") {
            "thumb" => true,
            "full" => false,
            s => return Err(Fail::Bad(format!("size={s:?} (expected thumb or full)"))),
        };
        let scale = q.int("scale", 1, 1, 3)? as u32;
        let e = &self.index.entries[id];
        if e.broken {
            let why = match self.render(id, layers, thumb, scale) {
                Err(err) => format!("{err:#}"),
                Ok(_) => "it renders now, so the shard changed since indexing (delete the \
                          .dihgen-view folder to reindex)"
                    .into(),
            };
            return Err(Fail::Internal(anyhow!(
                "sample {id} ({}) was indexed as broken: {why}",
                e.key
            )));
        }
        let key = format!("{id}/{thumb}/{scale}/{}", layers.key());
        if let Some(png) = self
            .cache
            .lock()
            .map_err(|_| anyhow!("cache lock"))?
            .get(&key)
        {
            return Ok(png_response(png.as_ref().clone()));
        }
        let png = Arc::new(self.render(id, layers, thumb, scale)?);
        self.cache
            .lock()
            .map_err(|_| anyhow!("cache lock"))?
            .put(key, png.clone());
        Ok(png_response(png.as_ref().clone()))
    }

    /// Renders sample `id` to PNG bytes (reading its part map only for the `segments` layer).
    pub fn render(&self, id: usize, layers: Layers, thumb: bool, scale: u32) -> Result<Vec<u8>> {
        let e = &self.index.entries[id];
        let path = self.dir.join(&self.index.shards[e.shard as usize]);
        let meta = results::read_meta(&self.index, &self.dir, id)?;
        let depth = dihgen_format::codec::decode_depth_png(&read_span(&path, e.depth)?)
            .with_context(|| format!("{}: member {}.depth.png", path.display(), e.key))?;
        let mask = dihgen_format::codec::decode_mask_png(&read_span(&path, e.mask)?)
            .with_context(|| format!("{}: member {}.mask.png", path.display(), e.key))?;
        ensure!(
            (depth.width, depth.height) == (mask.width, mask.height),
            "{}: sample {}: depth and mask sizes differ",
            path.display(),
            e.key
        );
        let parts = match e.parts.filter(|_| layers.segments) {
            Some(span) => {
                let parts = dihgen_format::codec::decode_mask_png(&read_span(&path, span)?)
                    .with_context(|| format!("{}: member {}.parts.png", path.display(), e.key))?;
                ensure!(
                    (parts.width, parts.height) == (mask.width, mask.height),
                    "{}: sample {}: part map and mask sizes differ",
                    path.display(),
                    e.key
                );
                Some(parts.data)
            }
            None => None,
        };
        let (w, h) = (depth.width, depth.height);
        let (ow, oh, range) = if thumb {
            let oh = ((h as f32 * THUMB_WIDTH as f32 / w as f32).round() as u32).max(1);
            (THUMB_WIDTH, oh, self.depth_range)
        } else {
            (w * scale, h * scale, self.sample_range(id))
        };
        let scene = Scene {
            planes: Planes {
                width: w,
                height: h,
                depth_mm: &depth.data,
                mask: &mask.data,
                parts: parts.as_deref(),
            },
            meta: &meta,
            predictions: self.results.as_ref().and_then(|r| r.people(id)),
            range,
        };
        draw::draw(&scene, layers, ow, oh).png()
    }
}

fn json_response<T: serde::Serialize>(v: &T) -> Result<Response, Fail> {
    let body = serde_json::to_vec(v).map_err(|e| Fail::Internal(e.into()))?;
    Ok(Response::ok("application/json", body))
}

fn png_response(body: Vec<u8>) -> Response {
    Response {
        cacheable: true,
        ..Response::ok("image/png", body)
    }
}

fn serve_file(root: &Path, rel: &str) -> Result<Response, Fail> {
    let path = http::resolve_within(root, rel)
        .ok_or_else(|| Fail::NotFound(format!("no file {rel:?} in the served folder")))?;
    let len = std::fs::metadata(&path)
        .with_context(|| format!("reading {}", path.display()))?
        .len();
    if len > MAX_FILE_BYTES {
        return Err(Fail::NotFound(format!(
            "{rel:?} is {len} bytes; the viewer serves files up to {MAX_FILE_BYTES} bytes"
        )));
    }
    let body = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(Response::ok(http::content_type(&path), body))
}

/// Settings of `dihgen view`.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    pub dataset: PathBuf,
    pub results: Option<PathBuf>,
    pub host: String,
    /// 0 picks a free port.
    pub port: u16,
    /// Handler threads, 1..=[`http::MAX_WORKERS`].
    pub workers: usize,
}

impl ViewOptions {
    /// Checks the settings that need no dataset (done before anything is opened or bound).
    pub fn check(&self) -> Result<()> {
        ensure!(
            (1..=http::MAX_WORKERS).contains(&self.workers),
            "--workers {} is out of range: expected 1..={} handler threads",
            self.workers,
            http::MAX_WORKERS
        );
        Ok(())
    }
}

/// Opens the dataset, binds the server, prints the URL and serves until killed.
pub fn serve(opts: &ViewOptions) -> Result<()> {
    opts.check()?;
    let t0 = Instant::now();
    let (viewer, built) = Viewer::open(&opts.dataset, opts.results.as_deref())?;
    let listener = TcpListener::bind((opts.host.as_str(), opts.port))
        .with_context(|| format!("binding {}:{}", opts.host, opts.port))?;
    let addr = listener.local_addr()?;
    eprintln!(
        "{} {} samples of {} in {:.2} s",
        if built {
            "indexed"
        } else {
            "loaded the index of"
        },
        viewer.index.entries.len(),
        opts.dataset.display(),
        t0.elapsed().as_secs_f64()
    );
    let broken = viewer.index.broken();
    if broken > 0 {
        eprintln!(
            "warning: {broken} of {} samples are broken (a depth or mask PNG that does not \
             decode, or sizes that differ); the gallery marks them and does not render them",
            viewer.index.entries.len()
        );
    }
    let host = if addr.ip().is_unspecified() {
        "127.0.0.1".to_string()
    } else {
        addr.ip().to_string()
    };
    // Announced on stdout for whoever started the viewer; a reader that has gone away is no
    // reason to stop serving.
    let mut out = std::io::stdout().lock();
    let announced = writeln!(
        out,
        "dihgen view: serving on http://{host}:{}/",
        addr.port()
    )
    .and_then(|()| out.flush());
    drop(out);
    match announced {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            return Err(e).context("writing to stdout")
        }
        _ => {}
    }
    let viewer = Arc::new(viewer);
    http::serve(
        listener,
        http::Limits::with_workers(opts.workers),
        Arc::new(move |req: &Request| viewer.handle(req)),
    )
    .with_context(|| format!("serving on {addr}"))
}

/// Timings of `dihgen bench view`, seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchView {
    pub samples: usize,
    pub index_bytes: u64,
    /// Reading and checking the cached index.
    pub load_s: f64,
    /// Building the viewer and answering `/api/info` and the first gallery page.
    pub first_page_s: f64,
}

impl std::fmt::Display for BenchView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "view: {} samples, index {:.1} MB: load {:.3} s + first page {:.3} s = open {:.3} s",
            self.samples,
            self.index_bytes as f64 / 1e6,
            self.load_s,
            self.first_page_s,
            self.load_s + self.first_page_s
        )
    }
}

/// Writes a synthetic index of `samples` entries, then times opening it and serving the first
/// gallery page (the viewer's start-up on a dataset of that size with its index cached).
pub fn bench(samples: usize) -> Result<BenchView> {
    let dir = tempfile::tempdir()?;
    let path = index::cache_path(dir.path());
    Index::synthetic(samples).save(&path)?;
    let index_bytes = std::fs::metadata(&path)?.len();
    let t0 = Instant::now();
    let index = Index::load(&path)?;
    let load_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let viewer = Viewer::from_index(dir.path(), index, None);
    for target in ["/api/info", "/api/samples?offset=0&limit=48"] {
        let (path, query) = target.split_once('?').unwrap_or((target, ""));
        let resp = viewer.handle(&Request {
            method: "GET".into(),
            path: path.into(),
            query: query.into(),
        });
        ensure!(
            resp.status == 200,
            "{target}: {}",
            String::from_utf8_lossy(&resp.body)
        );
    }
    Ok(BenchView {
        samples,
        index_bytes,
        load_s,
        first_page_s: t1.elapsed().as_secs_f64(),
    })
}

/// How long a normal request of [`bench_slow_clients`] may wait for its answer.
const BENCH_TIMEOUT: Duration = Duration::from_secs(5);

/// Latencies of `dihgen bench view --slow-clients`: normal requests answered over TCP while
/// slow clients hold connections open.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSlowClients {
    pub samples: usize,
    pub slow_clients: usize,
    pub workers: usize,
    pub requests: usize,
    /// Requests not answered within [`BENCH_TIMEOUT`] (counted at that latency).
    pub timed_out: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl std::fmt::Display for BenchSlowClients {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "view: {} samples, {} workers, {} slow clients: {} requests, p50 {:.1} ms, \
             p99 {:.1} ms, max {:.1} ms",
            self.samples,
            self.workers,
            self.slow_clients,
            self.requests,
            self.p50_ms,
            self.p99_ms,
            self.max_ms
        )?;
        if self.timed_out > 0 {
            write!(
                f,
                " ({} timed out after {} s)",
                self.timed_out,
                BENCH_TIMEOUT.as_secs()
            )?;
        }
        writeln!(f)
    }
}

/// A client that keeps one connection busy: it sends one byte of a request head that never
/// ends every `every`, and reconnects when the server answers or closes, until `stop` is set.
fn slow_client(addr: SocketAddr, every: Duration, stop: &AtomicBool) {
    const PREFIX: &[u8] = b"GET /api/info HTTP/1.1\r\nX-Slow: ";
    let mut conn: Option<(TcpStream, usize)> = None;
    while !stop.load(Ordering::SeqCst) {
        let (stream, sent) = match &mut conn {
            Some(c) => c,
            None => match TcpStream::connect(addr) {
                Ok(s) if s.set_nonblocking(true).is_ok() => conn.insert((s, 0)),
                _ => {
                    std::thread::sleep(Duration::from_millis(50));
                    continue;
                }
            },
        };
        // Anything read (an answer, end of stream, an error) means the server gave up on us.
        let mut probe = [0u8; 512];
        let open = matches!(stream.read(&mut probe), Err(e) if e.kind() == ErrorKind::WouldBlock);
        let byte = PREFIX.get(*sent).copied().unwrap_or(b'a');
        if !open || stream.write(&[byte]).is_err() {
            conn = None;
            continue;
        }
        *sent += 1;
        let t = Instant::now();
        while t.elapsed() < every && !stop.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Latency of one GET of `target`, or `None` when no answer came within [`BENCH_TIMEOUT`].
fn timed_get(addr: SocketAddr, target: &str) -> Result<Option<Duration>> {
    let t = Instant::now();
    let mut s = TcpStream::connect(addr).with_context(|| format!("connecting to {addr}"))?;
    s.set_read_timeout(Some(BENCH_TIMEOUT))?;
    write!(
        s,
        "GET {target} HTTP/1.1\r\nHost: bench\r\nConnection: close\r\n\r\n"
    )
    .with_context(|| format!("{target}: sending the request"))?;
    let mut raw = Vec::new();
    match s.read_to_end(&mut raw) {
        Ok(_) => {}
        Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
            return Ok(None)
        }
        Err(e) => return Err(e).with_context(|| format!("{target}: reading the answer")),
    }
    let elapsed = t.elapsed();
    ensure!(
        raw.starts_with(b"HTTP/1.1 200 "),
        "{target}: answered {:?}",
        String::from_utf8_lossy(&raw[..raw.len().min(200)])
    );
    Ok(Some(elapsed))
}

/// Serves a synthetic index of `samples` entries on 127.0.0.1 with the default worker count,
/// connects `slow_clients` clients that send a byte every 4 s and never finish their request
/// head, then times `requests` sequential normal requests (`/api/info` and the first gallery
/// page in turn).
pub fn bench_slow_clients(
    samples: usize,
    slow_clients: usize,
    requests: usize,
) -> Result<BenchSlowClients> {
    ensure!(requests > 0, "--requests must be at least 1");
    let dir = tempfile::tempdir()?;
    let viewer = Arc::new(Viewer::from_index(
        dir.path(),
        Index::synthetic(samples),
        None,
    ));
    let listener = TcpListener::bind("127.0.0.1:0").context("binding 127.0.0.1:0")?;
    let addr = listener.local_addr()?;
    let workers = DEFAULT_WORKERS;
    let stop = Arc::new(AtomicBool::new(false));
    let server = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            http::serve_until(
                listener,
                http::Limits::with_workers(workers),
                Arc::new(move |req: &Request| viewer.handle(req)),
                &stop,
            )
        })
    };
    let clients: Vec<_> = (0..slow_clients)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || slow_client(addr, Duration::from_secs(4), &stop))
        })
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let mut times = Vec::with_capacity(requests);
    let mut timed_out = 0;
    let result = (0..requests).try_for_each(|i| {
        let target = ["/api/info", "/api/samples?offset=0&limit=48"][i % 2];
        let t = timed_get(addr, target)?.unwrap_or_else(|| {
            timed_out += 1;
            BENCH_TIMEOUT
        });
        times.push(t.as_secs_f64() * 1e3);
        anyhow::Ok(())
    });
    stop.store(true, Ordering::SeqCst);
    for c in clients {
        let _ = c.join();
    }
    // Wakes the acceptor so that it sees `stop`.
    drop(TcpStream::connect(addr));
    server
        .join()
        .map_err(|_| anyhow!("the bench server panicked"))?
        .context("the bench server")?;
    result?;
    times.sort_by(f64::total_cmp);
    let rank = |q: f64| times[((q * times.len() as f64).ceil() as usize).clamp(1, times.len()) - 1];
    Ok(BenchSlowClients {
        samples,
        slow_clients,
        workers,
        requests,
        timed_out,
        p50_ms: rank(0.5),
        p99_ms: rank(0.99),
        max_ms: times[times.len() - 1],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dihgen_testkit::assert_mentions;

    fn get(v: &Viewer, target: &str) -> Response {
        let (path, query) = target.split_once('?').unwrap_or((target, ""));
        v.handle(&Request {
            method: "GET".into(),
            path: path.into(),
            query: query.into(),
        })
    }

    /// The field `field` of every item of the sample page at `target`.
    fn items(v: &Viewer, target: &str, field: &str) -> Vec<serde_json::Value> {
        let page: serde_json::Value = serde_json::from_slice(&get(v, target).body).unwrap();
        page["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i[field].clone())
            .collect()
    }

    #[test]
    fn handler_answers_every_request_with_a_status() {
        let dir = tempfile::tempdir().unwrap();
        index::tests::tiny_dataset(dir.path());
        let (v, built) = Viewer::open(dir.path(), None).unwrap();
        assert!(built);
        for (target, status) in [
            ("/", 200),
            ("/app.js", 200),
            ("/api/info", 200),
            ("/api/samples?fold=train", 200),
            ("/api/samples?sort=visible&limit=1", 200),
            ("/api/stats?character=bob", 200),
            ("/api/sample/2", 200),
            (
                "/img/1.png?size=full&layers=depth,mask,outline,keypoints,limbs,bbox,parts",
                200,
            ),
            (
                "/img/0.png?size=full&layers=depth,mask,segments,outline,keypoints,limbs,bbox,parts",
                200,
            ),
            ("/img/1.png?layers=segments", 200),
            ("/img/2.png?layers=", 200),
            ("/files/data/manifest.json", 200),
            ("/api/samples?sort=error", 400),
            ("/api/samples?offset=1e3", 400),
            ("/api/sample/3", 404),
            ("/api/sample/18446744073709551616", 400),
            ("/api/report", 404),
            ("/files/results/report.json", 404),
            ("/files/data/.%2e/x", 404),
            ("/img/1.png?layers=%", 400),
            ("/nothing", 404),
        ] {
            let r = get(&v, target);
            assert_eq!(
                r.status,
                status,
                "{target}: {}",
                String::from_utf8_lossy(&r.body)
            );
        }
        assert_eq!(items(&v, "/api/samples?sort=visible", "id"), [2, 1, 0]);
        // Rendering is cached: the same request gives the same bytes.
        let a = get(&v, "/img/0.png?size=full&scale=2").body;
        assert_eq!(a, get(&v, "/img/0.png?size=full&scale=2").body);
        let img = image::load_from_memory(&a).unwrap();
        assert_eq!((img.width(), img.height()), (16, 12));
    }

    /// RGB pixels of the full-size rendering of sample `id` with `layers`.
    fn pixels(v: &Viewer, id: usize, layers: &str) -> Vec<[u8; 3]> {
        let r = get(v, &format!("/img/{id}.png?size=full&layers={layers}"));
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let img = image::load_from_memory(&r.body).unwrap().to_rgb8();
        img.pixels().map(|p| p.0).collect()
    }

    #[test]
    fn segments_layer_paints_part_colours_where_a_part_map_exists() {
        let dir = tempfile::tempdir().unwrap();
        index::tests::tiny_dataset(dir.path());
        let (v, _) = Viewer::open(dir.path(), None).unwrap();
        for (base, layers) in [("", "segments"), ("depth,mask", "depth,mask,segments")] {
            let (under, over) = (pixels(&v, 0, base), pixels(&v, 0, layers));
            for (i, &id) in index::tests::TINY_PARTS.iter().enumerate() {
                let want = draw::part_color(id).unwrap_or(under[i]);
                assert_eq!(over[i], want, "{layers}: pixel {i} of part {id}");
            }
            // Pixels of id 0 (here everything past the person) are left as they were.
            assert_eq!(over[4..], under[4..], "{layers}");
        }
        // Samples without a part map (schema 1; schema 2 with `--no-parts`) draw nothing.
        for id in [1, 2] {
            assert_eq!(pixels(&v, id, "depth,segments"), pixels(&v, id, "depth"));
        }
        assert_eq!(
            items(&v, "/api/samples", "has_part_map"),
            [true, false, false]
        );
        let sample: serde_json::Value =
            serde_json::from_slice(&get(&v, "/api/sample/1").body).unwrap();
        assert_eq!(sample["summary"]["has_part_map"], false);
        let info: serde_json::Value = serde_json::from_slice(&get(&v, "/api/info").body).unwrap();
        assert_eq!(info["part_maps"], 1);
        let legend = info["part_colors"].as_array().unwrap();
        assert_eq!(legend.len(), 19);
        assert_eq!(legend[0]["name"], "head");
        assert_eq!(legend[0]["color"], "#ffd6aa");
        assert_eq!(legend[18]["id"], 19);
        assert!(info["layers"]
            .as_array()
            .unwrap()
            .contains(&json!("segments")));
    }

    #[test]
    fn broken_samples_are_listed_and_their_images_refused() {
        let dir = tempfile::tempdir().unwrap();
        index::tests::tiny_dataset(dir.path());
        index::tests::corrupt_png(dir.path(), 1, true);
        let (v, _) = Viewer::open(dir.path(), None).unwrap();
        assert_eq!(items(&v, "/api/samples", "broken"), [false, true, false]);
        for target in ["/img/1.png", "/img/1.png?size=full&layers=depth"] {
            let r = get(&v, target);
            let body = String::from_utf8_lossy(&r.body);
            assert_eq!(r.status, 500, "{body}");
            assert_mentions(
                &body,
                &[
                    "sample 1 (s000000001) was indexed as broken",
                    "member s000000001.depth.png",
                ],
            );
        }
        for target in ["/img/0.png", "/img/2.png", "/api/sample/1", "/api/stats"] {
            assert_eq!(get(&v, target).status, 200, "{target}");
        }
        let sample: serde_json::Value =
            serde_json::from_slice(&get(&v, "/api/sample/1").body).unwrap();
        assert_eq!(sample["summary"]["broken"], true);
        assert_eq!(sample["person_depth_m"], serde_json::Value::Null);
    }

    #[test]
    fn worker_count_is_checked_before_anything_is_opened() {
        let opts = |workers| ViewOptions {
            dataset: PathBuf::from("/nonexistent/dataset"),
            results: None,
            host: "127.0.0.1".into(),
            port: 0,
            workers,
        };
        for workers in [1, http::MAX_WORKERS] {
            opts(workers).check().unwrap();
        }
        for workers in [0, http::MAX_WORKERS + 1, 100_000] {
            let err = format!("{:#}", serve(&opts(workers)).unwrap_err());
            assert_mentions(
                &err,
                &[&format!("--workers {workers} is out of range"), "1..=64"],
            );
        }
    }
}
