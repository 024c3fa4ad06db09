#!/usr/bin/env bash
# Byte identity of a refactor: runs one dihgen binary over a fixed set of jobs (renders plain,
# with 2..4 people and as composites over the default rooms; preview; COCO export; 20 training
# iterations; inference and evaluation of that model) into a folder, so that the folders of two
# binaries can be compared file by file.
#
#   scripts/byte-identity.sh run BIN OUT     run every job with BIN (a `--features train` build)
#   scripts/byte-identity.sh compare A B     compare two such folders; exit 1 on a difference
#
# Timing fields (samples/s, elapsed seconds, FPS) are dropped from the compared copies of the
# training log and the inference summary; everything else must match byte for byte.
set -euo pipefail

run() {
    local bin dest=$2 out
    bin=$(realpath "$1")
    # Checkpoints record the paths they were trained with, so every run works in one place.
    out=${TMPDIR:-/tmp}/dihgen-byte-identity
    rm -rf "$out" "$dest"
    mkdir -p "$out"
    local log="$out/commands.log"
    step() { echo "+ $*" >>"$log"; "$@" >>"$log" 2>&1; }
    step "$bin" render --out "$out/plain" --count 48 --seed 7 --shard-size 20 --renderer cpu --no-progress
    step "$bin" render --out "$out/wgpu" --count 12 --seed 7 --renderer wgpu --no-progress
    step "$bin" render --out "$out/people" --count 24 --seed 8 --people 2..4 --renderer cpu --no-progress
    cat >"$out/composite.toml" <<'TOML'
[pipeline]
noise = "kinect_v1"
TOML
    step "$bin" render --out "$out/composite" --count 24 --seed 9 --backgrounds default --composite \
        --config "$out/composite.toml" --renderer cpu --no-progress
    step "$bin" preview "$out/plain" --out "$out/preview.png" --count 8 --columns 4
    step "$bin" export coco "$out/people" --out "$out/coco.json"
    cat >"$out/train.toml" <<'TOML'
input_width = 96
input_height = 80
loader_threads = 2
checkpoint_every = 10
val_every = 10
val_batches = 1
[pipeline]
backgrounds = "default"
noise = "kinect_v1"
TOML
    step "$bin" train --config "$out/train.toml" --data "$out/plain" --out "$out/run" --arch rpm \
        --stages 1 --width 16 --batch 4 --iterations 20 --lr 1e-5 --device cpu
    step "$bin" infer --model "$out/run/checkpoint.ot" --input "$out/plain" --out "$out/infer" \
        --device cpu --overlay
    step "$bin" eval --data "$out/plain" --predictions "$out/infer/predictions.json" --out "$out/eval"
    # Predictions made from the ground truth of the 2..4-people set, shifted by a fixed pattern
    # and with some keypoints and people dropped, so that the metrics see hits and misses.
    python3 - "$out/people" "$out/gt-predictions.json" <<'PY'
import io, json, sys, tarfile, pathlib
data, dest = pathlib.Path(sys.argv[1]), sys.argv[2]
images = {}
for shard in sorted(data.glob("*.tar")):
    with tarfile.open(shard) as t:
        for m in t.getmembers():
            if not m.name.endswith(".json"):
                continue
            meta = json.load(t.extractfile(m))
            people = []
            for p, person in enumerate(meta["people"]):
                if (meta["index"] + p) % 5 == 0:
                    continue
                kps = []
                for k, kp in enumerate(person["keypoints"]):
                    if kp["visibility"] == 0 or (k + p) % 7 == 0:
                        kps.append(None)
                    else:
                        d = ((k * 3 + p) % 9 - 4) * 1.5
                        kps.append([kp["pixel"][0] + d, kp["pixel"][1] - d, 0.5 + k / 40])
                people.append({"score": float(p), "keypoints": kps})
            images[meta["key"]] = people
json.dump({"schema": 1, "images": images}, open(dest, "w"))
PY
    step "$bin" eval --data "$out/people" --predictions "$out/gt-predictions.json" --out "$out/eval-gt"
    # Comparable copies of the files that carry timings.
    python3 - "$out" <<'PY'
import json, sys, pathlib
out = pathlib.Path(sys.argv[1])
timing = {"samples_per_s", "elapsed_s", "seconds", "fps", "ms_per_frame", "wall_s"}
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k not in timing}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v
lines = (out / "run" / "metrics.jsonl").read_text().splitlines()
(out / "losses.jsonl").write_text("".join(json.dumps(strip(json.loads(l)), sort_keys=True) + "\n" for l in lines))
PY
    rm -f "$out/run/metrics.jsonl" "$out/run/loss.png"
    sed -i -E 's/[0-9.]+ (images|frames)\/s/N \1\/s/g; s/in [0-9.]+ s/in N s/g; s/[0-9.]+ ms\/frame/N ms\/frame/g' "$log"
    mkdir -p "$(dirname "$dest")"
    mv "$out" "$dest"
}

compare() {
    local a=$1 b=$2 bad=0
    while IFS= read -r f; do
        if [ ! -f "$b/$f" ]; then echo "only in $a: $f"; bad=1
        elif ! cmp -s "$a/$f" "$b/$f"; then echo "differs: $f"; bad=1
        fi
    done < <(cd "$a" && find . -type f ! -name commands.log | sort)
    while IFS= read -r f; do
        [ -f "$a/$f" ] || { echo "only in $b: $f"; bad=1; }
    done < <(cd "$b" && find . -type f ! -name commands.log | sort)
    local n
    n=$(cd "$a" && find . -type f ! -name commands.log | wc -l)
    if [ "$bad" = 0 ]; then echo "byte-identical: $n files"; else exit 1; fi
}

case "${1:-}" in
    run) run "$2" "$3" ;;
    compare) compare "$2" "$3" ;;
    *) echo "usage: $0 run BIN OUT | compare A B" >&2; exit 2 ;;
esac
