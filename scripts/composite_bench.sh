#!/usr/bin/env bash
# End-to-end `snowkey composite` file to file (DSEC Blosc-zstd .h5 in and out, release
# build) at full scale, 640 x 480: 20 M background events + ~4 M snowfall-simulator
# events over 3.75 s, then the same at twice the length, each under /usr/bin/time -v for the
# peak RSS (it must not grow with the length of the streams).
#
#   scripts/composite_bench.sh                 # scales 1 and 2
#   SCALES="1" scripts/composite_bench.sh      # only the full-scale run
#
# Background: examples/dsec_synth.rs (uniform random pixels, 5.33 M events/s, t from 1234 µs);
# snow: `snowkey simulate snow --density 12 --seed 2` (about 1.15 M events/s); luminance
# (x / 639)^2 as in benches/composite.rs, brightness 0.8. Data lives in a temporary folder
# under /tmp and is deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
SCALES=${SCALES:-"1 2"}
if [ ! -x /usr/bin/time ]; then
  echo "error: /usr/bin/time is missing (apt-get install time)" >&2
  exit 2
fi
PY=${PY:-.venv/bin/python}
cargo build --release --bin snowkey --example dsec_synth
BIN=target/release/snowkey
DIR=$(mktemp -d /tmp/composite_bench.XXXXXX)
trap 'rm -rf "$DIR"' EXIT

"$PY" - "$DIR/lum.png" <<'EOF'
import sys
import numpy as np
from PIL import Image
x = np.arange(640, dtype=np.float64) / 639.0
lum = np.tile((x * x * 65535.0 + 0.5).astype(np.uint16), (480, 1))
Image.fromarray(lum).save(sys.argv[1])
EOF

events_of() { "$BIN" inspect "$1" | awk '$1 == "events" {print $2}'; }

for S in $SCALES; do
  NBG=$((20000000 * S))
  DUR_MS=$((3750 * S))
  target/release/examples/dsec_synth "$DIR/bg.h5" "$NBG" 5333333 0 >/dev/null
  "$BIN" simulate snow --width 640 --height 480 --duration-ms "$DUR_MS" --density 12 \
    --seed 2 --out "$DIR/snow.h5" >/dev/null 2>&1
  NSNOW=$(events_of "$DIR/snow.h5")
  LOG="$DIR/time.log"
  /usr/bin/time -v "$BIN" composite --background "$DIR/bg.h5" --snow "$DIR/snow.h5" \
    --luminance "$DIR/lum.png" --brightness-value 0.8 --out "$DIR/out.h5" \
    >"$DIR/counts.json" 2>"$LOG"
  WALL=$(awk '/Elapsed \(wall clock\)/ {print $NF}' "$LOG")
  USER=$(awk -F: '/User time/ {gsub(/ /, "", $2); print $2}' "$LOG")
  SYS=$(awk -F: '/System time/ {gsub(/ /, "", $2); print $2}' "$LOG")
  KB=$(awk -F: '/Maximum resident set size/ {gsub(/ /, "", $2); print $2}' "$LOG")
  SECS=$(echo "$WALL" | awk -F: '{s = 0; for (i = 1; i <= NF; i++) s = s * 60 + $i; print s}')
  NOUT=$(events_of "$DIR/out.h5")
  "$PY" - "$NBG" "$NSNOW" "$NOUT" "$SECS" "$USER" "$SYS" "$KB" "$S" "$DIR/counts.json" <<'EOF'
import json, sys
nbg, nsnow, nout = map(int, sys.argv[1:4])
wall, user, sys_t = map(float, sys.argv[4:7])
kb, scale = int(sys.argv[7]), sys.argv[8]
counts = json.load(open(sys.argv[9]))
n = nbg + nsnow
print(f"scale {scale}: {nbg} background + {nsnow} snow events -> {nout} written; "
      f"wall {wall:.1f} s ({n / wall / 1e6:.2f} M events/s), "
      f"CPU {user + sys_t:.1f} s ({n / (user + sys_t) / 1e6:.2f} M events/s per CPU-second), "
      f"peak RSS {kb // 1024} MB")
print("  counts:", json.dumps(counts, sort_keys=True))
EOF
  rm -f "$DIR/bg.h5" "$DIR/snow.h5" "$DIR/out.h5"
done
