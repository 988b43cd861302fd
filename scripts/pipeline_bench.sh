#!/usr/bin/env bash
# End-to-end figures of `snowkey generate` (docs/performance.md "End-to-end generation").
#
#   scripts/pipeline_bench.sh rss     peak RSS with a 2 s and a 20 s snow recording (RAW, h5)
#   scripts/pipeline_bench.sh demo    samples/s of the demo recipe, known depth, jobs 1 and 2
#   scripts/pipeline_bench.sh onnx    the same with an ONNX depth model of DPT-like cost
#   scripts/pipeline_bench.sh all     everything above
#
# Everything is written under $WORK (default /tmp/snowkey-pipeline-bench) and deleted at
# the end. SNOWKEY (default target/release/snowkey) is the binary measured; build it first
# (`cargo build --release`). The machine load (uptime) is printed before each measurement.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
SNOWKEY=${SNOWKEY:-$ROOT/target/release/snowkey}
WORK=${WORK:-/tmp/snowkey-pipeline-bench}
FIXTURES=${SNOWKEY_FIXTURES:-$ROOT/../shared/fixtures}
[ -d "$FIXTURES/dsec" ] || FIXTURES=/work/shared/fixtures
PY=${PY:-$ROOT/.venv/bin/python}
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$($PY -c "import onnxruntime,glob,os;print(glob.glob(os.path.dirname(onnxruntime.__file__)+'/capi/libonnxruntime.so.*')[0])" 2>/dev/null || true)}

[ -x "$SNOWKEY" ] || { echo "$SNOWKEY: not built (cargo build --release)" >&2; exit 1; }
mkdir -p "$WORK"
trap 'rm -rf "$WORK"' EXIT

# measure LABEL CMD...: wall time, user time, peak RSS of one command.
measure() {
  local label=$1; shift
  echo "load: $(uptime | sed 's/.*load average/load average/')"
  /usr/bin/time -v "$@" >"$WORK/out.txt" 2>"$WORK/time.txt" || { cat "$WORK/time.txt" >&2; exit 1; }
  local wall user rss
  wall=$(grep 'Elapsed (wall' "$WORK/time.txt" | awk '{print $NF}')
  user=$(grep 'User time' "$WORK/time.txt" | awk '{print $NF}')
  rss=$(grep 'Maximum resident' "$WORK/time.txt" | awk '{print $NF}')
  printf '%-44s wall %8s  user %7ss  peak RSS %6d MB\n' "$label" "$wall" "$user" $((rss / 1024))
  echo "$wall" >"$WORK/last_wall"
}

secs() { awk -F: '{ if (NF == 3) print $1*3600 + $2*60 + $3; else print $1*60 + $2 }' <<<"$1"; }

rss() {
  local d=$WORK/rss
  mkdir -p "$d/seqs"
  for n in zurich_synth_00_a zurich_synth_00_b; do
    ln -sfn "$FIXTURES/dsec/zurich_synth_00_a" "$d/seqs/$n"
  done
  for s in 2 20; do
    "$SNOWKEY" simulate snow --out "$d/snow$s.raw" --width 640 --height 480 \
      --duration-ms $((s * 1000)) --density 20 --seed 1 2>/dev/null
    "$SNOWKEY" convert "$d/snow$s.raw" "$d/snow$s.h5" >/dev/null 2>&1
    for e in raw h5; do
      cat >"$d/r_${s}_$e.toml" <<EOF
version = 1
name = "rss"
seed = 3
[splits.train]
sequences = 2
frames_per_sequence = 2
[splits.test]
sequences = 1
frames_per_sequence = 2
[background]
source = "dsec"
root = "seqs"
[background.sequences]
train = ["zurich_synth_00_a"]
test = ["zurich_synth_00_b"]
[snow]
source = "recordings"
[snow.recordings]
train = [{ path = "snow$s.$e", end_ms = $((s * 500)) }]
test = [{ path = "snow$s.$e", start_ms = $((s * 500)) }]
[augment]
density = { choice = { values = [1, 2] } }
[depth]
source = "dsec-disparity"
EOF
      measure "rss: ${s} s snow recording ($e), 6 samples" \
        "$SNOWKEY" generate "$d/r_${s}_$e.toml" --out "$d/o_${s}_$e" --jobs 2 --no-stats
    done
  done
  rm -rf "$d"
}

# run_demo LABEL RECIPE: jobs 1 and 2 on the demo recipe (scenes cached outside the
# output, rendered once beforehand, so the figures are the per-sample pipeline).
run_demo() {
  local label=$1 recipe=$2 d=$WORK/demo
  mkdir -p "$d"
  local n
  n=$("$SNOWKEY" generate "$recipe" --out "$d/dry" --dry-run | grep -o '[0-9]* samples' | head -1 | awk '{print $1}')
  # Warm-up with known depth: renders the cached synthetic scenes (shared by all runs).
  "$SNOWKEY" generate "$(demo_recipe)" --out "$d/warm" --jobs 2 --no-stats >/dev/null 2>&1
  local w1 w2
  for j in 1 2; do
    rm -rf "$d/o$j"
    measure "$label: $n samples, --jobs $j" \
      "$SNOWKEY" generate "$recipe" --out "$d/o$j" --jobs "$j" --no-stats
    local w
    w=$(secs "$(cat "$WORK/last_wall")")
    printf '  -> %.2f samples/s\n' "$(echo "$n / $w" | bc -l)"
    [ "$j" = 1 ] && w1=$w || w2=$w
  done
  printf '  -> speed-up jobs 1 -> 2: %.2fx\n' "$(echo "$w1 / $w2" | bc -l)"
  diff -r -q -x .snowkey "$d/o1" "$d/o2" >/dev/null && echo "  -> jobs 1 and 2 outputs identical"
  rm -rf "$d"
}

# The demo recipe with its scenes cached in $WORK/scenes (shared by all runs).
demo_recipe() {
  local out=$WORK/demo.toml
  sed -e "s|^\[background.synthetic\]|[background.synthetic]\ncache = \"$WORK/scenes\"|" \
    "$ROOT/recipes/demo.toml" >"$out"
  echo "$out"
}

demo() {
  run_demo "demo, known depth" "$(demo_recipe)"
}

onnx() {
  [ -n "$ORT_DYLIB_PATH" ] || { echo "onnx: no onnxruntime (set ORT_DYLIB_PATH)" >&2; exit 1; }
  "$PY" "$ROOT/py/make_dpt_bench.py" --out "$WORK/dpt_bench.onnx"
  local r=$WORK/demo_onnx.toml
  sed -e "s|^source = \"known\"|source = \"onnx\"\nmodel = \"$WORK/dpt_bench.onnx\"\npreset = \"dpt\"\nthreads = 1|" \
    "$(demo_recipe)" >"$r"
  run_demo "demo, ONNX DPT-like depth" "$r"
}

case "${1:-all}" in
  rss) rss ;;
  demo) demo ;;
  onnx) onnx ;;
  all) rss; demo; onnx ;;
  *) echo "usage: $0 [rss|demo|onnx|all]" >&2; exit 2 ;;
esac
