//! `dihgen train`: trains RPM or CPM on dihgen shards with intermediate supervision, SGD with
//! momentum (state kept in our own tensors, so it can be checkpointed), the loader of
//! `dihgen_data::loader` (on-the-fly compositing and augmentation), atomic checkpoints with exact
//! resume, a JSON-lines metrics log and a loss plot.
//!
//! Determinism: the samples and augmentations of iteration `i` depend only on the seed and `i`,
//! so the "RNG state" of a run is its seed and iteration, and a resumed run sees the same
//! batches.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use dihgen_data::loader::{self, Batch, Index, Loader};
use dihgen_data::maps::{self, HEATMAPS, PAFS};
use dihgen_data::pipeline::{Mode, Pipeline};
use dihgen_format::atomic::write_atomic_with;
use dihgen_model::config::{checkpoint_path, metrics_path, DeviceChoice, TrainConfig};
pub use dihgen_model::metrics::Metrics;
use dihgen_types::fold::Fold;

use crate::net::{Arch, Net};

/// The libtorch device of a [`DeviceChoice`], or an error when CUDA is asked for but absent.
pub fn device(choice: DeviceChoice) -> Result<Device> {
    match choice {
        DeviceChoice::Auto => Ok(Device::cuda_if_available()),
        DeviceChoice::Cpu => Ok(Device::Cpu),
        DeviceChoice::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        DeviceChoice::Cuda => bail!("--device cuda: libtorch finds no CUDA device"),
    }
}

/// SGD with momentum and weight decay (PyTorch's update rule), momentum buffers owned here.
pub(crate) struct Sgd {
    names: Vec<String>,
    params: Vec<Tensor>,
    buffers: Vec<Tensor>,
    pub lr: f64,
    momentum: f64,
    weight_decay: f64,
}

impl Sgd {
    /// Optimises the trainable variables of `vs` (in name order).
    pub fn new(vs: &nn::VarStore, lr: f64, momentum: f64, weight_decay: f64) -> Self {
        let vars = vs.variables();
        let mut names: Vec<String> = vars
            .iter()
            .filter(|(_, t)| t.requires_grad())
            .map(|(n, _)| n.clone())
            .collect();
        names.sort();
        let params: Vec<Tensor> = names.iter().map(|n| vars[n].shallow_clone()).collect();
        let buffers = params.iter().map(|p| p.zeros_like()).collect();
        Self {
            names,
            params,
            buffers,
            lr,
            momentum,
            weight_decay,
        }
    }

    /// One descent step on the sum of the `per_stage` losses: clears the gradients,
    /// back-propagates the sum, clips the gradients to the norm `clip` (0: no clipping) and
    /// updates; returns the sum and the gradient norm before clipping.
    pub(crate) fn minimise(&mut self, per_stage: &[(Tensor, Tensor)], clip: f64) -> (Tensor, f64) {
        let total = per_stage
            .iter()
            .map(|(a, b)| a + b)
            .reduce(|a, b| a + b)
            .expect("at least one stage");
        for p in &mut self.params {
            p.zero_grad();
        }
        total.backward();
        let norm = self.clip_gradients(clip);
        self.step();
        (total, norm)
    }

    /// The L2 norm of all gradients together; when it exceeds `clip` (> 0), every gradient is
    /// scaled by `clip / norm`, which keeps the direction and bounds the step.
    fn clip_gradients(&mut self, clip: f64) -> f64 {
        let grads: Vec<Tensor> = self
            .params
            .iter()
            .map(|p| p.grad())
            .filter(|g| g.defined())
            .collect();
        if grads.is_empty() {
            return 0.0;
        }
        let norms: Vec<Tensor> = grads.iter().map(|g| g.norm()).collect();
        let norm = Tensor::stack(&norms, 0).norm().double_value(&[]);
        if clip > 0.0 && norm > clip {
            let f = clip / norm;
            tch::no_grad(|| {
                for mut g in grads {
                    let _ = g.g_mul_scalar_(f);
                }
            });
        }
        norm
    }

    /// `buf = μ·buf + (g + λ·p)`, `p -= lr·buf`.
    fn step(&mut self) {
        tch::no_grad(|| {
            for (p, buf) in self.params.iter_mut().zip(&mut self.buffers) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let g = g + &*p * self.weight_decay;
                let _ = buf.g_mul_scalar_(self.momentum).g_add_(&g);
                let _ = p.g_sub_(&(&*buf * self.lr));
            }
        });
    }
}

/// Per-stage losses of a batch: (PAF, heatmap) squared L2 errors summed over pixels and
/// channels, averaged over the batch.
pub(crate) fn stage_losses(
    outputs: &[(Tensor, Tensor)],
    pafs: &Tensor,
    heatmaps: &Tensor,
) -> Vec<(Tensor, Tensor)> {
    let n = pafs.size()[0] as f64;
    outputs
        .iter()
        .map(|(p, h)| {
            (
                (p - pafs).square().sum(Kind::Float) / n,
                (h - heatmaps).square().sum(Kind::Float) / n,
            )
        })
        .collect()
}

/// The warm-up factor of iteration `iteration` (from 0): `(iteration + 1) / warmup_iterations`
/// during the warm-up, then 1.
pub fn warmup_factor(config: &TrainConfig, iteration: u64) -> f64 {
    match config.warmup_iterations {
        0 => 1.0,
        w => ((iteration + 1) as f64 / w as f64).min(1.0),
    }
}

/// What one training iteration did.
#[derive(Debug, Clone)]
struct Step {
    loss: f64,
    stages: Vec<(f64, f64)>,
    /// The loss that predicting zeros everywhere would have had on this batch.
    zero_loss: f64,
    /// The gradient norm before clipping.
    grad_norm: f64,
}

/// A network with its optimiser, advanced one batch at a time: the work of an iteration,
/// shared by `train`, `--lr-find` and `bench train`.
struct Trainer {
    vs: nn::VarStore,
    net: Net,
    sgd: Sgd,
    device: Device,
}

impl Trainer {
    /// A fresh network of `config` (its seed's initial weights, VGG weights for CPM when given).
    fn new(config: &TrainConfig, device: Device) -> Result<Self> {
        let vs = nn::VarStore::new(device);
        let mut net = Net::seeded(
            &vs.root(),
            config.arch,
            config.stages,
            config.width,
            config.seed,
        );
        if let (Some(file), Net::Cpm(cpm)) = (&config.vgg_weights, &mut net) {
            cpm.load_vgg(file)?;
        }
        let sgd = Sgd::new(&vs, config.lr, config.momentum, config.weight_decay);
        Ok(Self {
            vs,
            net,
            sgd,
            device,
        })
    }

    /// One descent step on `batch` with learning rate `lr` (see [`Step::check`]).
    fn step(&mut self, batch: &Batch, config: &TrainConfig, lr: f64) -> Step {
        let (x, pafs, heat) = to_tensors(batch, config, self.device);
        let outputs = self.net.forward(&x, true);
        let per_stage = stage_losses(&outputs, &pafs, &heat);
        self.sgd.lr = lr;
        let (total, grad_norm) = self.sgd.minimise(&per_stage, config.clip_grad_norm);
        let loss = total.double_value(&[]);
        let targets = pafs.square().sum(Kind::Float) + heat.square().sum(Kind::Float);
        let zero_loss = outputs.len() as f64 * targets.double_value(&[]) / batch.size as f64;
        let stages = per_stage
            .iter()
            .map(|(a, b)| (a.double_value(&[]), b.double_value(&[])))
            .collect();
        Step {
            loss,
            stages,
            zero_loss,
            grad_norm,
        }
    }
}

impl Step {
    /// An error naming iteration `iteration` (from 0) when its loss or gradient norm is not
    /// finite: the run diverged.
    fn check(&self, iteration: u64) -> Result<()> {
        let (loss, norm) = (self.loss, self.grad_norm);
        ensure!(
            loss.is_finite() && norm.is_finite(),
            "training diverged at iteration {}: loss {loss}, gradient norm {norm} (lower lr, or \
             raise warmup_iterations or lower clip_grad_norm)",
            iteration + 1
        );
        Ok(())
    }
}

/// Learning-rate schedule state (part of the checkpoint).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    pub lr: f64,
    pub best_window: Option<f64>,
    pub bad_windows: u64,
    pub window_sum: f64,
    pub window_len: u64,
}

impl Schedule {
    /// Updates after iteration `iteration` (1-based count of finished iterations) with its loss.
    fn update(&mut self, config: &TrainConfig, iteration: u64, loss: f64) {
        if let Some(step) = config.lr_step.filter(|&s| s > 0) {
            if iteration.is_multiple_of(step) {
                self.lr /= 10.0;
            }
        }
        let Some(patience) = config.plateau_patience else {
            return;
        };
        self.window_sum += loss;
        self.window_len += 1;
        if self.window_len < config.plateau_window {
            return;
        }
        let mean = self.window_sum / self.window_len as f64;
        self.window_sum = 0.0;
        self.window_len = 0;
        match self.best_window {
            Some(best) if mean >= best * (1.0 - 1e-4) => {
                self.bad_windows += 1;
                if self.bad_windows >= patience {
                    self.lr /= 10.0;
                    self.bad_windows = 0;
                }
            }
            _ => {
                self.best_window = Some(mean);
                self.bad_windows = 0;
            }
        }
    }
}

/// Run state stored in a checkpoint besides the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    pub format: u32,
    /// Finished iterations.
    pub iteration: u64,
    pub schedule: Schedule,
    /// The data and augmentation streams are functions of (seed, sample position).
    pub rng_seed: u64,
    pub samples_drawn: u64,
    pub config: TrainConfig,
}

const CHECKPOINT_FORMAT: u32 = 1;

/// Writes model, momentum buffers and state to `path` atomically (temporary file + rename).
pub(crate) fn save_checkpoint(
    path: &Path,
    vs: &nn::VarStore,
    sgd: &Sgd,
    state: &CheckpointState,
) -> Result<()> {
    let vars = vs.variables();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    let mut named: Vec<(String, Tensor)> = names
        .iter()
        .map(|n| (format!("model/{n}"), vars[*n].shallow_clone()))
        .collect();
    for (n, b) in sgd.names.iter().zip(&sgd.buffers) {
        named.push((format!("momentum/{n}"), b.shallow_clone()));
    }
    let json = serde_json::to_vec(state)?;
    named.push(("state".to_string(), Tensor::from_slice(&json)));
    write_atomic_with(path, |tmp| {
        Tensor::save_multi(&named, tmp)
            .with_context(|| format!("writing checkpoint {}", tmp.display()))
    })
}

/// A checkpoint read back: state, model tensors and momentum buffers by variable name.
pub struct Checkpoint {
    pub state: CheckpointState,
    pub model: BTreeMap<String, Tensor>,
    pub momentum: BTreeMap<String, Tensor>,
}

/// Reads a checkpoint, with errors naming the file.
pub fn load_checkpoint(path: &Path) -> Result<Checkpoint> {
    ensure!(
        path.is_file(),
        "checkpoint {} does not exist",
        path.display()
    );
    let tensors = Tensor::load_multi(path).map_err(|e| {
        anyhow!(
            "checkpoint {} is unreadable or corrupt: {e}",
            path.display()
        )
    })?;
    let mut state = None;
    let mut model = BTreeMap::new();
    let mut momentum = BTreeMap::new();
    for (name, t) in tensors {
        if name == "state" {
            let bytes: Vec<u8> = Vec::try_from(&t)
                .map_err(|e| anyhow!("checkpoint {}: state tensor: {e}", path.display()))?;
            let s: CheckpointState = serde_json::from_slice(&bytes)
                .with_context(|| format!("checkpoint {}: invalid state record", path.display()))?;
            ensure!(
                s.format == CHECKPOINT_FORMAT,
                "checkpoint {}: format {} (expected {CHECKPOINT_FORMAT})",
                path.display(),
                s.format
            );
            state = Some(s);
        } else if let Some(n) = name.strip_prefix("model/") {
            model.insert(n.to_string(), t);
        } else if let Some(n) = name.strip_prefix("momentum/") {
            momentum.insert(n.to_string(), t);
        }
    }
    let state = state.ok_or_else(|| anyhow!("checkpoint {}: no state record", path.display()))?;
    Ok(Checkpoint {
        state,
        model,
        momentum,
    })
}

/// Copies checkpoint tensors into `vs`; with `partial`, variables absent from the checkpoint
/// (later stages in progressive training) keep their initialisation.
fn restore_model(
    vs: &nn::VarStore,
    model: &BTreeMap<String, Tensor>,
    partial: bool,
    file: &Path,
) -> Result<usize> {
    let mut copied = 0;
    let vars = vs.variables();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    for name in names {
        let mut dst = vars[name].shallow_clone();
        match model.get(name) {
            Some(src) => {
                ensure!(
                    src.size() == dst.size(),
                    "checkpoint {}: {name} has shape {:?}, the network {:?}",
                    file.display(),
                    src.size(),
                    dst.size()
                );
                tch::no_grad(|| dst.copy_(src));
                copied += 1;
            }
            None if partial => {}
            None => bail!("checkpoint {}: no tensor for {name}", file.display()),
        }
    }
    Ok(copied)
}

/// Progressive training: copies the features and stages of a trained network with fewer stages
/// (same architecture and width) from checkpoint `file` into the variables `vs` of the network
/// `config` describes; the later stages keep their fresh initialisation. Returns the number of
/// tensors copied.
pub fn init_from(vs: &nn::VarStore, config: &TrainConfig, file: &Path) -> Result<usize> {
    let ck = load_checkpoint(file)?;
    let c = &ck.state.config;
    ensure!(
        c.arch == config.arch
            && (config.arch == Arch::Cpm || c.width == config.width)
            && c.stages < config.stages,
        "init_from {}: the checkpoint is a {:?} network with {} stages of width {}; a {:?} network \
         with {} stages of width {} can only start from the same architecture and width with \
         fewer stages",
        file.display(),
        c.arch,
        c.stages,
        c.width,
        config.arch,
        config.stages,
        config.width
    );
    let vars = vs.variables();
    if let Some(extra) = ck.model.keys().find(|n| !vars.contains_key(*n)) {
        bail!(
            "init_from {}: tensor {extra} has no counterpart in the {}-stage network",
            file.display(),
            config.stages
        );
    }
    restore_model(vs, &ck.model, true, file)
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    pub iterations: u64,
    pub final_loss: f64,
    pub losses: Vec<f64>,
    pub checkpoint: PathBuf,
}

fn to_tensors(b: &Batch, config: &TrainConfig, device: Device) -> (Tensor, Tensor, Tensor) {
    let (w, h) = (config.input_width as i64, config.input_height as i64);
    let (mw, mh) = maps::output_size(config.input_width, config.input_height, 8);
    let n = b.size as i64;
    let x = Tensor::from_slice(&b.input)
        .view([n, 1, h, w])
        .to_device(device);
    let p = Tensor::from_slice(&b.pafs)
        .view([n, PAFS as i64, mh as i64, mw as i64])
        .to_device(device);
    let hm = Tensor::from_slice(&b.heatmaps)
        .view([n, HEATMAPS as i64, mh as i64, mw as i64])
        .to_device(device);
    (x, p, hm)
}

/// Trains as configured: from scratch, from a (T−1)-stage checkpoint (`init_from`), or resumed
/// from `out/checkpoint.ot` (`resume`). Writes `out/checkpoint.ot` and `out/metrics.jsonl`.
pub fn train(config: &TrainConfig) -> Result<TrainSummary> {
    config.validate()?;
    let device = device(config.device)?;
    fs::create_dir_all(&config.out)
        .with_context(|| format!("creating {}", config.out.display()))?;
    let index = Arc::new(Index::open_fold(&config.data, Fold::Train, true)?);
    let val_index = match config.val_every {
        0 => None,
        _ => Some(Arc::new(validation_index(config)?)),
    };
    let pipeline = Arc::new(Pipeline::open(&config.pipeline)?);
    pipeline.check_fold(Fold::Train)?;
    if val_index.is_some() {
        pipeline.check_fold(Fold::Val)?;
    }
    let mut trainer = Trainer::new(config, device)?;
    let ckpt_path = checkpoint_path(&config.out);
    let log_path = metrics_path(&config.out);
    let mut state = CheckpointState {
        format: CHECKPOINT_FORMAT,
        iteration: 0,
        schedule: Schedule {
            lr: config.lr,
            ..Default::default()
        },
        rng_seed: config.seed,
        samples_drawn: 0,
        config: config.clone(),
    };
    if config.resume {
        let ck = load_checkpoint(&ckpt_path)?;
        let mut expected = ck.state.config.clone();
        expected.iterations = config.iterations;
        expected.resume = config.resume;
        expected.checkpoint_every = config.checkpoint_every;
        ensure!(
            &expected == config,
            "checkpoint {} was written with a different config (only iterations and \
             checkpoint_every may change on --resume)",
            ckpt_path.display()
        );
        restore_model(&trainer.vs, &ck.model, false, &ckpt_path)?;
        for (n, b) in trainer.sgd.names.iter().zip(&mut trainer.sgd.buffers) {
            let src = ck.momentum.get(n).ok_or_else(|| {
                anyhow!("checkpoint {}: no momentum for {n}", ckpt_path.display())
            })?;
            tch::no_grad(|| b.copy_(src));
        }
        state.iteration = ck.state.iteration;
        state.schedule = ck.state.schedule;
        state.samples_drawn = ck.state.samples_drawn;
        // Keep the log consistent with the checkpoint.
        if let Ok(text) = fs::read_to_string(&log_path) {
            let kept: String = text
                .lines()
                .filter(|l| {
                    serde_json::from_str::<Metrics>(l).is_ok_and(|m| m.iteration <= state.iteration)
                })
                .map(|l| format!("{l}\n"))
                .collect();
            dihgen_format::atomic::write_atomic(&log_path, kept.as_bytes())?;
        }
    } else {
        if let Some(file) = &config.init_from {
            init_from(&trainer.vs, config, file)?;
        }
        dihgen_format::atomic::write_atomic(&log_path, b"")?;
    }
    let mut log = fs::OpenOptions::new()
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;

    let mut loader = Loader::new(
        index,
        pipeline.clone(),
        &config.loader(),
        Mode::Train,
        state.iteration,
    );
    let mut losses = Vec::new();
    while state.iteration < config.iterations {
        let t0 = Instant::now();
        let batch = loader.next_batch()?;
        let lr_used = state.schedule.lr * warmup_factor(config, state.iteration);
        let step = trainer.step(&batch, config, lr_used);
        loader.recycle(batch);
        step.check(state.iteration)?;
        state.iteration += 1;
        state.samples_drawn += config.batch as u64;
        state.schedule.update(config, state.iteration, step.loss);
        let val_loss =
            match &val_index {
                Some(vi) if state.iteration.is_multiple_of(config.val_every) => Some(
                    validation_loss(&trainer.net, vi.clone(), pipeline.clone(), config, device)?,
                ),
                _ => None,
            };
        let m = Metrics {
            iteration: state.iteration,
            loss: step.loss,
            stages: step.stages,
            lr: lr_used,
            samples_per_s: config.batch as f64 / t0.elapsed().as_secs_f64(),
            val_loss,
            zero_loss: step.zero_loss,
            grad_norm: step.grad_norm,
        };
        writeln!(log, "{}", serde_json::to_string(&m)?)
            .with_context(|| format!("writing {}", log_path.display()))?;
        losses.push(step.loss);
        if state.iteration.is_multiple_of(config.checkpoint_every)
            || state.iteration == config.iterations
        {
            save_checkpoint(&ckpt_path, &trainer.vs, &trainer.sgd, &state)?;
            plot_losses(
                &config.out,
                &dihgen_model::metrics::read_metrics(&log_path)?,
            )?;
        }
    }
    Ok(TrainSummary {
        iterations: state.iteration,
        final_loss: losses.last().copied().unwrap_or(f64::NAN),
        losses,
        checkpoint: ckpt_path,
    })
}

/// The validation samples of a run: `val_data` (its `val` fold and unlabelled samples), else
/// the `val` fold of `data`.
pub fn validation_index(config: &TrainConfig) -> Result<Index> {
    match &config.val_data {
        Some(dir) => Index::open_fold(dir, Fold::Val, true),
        None => Index::open_fold(&config.data, Fold::Val, false).with_context(|| {
            format!(
                "val_every = {} needs validation data: set val_data or train on a dataset \
                 rendered with folds",
                config.val_every
            )
        }),
    }
}

/// Mean total loss over the first `val_batches` batches of the validation samples (in order,
/// composited and noised deterministically, unaugmented), with batch norm in inference mode.
pub fn validation_loss(
    net: &Net,
    index: Arc<Index>,
    pipeline: Arc<Pipeline>,
    config: &TrainConfig,
    device: Device,
) -> Result<f64> {
    let mut loader = Loader::new(index, pipeline, &config.loader(), Mode::Eval, 0);
    let mut sum = 0.0;
    for _ in 0..config.val_batches.max(1) {
        let b = loader.next_batch()?;
        let (x, p, h) = to_tensors(&b, config, device);
        loader.recycle(b);
        let l = tch::no_grad(|| {
            stage_losses(&net.forward(&x, false), &p, &h)
                .iter()
                .map(|(a, b)| a.double_value(&[]) + b.double_value(&[]))
                .sum::<f64>()
        });
        sum += l;
    }
    Ok(sum / config.val_batches.max(1) as f64)
}

/// Layers and exact parameter counts of a network (`dihgen model summary`).
pub fn model_summary(arch: Arch, stages: usize, width: i64) -> String {
    crate::net::summary(arch, stages, width)
}

/// Training and loader throughput (`dihgen bench train`).
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub device: String,
    /// What was timed: the training loop on a dataset, or the network alone.
    pub work: String,
    pub seconds_per_iteration: f64,
    pub iterations_per_s: f64,
    /// Loader samples/s on its own (None without a dataset).
    pub loader_samples_per_s: Option<f64>,
}

/// Times `iterations` training iterations after one warm-up iteration. With `with_loader`, the
/// work of `dihgen train` itself: batches of `config.data`'s train fold from the same loader
/// with the same threads, the same step (clipping, warm-up), so the figure is what a run
/// takes; then the loader alone. Without, the network's step alone on random inputs and
/// targets of `config`'s size (no dataset needed).
pub fn bench_train(
    config: &TrainConfig,
    iterations: u64,
    with_loader: bool,
) -> Result<BenchReport> {
    config.validate()?;
    let device = device(config.device)?;
    let mut trainer = Trainer::new(config, device)?;
    let timed = iterations.max(1);
    let (spi, work) = if with_loader {
        let index = Arc::new(Index::open_fold(&config.data, Fold::Train, true)?);
        let pipeline = Arc::new(Pipeline::open(&config.pipeline)?);
        pipeline.check_fold(Fold::Train)?;
        let mut loader = Loader::new(index, pipeline, &config.loader(), Mode::Train, 0);
        let mut t0 = Instant::now();
        for i in 0..=timed {
            if i == 1 {
                t0 = Instant::now();
            }
            let batch = loader.next_batch()?;
            let step = trainer.step(&batch, config, config.lr * warmup_factor(config, i));
            loader.recycle(batch);
            step.check(i)?;
        }
        let work = format!(
            "training loop on {} ({} loader threads)",
            config.data.display(),
            config.loader_threads
        );
        (t0.elapsed().as_secs_f64() / timed as f64, work)
    } else {
        let (w, h) = (config.input_width as i64, config.input_height as i64);
        let (mw, mh) = maps::output_size(config.input_width, config.input_height, 8);
        let (mw, mh, n) = (mw as i64, mh as i64, config.batch as i64);
        let rand = |shape: [i64; 4]| {
            crate::net::with_torch_rng(|| Tensor::rand(shape, (Kind::Float, device))) - 0.5
        };
        // Random targets, so the weights do not shrink toward zero (and denormals) as they
        // would fitting zero maps.
        let (x, p, hm) = (
            rand([n, 1, h, w]),
            rand([n, PAFS as i64, mh, mw]),
            rand([n, HEATMAPS as i64, mh, mw]),
        );
        let sgd = &mut trainer.sgd;
        let net = &trainer.net;
        let mut step = || {
            sgd.minimise(
                &stage_losses(&net.forward(&x, true), &p, &hm),
                config.clip_grad_norm,
            )
            .0
            .double_value(&[])
        };
        step();
        let t0 = Instant::now();
        for _ in 0..timed {
            step();
        }
        (
            t0.elapsed().as_secs_f64() / timed as f64,
            "network alone on random inputs".to_string(),
        )
    };
    let loader_samples_per_s = if with_loader {
        Some(loader::bench(&config.data, &config.pipeline, &config.loader(), 5)?.samples_per_s)
    } else {
        None
    };
    Ok(BenchReport {
        device: format!("{device:?}"),
        work,
        seconds_per_iteration: spi,
        iterations_per_s: 1.0 / spi,
        loader_samples_per_s,
    })
}

/// Learning rates that `dihgen train --lr-find` tries by default: half decades from 1e-6 to
/// 1e-3, which brackets the paper's 4e-6 and the largest rate that trains here.
pub const LR_FIND_CANDIDATES: [f64; 7] = [1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3];

/// One learning rate of a sweep (`lr-find.json`, see docs/training.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LrTrial {
    pub lr: f64,
    /// Mean training loss of the trial's last tenth of iterations (at least one).
    pub train_loss: Option<f64>,
    /// Validation loss after the trial (None when it diverged).
    pub val_loss: Option<f64>,
    /// The all-zeros loss of the same batches: a trial that ends near it has learnt nothing.
    pub zero_loss: f64,
    /// The iteration (from 1) whose loss was not finite, if any.
    pub diverged_at: Option<u64>,
}

/// A learning-rate sweep's result (`<out>/lr-find.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LrFind {
    /// Iterations per trial.
    pub iterations: u64,
    pub trials: Vec<LrTrial>,
    /// The learning rate of the lowest validation loss.
    pub suggested: f64,
}

/// `dihgen train --lr-find`: for each learning rate of `candidates`, the first `iterations`
/// iterations of the run that `config` describes (same initial weights, same batches, same
/// warm-up and clipping), then the validation loss on the validation samples (`val_data`, else
/// the `val` fold of `data`; never the test fold). Suggests the rate with the lowest validation
/// loss; `on_trial` sees each trial as it ends. Writes `<out>/lr-find.json`.
pub fn lr_find(
    config: &TrainConfig,
    candidates: &[f64],
    iterations: u64,
    mut on_trial: impl FnMut(&LrTrial) -> Result<()>,
) -> Result<LrFind> {
    config.validate()?;
    ensure!(
        !candidates.is_empty(),
        "--lr-find needs at least one learning rate"
    );
    ensure!(
        iterations >= 1,
        "--lr-find needs at least one iteration per learning rate"
    );
    for &lr in candidates {
        let trial = TrainConfig {
            lr,
            ..config.clone()
        };
        trial
            .validate()
            .with_context(|| format!("--lr-candidates {lr}"))?;
    }
    let device = device(config.device)?;
    let index = Arc::new(Index::open_fold(&config.data, Fold::Train, true)?);
    let pipeline = Arc::new(Pipeline::open(&config.pipeline)?);
    pipeline.check_fold(Fold::Train)?;
    let val_index =
        Arc::new(validation_index(config).context("--lr-find chooses on validation data")?);
    pipeline.check_fold(Fold::Val)?;
    fs::create_dir_all(&config.out)
        .with_context(|| format!("creating {}", config.out.display()))?;
    let mut trials = Vec::new();
    for &lr in candidates {
        let trial_config = TrainConfig {
            lr,
            ..config.clone()
        };
        let mut trainer = Trainer::new(&trial_config, device)?;
        let mut loader = Loader::new(
            index.clone(),
            pipeline.clone(),
            &config.loader(),
            Mode::Train,
            0,
        );
        let mut losses = Vec::new();
        let mut zero = 0.0;
        let mut diverged_at = None;
        for i in 0..iterations {
            let batch = loader.next_batch()?;
            let step = trainer.step(&batch, &trial_config, lr * warmup_factor(config, i));
            loader.recycle(batch);
            if step.check(i).is_err() {
                diverged_at = Some(i + 1);
                break;
            }
            losses.push(step.loss);
            zero = step.zero_loss;
        }
        let tail = (losses.len() / 10).max(1).min(losses.len());
        let train_loss = (!losses.is_empty())
            .then(|| losses[losses.len() - tail..].iter().sum::<f64>() / tail as f64);
        let val_loss = match diverged_at {
            Some(_) => None,
            None => Some(validation_loss(
                &trainer.net,
                val_index.clone(),
                pipeline.clone(),
                config,
                device,
            )?)
            .filter(|v| v.is_finite()),
        };
        let trial = LrTrial {
            lr,
            train_loss,
            val_loss,
            zero_loss: zero,
            diverged_at,
        };
        on_trial(&trial)?;
        trials.push(trial);
    }
    let suggested = trials
        .iter()
        .filter_map(|t| t.val_loss.map(|v| (v, t.lr)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, lr)| lr)
        .ok_or_else(|| anyhow!("--lr-find: every learning rate diverged; try smaller ones"))?;
    let report = LrFind {
        iterations,
        trials,
        suggested,
    };
    let path = config.out.join("lr-find.json");
    dihgen_format::atomic::write_atomic(&path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    Ok(report)
}

/// Loads a trained network from a checkpoint (for evaluation and inference).
pub fn load_net(path: &Path, device: Device) -> Result<(nn::VarStore, Net, CheckpointState)> {
    let ck = load_checkpoint(path)?;
    let c = &ck.state.config;
    let vs = nn::VarStore::new(device);
    let net = Net::new(&vs.root(), c.arch, c.stages, c.width);
    restore_model(&vs, &ck.model, false, path)?;
    Ok((vs, net, ck.state))
}

/// Draws the loss curves of a run into its output folder: `loss.svg` (axes, labels, legend and
/// the all-zeros loss dashed: `dihgen_eval::plot::loss_curve`) and `loss.png`, the curves of
/// the loss without text: the loss against the iteration on a log scale with a grid line per
/// decade, the per-iteration loss (light), its smoothed curve (dark, 2 px) and the validation
/// loss (orange dots).
pub(crate) fn plot_losses(out: &Path, metrics: &[Metrics]) -> Result<()> {
    use dihgen_eval::plot::{loss_curve, smoothed};
    let train: Vec<(f64, f64)> = metrics
        .iter()
        .map(|m| (m.iteration as f64, m.loss))
        .collect();
    let val: Vec<(f64, f64)> = metrics
        .iter()
        .filter_map(|m| m.val_loss.map(|v| (m.iteration as f64, v)))
        .collect();
    let zeros: Vec<(f64, f64)> = metrics
        .iter()
        .filter(|m| m.zero_loss > 0.0)
        .map(|m| (m.iteration as f64, m.zero_loss))
        .collect();
    let svg_path = out.join("loss.svg");
    dihgen_format::atomic::write_atomic(
        &svg_path,
        loss_curve("training loss", &train, &val, &zeros).as_bytes(),
    )?;

    let (w, h, margin) = (640u32, 320u32, 20u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let good = |l: f64| l.is_finite() && l > 0.0;
    let logs: Vec<f64> = train
        .iter()
        .chain(&val)
        .map(|p| p.1)
        .filter(|l| good(*l))
        .map(f64::log10)
        .collect();
    let (pw, ph) = ((w - 2 * margin) as f64, (h - 2 * margin) as f64);
    if let (Some(first), Some(last)) = (train.first(), train.last()) {
        let lo = logs.iter().copied().fold(f64::INFINITY, f64::min).floor();
        let hi = logs
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .max(lo + 1.0);
        let span_x = (last.0 - first.0).max(1.0);
        let at = |i: f64, l: f64| {
            let x = margin as f64 + pw * (i - first.0) / span_x;
            let y = margin as f64 + ph * (hi - l.log10()) / (hi - lo);
            (x, y)
        };
        for d in (lo as i32)..=(hi as i32) {
            let y = (margin as f64 + ph * (hi - d as f64) / (hi - lo)).round() as u32;
            for x in margin..w - margin {
                img.put_pixel(x, y.min(h - 1), image::Rgb([221, 221, 221]));
            }
        }
        let mut line = |points: &[(f64, f64)], colour: [u8; 3], thick: bool| {
            for pair in points.windows(2).filter(|p| good(p[0].1) && good(p[1].1)) {
                let (x0, y0) = at(pair[0].0, pair[0].1);
                let (x1, y1) = at(pair[1].0, pair[1].1);
                let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
                    for dy in 0..=u32::from(thick) {
                        let (px, py) = (x.round() as u32, (y.round() as u32 + dy).min(h - 1));
                        img.put_pixel(px.min(w - 1), py, image::Rgb(colour));
                    }
                }
            }
        };
        line(&train, [174, 199, 232], false);
        line(&smoothed(&train), [31, 119, 180], true);
        for &(i, l) in val.iter().filter(|p| good(p.1)) {
            let (x, y) = at(i, l);
            for dx in -1i32..=1 {
                for dy in -1i32..=1 {
                    let px = (x.round() as i32 + dx).clamp(0, w as i32 - 1) as u32;
                    let py = (y.round() as i32 + dy).clamp(0, h as i32 - 1) as u32;
                    img.put_pixel(px, py, image::Rgb([255, 127, 14]));
                }
            }
        }
    }
    for x in margin..w - margin {
        img.put_pixel(x, h - margin, image::Rgb([0, 0, 0]));
    }
    for y in margin..=h - margin {
        img.put_pixel(margin, y, image::Rgb([0, 0, 0]));
    }
    let path = plot_path(out);
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .with_context(|| format!("encoding {}", path.display()))?;
    dihgen_format::atomic::write_atomic(&path, &png)
}

/// File of the loss-curve plot in an output folder.
pub fn plot_path(out: &Path) -> PathBuf {
    out.join("loss.png")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_up_ramps_linearly_then_holds() {
        let c = TrainConfig {
            warmup_iterations: 4,
            ..Default::default()
        };
        let f: Vec<f64> = (0..6).map(|i| warmup_factor(&c, i)).collect();
        assert_eq!(f, [0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
        let none = TrainConfig {
            warmup_iterations: 0,
            ..Default::default()
        };
        assert_eq!(warmup_factor(&none, 0), 1.0);
    }

    #[test]
    fn clipping_scales_all_gradients_to_the_norm_and_keeps_their_direction() {
        let vs = nn::VarStore::new(Device::Cpu);
        let a = vs.root().var("a", &[3], nn::Init::Const(1.0));
        let b = vs.root().var("b", &[1], nn::Init::Const(1.0));
        let mut sgd = Sgd::new(&vs, 0.1, 0.0, 0.0);
        // Loss 3·Σa + 4·b: gradients (3, 3, 3) and 4, norm √43.
        let loss = |a: &Tensor, b: &Tensor| (a.sum(Kind::Float) * 3.0, b.sum(Kind::Float) * 4.0);
        let (_, norm) = sgd.minimise(&[loss(&a, &b)], 1.0);
        assert!((norm - 43f64.sqrt()).abs() < 1e-5, "{norm}");
        // The step is lr · g / ‖g‖.
        let s = 0.1 / 43f64.sqrt();
        assert!((a.double_value(&[0]) - (1.0 - 3.0 * s)).abs() < 1e-6);
        assert!((b.double_value(&[0]) - (1.0 - 4.0 * s)).abs() < 1e-6);
        // Below the bound, or with clipping off, gradients are untouched.
        let (_, norm) = sgd.minimise(&[loss(&a, &b)], 0.0);
        assert!((norm - 43f64.sqrt()).abs() < 1e-5);
        assert!((a.double_value(&[0]) - (1.0 - 3.0 * s - 0.3)).abs() < 1e-6);
    }
}
