#!/usr/bin/env bash
# Fetch MakeHuman's CC0 data (the mpfb2 folder of the PyPI wheel anny==0.6.2) into .deps/mpfb2.
#
# Idempotent: a no-op when .deps/mpfb2 is already complete. Run it once before
# `dihgen character build`; nothing in dihgen downloads at render time.
set -euo pipefail

ANNY_VERSION="0.6.2"
WHEEL="anny-${ANNY_VERSION}-py3-none-any.whl"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WHEELS="$ROOT/.deps/wheels"
DEST="$ROOT/.deps/mpfb2"
STAMP="$DEST/.complete-anny-${ANNY_VERSION}"

if [[ -f "$STAMP" ]]; then
    echo "mpfb2 data already present: $DEST"
    exit 0
fi

mkdir -p "$WHEELS"
if [[ ! -f "$WHEELS/$WHEEL" ]]; then
    python3 -m pip download --no-deps "anny==${ANNY_VERSION}" -d "$WHEELS"
fi
if [[ ! -f "$WHEELS/$WHEEL" ]]; then
    echo "error: pip did not produce $WHEELS/$WHEEL" >&2
    exit 1
fi

TMP="$ROOT/.deps/mpfb2.partial"
rm -rf "$TMP"
mkdir -p "$TMP"
python3 - "$WHEELS/$WHEEL" "$TMP" <<'PY'
import sys, zipfile, os
wheel, out = sys.argv[1], sys.argv[2]
prefix = "anny/data/mpfb2/"
n = 0
with zipfile.ZipFile(wheel) as z:
    for info in z.infolist():
        if not info.filename.startswith(prefix) or info.is_dir():
            continue
        rel = info.filename[len(prefix):]
        target = os.path.join(out, rel)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with z.open(info) as src, open(target, "wb") as dst:
            dst.write(src.read())
        n += 1
if n == 0:
    sys.exit(f"error: {wheel} has no files under {prefix}")
print(f"extracted {n} files")
PY
rm -rf "$DEST"
mv "$TMP" "$DEST"
touch "$STAMP"
echo "mpfb2 data installed: $DEST"
