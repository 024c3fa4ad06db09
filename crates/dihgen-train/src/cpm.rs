//! The CPM baseline: the first ten convolutions of VGG-19, the CPM's two extra 3×3 convolutions
//! (to 256 and 128 channels) and two-branch CPM stages of 128 channels. The depth channel is
//! repeated three times to match VGG's RGB input.

use std::path::Path;

use anyhow::{bail, ensure, Context, Result};
use tch::nn::{self, ModuleT};
use tch::Tensor;

use crate::rpm::{StageOutputs, Stages};

/// VGG-19's first ten convolutions: (input, output channels), with 2×2 max pooling after the
/// 2nd, 4th and 8th.
const VGG: [(i64, i64); 10] = [
    (3, 64),
    (64, 64),
    (64, 128),
    (128, 128),
    (128, 256),
    (256, 256),
    (256, 256),
    (256, 256),
    (256, 512),
    (512, 512),
];
const POOL_AFTER: [usize; 3] = [1, 3, 7];
/// Indices of those convolutions in torchvision's `vgg19().features`.
const TORCHVISION_INDEX: [usize; 10] = [0, 2, 5, 7, 10, 12, 14, 16, 19, 21];

fn conv3(p: nn::Path, cin: i64, cout: i64) -> nn::Conv2D {
    let config = nn::ConvConfig {
        padding: 1,
        ..Default::default()
    };
    nn::conv2d(p, cin, cout, 3, config)
}

/// The CPM network.
#[derive(Debug)]
pub struct Cpm {
    vgg: Vec<nn::Conv2D>,
    cpm: [nn::Conv2D; 2],
    stages: Stages,
}

impl Cpm {
    /// CPM with `stages` stages, its variables under `p` (VGG layers under `p / "vgg"`).
    pub fn new(p: &nn::Path, stages: usize) -> Self {
        let v = p / "vgg";
        let vgg = VGG
            .iter()
            .enumerate()
            .map(|(i, &(cin, cout))| conv3(&v / format!("conv{i}"), cin, cout))
            .collect();
        let f = p / "features";
        Self {
            vgg,
            cpm: [conv3(&f / "conv1", 512, 256), conv3(&f / "conv2", 256, 128)],
            stages: Stages::new(p, 128, 128, 512, stages),
        }
    }

    /// Copies VGG-19 weights from a local file (safetensors, or a libtorch tensor archive) into
    /// the first ten convolutions. Names may be this model's (`vgg.conv{i}.weight`/`.bias`) or
    /// torchvision's (`features.{0,2,5,…,21}.weight`/`.bias`).
    pub(crate) fn load_vgg(&mut self, file: &Path) -> Result<()> {
        let tensors = if file.extension().is_some_and(|e| e == "safetensors") {
            Tensor::read_safetensors(file)
        } else {
            Tensor::load_multi(file)
        }
        .with_context(|| format!("reading VGG weights {}", file.display()))?;
        let find = |names: [String; 2]| {
            tensors
                .iter()
                .find(|(n, _)| names.contains(n))
                .map(|(_, t)| t)
        };
        for (i, layer) in self.vgg.iter_mut().enumerate() {
            for (kind, target) in [
                ("weight", &mut layer.ws),
                (
                    "bias",
                    layer.bs.as_mut().expect("VGG convolutions have biases"),
                ),
            ] {
                let names = [
                    format!("vgg.conv{i}.{kind}"),
                    format!("features.{}.{kind}", TORCHVISION_INDEX[i]),
                ];
                let Some(src) = find(names.clone()) else {
                    bail!("{}: no tensor {} or {}", file.display(), names[0], names[1]);
                };
                ensure!(
                    src.size() == target.size(),
                    "{}: {} has shape {:?}, expected {:?}",
                    file.display(),
                    names[0],
                    src.size(),
                    target.size()
                );
                tch::no_grad(|| target.copy_(src));
            }
        }
        Ok(())
    }

    /// The features at stride 8, `[N, 128, H/8, W/8]`, for a `[N, 1, H, W]` depth input.
    pub fn features(&self, x: &Tensor) -> Tensor {
        let mut y = x.repeat([1, 3, 1, 1]);
        for (i, c) in self.vgg.iter().enumerate() {
            y = y.apply(c).relu();
            if POOL_AFTER.contains(&i) {
                y = y.max_pool2d([2, 2], [2, 2], [0, 0], [1, 1], false);
            }
        }
        y.apply(&self.cpm[0]).relu().apply(&self.cpm[1]).relu()
    }

    /// Per-stage outputs for a `[N, 1, H, W]` input.
    pub fn forward(&self, x: &Tensor) -> StageOutputs {
        self.stages.forward(&self.features(x))
    }
}

impl ModuleT for Cpm {
    /// The last stage's outputs concatenated: `[N, 32 + 17, H/8, W/8]`.
    fn forward_t(&self, xs: &Tensor, _train: bool) -> Tensor {
        let (paf, heat) = self.forward(xs).pop().expect("at least one stage");
        Tensor::cat(&[paf, heat], 1)
    }
}
