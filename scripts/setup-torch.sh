#!/usr/bin/env bash
# Installs libtorch for the `train` feature: the PyPI wheel torch==2.11.0 (CUDA 13 build, ~4.6 GB)
# into the git-ignored venv .deps/torch-venv. Idempotent: a no-op when that torch is present.
# The build finds it through .cargo/config.toml (LIBTORCH) and bakes its torch/lib in as an rpath.
set -euo pipefail
cd "$(dirname "$0")/.."

venv=.deps/torch-venv
want=2.11.0
if [ -x "$venv/bin/python3" ] && [ -f "$venv/torch-version" ] && [ "$(cat "$venv/torch-version")" = "$want" ] \
    && [ -f "$venv/libtorch/lib/libtorch_cpu.so" ]; then
    exit 0
fi
echo "setup-torch: installing torch==$want into $venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q --disable-pip-version-check "torch==$want" 2>&1 | grep -v "Failed to initialize NumPy\|_conversion_method_template" || true
"$venv/bin/python3" -c "import torch" 2>/dev/null || { echo "setup-torch: torch==$want did not install into $venv" >&2; exit 1; }
site=$("$venv/bin/python3" -c 'import torch, os; print(os.path.relpath(os.path.dirname(torch.__file__), os.path.abspath(".deps/torch-venv/libtorch")))' 2>/dev/null)
# A stable LIBTORCH layout (include/ and lib/) independent of the python version in the path.
rm -rf "$venv/libtorch"
mkdir -p "$venv/libtorch"
ln -s "$site/include" "$venv/libtorch/include"
ln -s "$site/lib" "$venv/libtorch/lib"
ln -s "$site/share" "$venv/libtorch/share"
echo "$want" > "$venv/torch-version"
echo "setup-torch: libtorch at $venv/libtorch"
