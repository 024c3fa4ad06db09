//! Residual Pose Machines (RPM): a residual feature extractor at stride 8 followed by `T`
//! two-branch stages (part affinity fields and part confidence maps) with intermediate outputs.

use tch::nn::{self, ModuleT};
use tch::Tensor;

use dihgen_data::maps::{HEATMAPS, PAFS};

/// Outputs of every stage, first to last: (part affinity fields, part confidence maps), each
/// `[N, C, H/8, W/8]`.
pub(crate) type StageOutputs = Vec<(Tensor, Tensor)>;

fn conv(p: nn::Path, cin: i64, cout: i64, k: i64) -> nn::Conv2D {
    let config = nn::ConvConfig {
        padding: k / 2,
        ..Default::default()
    };
    nn::conv2d(p, cin, cout, k, config)
}

fn bn(p: nn::Path, c: i64) -> nn::BatchNorm {
    nn::batch_norm2d(p, c, Default::default())
}

/// One branch of a stage: `n` k×k convolutions and a 1×1 convolution (each followed by ReLU),
/// then the 1×1 output convolution, whose weights and bias start at zero: a fresh network
/// predicts the all-zeros maps, the loss starts at the all-zeros loss instead of about 40 times
/// above it, and the first gradients go into finding the parts instead of shrinking random
/// outputs (whose gradient norms of ~1e5 made every rate above 3e-5 diverge in a few steps).
#[derive(Debug)]
struct Branch {
    layers: Vec<nn::Conv2D>,
}

impl Branch {
    #[allow(clippy::too_many_arguments)]
    fn new(p: nn::Path, cin: i64, width: i64, k: i64, n: usize, hidden: i64, cout: i64) -> Self {
        let mut layers = Vec::new();
        let mut c = cin;
        for i in 0..n {
            layers.push(conv(&p / format!("conv{i}"), c, width, k));
            c = width;
        }
        layers.push(conv(&p / format!("conv{n}"), c, hidden, 1));
        let mut out = conv(&p / "out", hidden, cout, 1);
        tch::no_grad(|| {
            let _ = out.ws.zero_();
            if let Some(b) = &mut out.bs {
                let _ = b.zero_();
            }
        });
        layers.push(out);
        Self { layers }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let last = self.layers.len() - 1;
        let mut y = x.shallow_clone();
        for (i, l) in self.layers.iter().enumerate() {
            y = y.apply(l);
            if i < last {
                y = y.relu();
            }
        }
        y
    }
}

/// The stages shared by RPM and CPM: stage 1 sees the features; each later stage sees the
/// features concatenated with the previous stage's two outputs.
#[derive(Debug)]
pub(crate) struct Stages {
    stages: Vec<(Branch, Branch)>,
}

impl Stages {
    /// `features` channels in, branches of `width`; stage 1 ends in a 1×1 convolution to
    /// `first_hidden` channels before its outputs.
    pub(crate) fn new(
        p: &nn::Path,
        features: i64,
        width: i64,
        first_hidden: i64,
        count: usize,
    ) -> Self {
        let outs = (PAFS + HEATMAPS) as i64;
        let stages = (0..count)
            .map(|t| {
                let s = p / format!("stage{}", t + 1);
                let (cin, k, n, hidden) = if t == 0 {
                    (features, 3, 3, first_hidden)
                } else {
                    (features + outs, 7, 5, width)
                };
                (
                    Branch::new(&s / "paf", cin, width, k, n, hidden, PAFS as i64),
                    Branch::new(&s / "heatmap", cin, width, k, n, hidden, HEATMAPS as i64),
                )
            })
            .collect();
        Self { stages }
    }

    pub(crate) fn forward(&self, features: &Tensor) -> StageOutputs {
        let mut outputs: StageOutputs = Vec::with_capacity(self.stages.len());
        for (paf, heat) in &self.stages {
            let input = match outputs.last() {
                None => features.shallow_clone(),
                Some((a, b)) => Tensor::cat(&[features, a, b], 1),
            };
            outputs.push((paf.forward(&input), heat.forward(&input)));
        }
        outputs
    }
}

/// Residual module: conv 3×3 → BN → ReLU → conv 3×3 → BN, plus the input (through a 1×1
/// convolution when the channel counts differ), then BN → ReLU.
#[derive(Debug)]
struct Residual {
    conv1: nn::Conv2D,
    bn1: nn::BatchNorm,
    conv2: nn::Conv2D,
    bn2: nn::BatchNorm,
    skip: Option<nn::Conv2D>,
    bn_out: nn::BatchNorm,
}

impl Residual {
    fn new(p: nn::Path, cin: i64, cout: i64) -> Self {
        Self {
            conv1: conv(&p / "conv1", cin, cout, 3),
            bn1: bn(&p / "bn1", cout),
            conv2: conv(&p / "conv2", cout, cout, 3),
            bn2: bn(&p / "bn2", cout),
            skip: (cin != cout).then(|| conv(&p / "skip", cin, cout, 1)),
            bn_out: bn(&p / "bn_out", cout),
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let y = x
            .apply(&self.conv1)
            .apply_t(&self.bn1, train)
            .relu()
            .apply(&self.conv2)
            .apply_t(&self.bn2, train);
        let skip = match &self.skip {
            Some(c) => x.apply(c),
            None => x.shallow_clone(),
        };
        (y + skip).apply_t(&self.bn_out, train).relu()
    }
}

fn avg_pool(x: &Tensor) -> Tensor {
    x.avg_pool2d([2, 2], [2, 2], [0, 0], false, true, None::<i64>)
}

/// The RPM network: one depth channel in (already scaled to [−0.5, 0.5]).
#[derive(Debug)]
pub struct Rpm {
    conv: nn::Conv2D,
    bn: nn::BatchNorm,
    res: [Residual; 3],
    conv_out: nn::Conv2D,
    stages: Stages,
}

impl Rpm {
    /// RPM with `stages` stages (T) of `width` channels (w), its variables under `p`.
    pub fn new(p: &nn::Path, stages: usize, width: i64) -> Self {
        let f = p / "features";
        Self {
            conv: conv(&f / "conv", 1, 128, 7),
            bn: bn(&f / "bn", 128),
            res: [
                Residual::new(&f / "res1", 128, width),
                Residual::new(&f / "res2", width, width),
                Residual::new(&f / "res3", width, width),
            ],
            conv_out: conv(&f / "conv_out", width, width, 1),
            stages: Stages::new(p, width, width, width, stages),
        }
    }

    /// The features at stride 8, `[N, w, H/8, W/8]`.
    pub fn features(&self, x: &Tensor, train: bool) -> Tensor {
        let y = avg_pool(&x.apply(&self.conv).apply_t(&self.bn, train).relu());
        let y = self.res[1].forward_t(&self.res[0].forward_t(&y, train), train);
        let y = self.res[2].forward_t(&avg_pool(&y), train);
        avg_pool(&y).apply(&self.conv_out)
    }

    /// Per-stage outputs for a `[N, 1, H, W]` input.
    pub fn forward(&self, x: &Tensor, train: bool) -> StageOutputs {
        self.stages.forward(&self.features(x, train))
    }
}

impl ModuleT for Rpm {
    /// The last stage's outputs concatenated: `[N, 32 + 17, H/8, W/8]`.
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        let (paf, heat) = self.forward(xs, train).pop().expect("at least one stage");
        Tensor::cat(&[paf, heat], 1)
    }
}
