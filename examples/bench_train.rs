//! Training throughput of RPM/CPM on random inputs, and the loader alone on a dataset:
//! `bench_train [--arch rpm|cpm] [--stages T] [--width w] [--batch B] [--iterations N]
//! [--device auto|cpu|cuda] [--data DIR]` (until `dihgen bench train` is wired).

use anyhow::{bail, Context, Result};
use dihgen_train::train::{bench_train, TrainConfig};

fn main() -> Result<()> {
    let mut config = TrainConfig::default();
    let mut iterations = 5;
    let mut with_loader = false;
    let args: Vec<String> = std::env::args().skip(1).collect();
    for pair in args.chunks(2) {
        let [flag, value] = pair else {
            bail!("flag {} has no value", pair[0]);
        };
        let bad = || format!("bad value {value:?} for {flag}");
        match flag.as_str() {
            "--arch" => config.arch = value.parse()?,
            "--stages" => config.stages = value.parse().with_context(bad)?,
            "--width" => config.width = value.parse().with_context(bad)?,
            "--batch" => config.batch = value.parse().with_context(bad)?,
            "--iterations" => iterations = value.parse().with_context(bad)?,
            "--device" => config.device = value.parse()?,
            "--data" => {
                config.data = value.into();
                with_loader = true;
            }
            _ => bail!("unknown flag {flag}"),
        }
    }
    let r = bench_train(&config, iterations, with_loader)?;
    println!(
        "{:?}-{}S w={} batch {} {}×{} on {}: {:.3} s/iteration, {:.2} iterations/s",
        config.arch,
        config.stages,
        config.width,
        config.batch,
        config.input_width,
        config.input_height,
        r.device,
        r.seconds_per_iteration,
        r.iterations_per_s
    );
    if let Some(s) = r.loader_samples_per_s {
        println!(
            "loader: {s:.1} samples/s ({} threads)",
            config.loader_threads
        );
    }
    Ok(())
}
