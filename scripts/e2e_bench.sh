#!/usr/bin/env bash
# End-to-end figures of issue 12 (docs/performance.md, "End to end: writing and streaming"),
# each a same-run comparison, every command under /usr/bin/time (wall and CPU = user + sys):
#
#  1. `snowkey composite` file to file (~3 M background + snow events in) against the same
#     job in Python: h5py read, a numba compositor (per-pixel presence window + merge +
#     labels: the shape of Algorithm 2, not bit-identical to snowkey's), h5py + hdf5plugin
#     write (Blosc zstd clevel 5, shuffle, chunks 16384: DSEC's setting). Output sizes too.
#  2. `snowkey convert rec.raw rec.h5` (EVT 3.0 -> DSEC h5) on a recording of
#     `snowkey simulate snow --duration-ms $CONVERT_MS` (default 8000: 1.1e8 events).
#  3. `snowkey inspect rec.raw` against expelliarmus reading it into numpy (whole process).
#  4. The DSEC writer alone (examples/compression_table, default compression, 2e7 events).
#
#   scripts/e2e_bench.sh                   # CONVERT_MS=2000 for a quicker run, ROUNDS=5 for more
#
# Needs the venv's python with h5py, hdf5plugin, numba, expelliarmus (py/requirements.txt).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
CONVERT_MS=${CONVERT_MS:-8000}
# Alternating rounds of each comparison (best of them in the table; same-round ratios below).
ROUNDS=${ROUNDS:-2}
cargo build --release --bin snowkey --example dsec_synth --example compression_table
BIN=target/release/snowkey
DIR=$(mktemp -d /tmp/e2e_bench.XXXXXX)
trap 'rm -rf "$DIR"' EXIT
echo "machine: $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"

# timed NAME CMD...: run under /usr/bin/time, print "NAME wall W s, CPU C s".
timed() {
  local name=$1; shift
  /usr/bin/time -f "%e %U %S %M" -o "$DIR/t" "$@" >"$DIR/out.log" 2>&1 || { cat "$DIR/out.log"; exit 1; }
  read -r W U S M <"$DIR/t"
  echo "$name $W $(echo "$U + $S" | bc) $M" >>"$DIR/times"
}
events_of() { "$BIN" inspect "$1" | awk '$1 == "events" {print $2}'; }

# 1. composite
"$PY" - "$DIR/lum.png" <<'PYEOF'
import sys
import numpy as np
from PIL import Image
x = np.arange(640, dtype=np.float64) / 639.0
Image.fromarray(np.tile((x * x * 65535.0 + 0.5).astype(np.uint16), (480, 1))).save(sys.argv[1])
PYEOF
target/release/examples/dsec_synth "$DIR/bg.h5" 2500000 5333333 0 >/dev/null
"$BIN" simulate snow --width 640 --height 480 --duration-ms 470 --density 12 --seed 2 \
  --out "$DIR/snow.h5" >/dev/null 2>&1
cat >"$DIR/pipeline.py" <<'PYEOF'
import sys
import h5py, hdf5plugin, numba, numpy as np

@numba.njit(cache=True)
def composite(bx, by, bt, bp, sx, sy, st, sp, w, m, width, height):
    # A background event is occluded when a snow event hit its pixel within [t - w, t + m]:
    # `latest[pix]` is the latest snow time <= t + m (pointer q runs ahead), so the test is
    # latest >= t - w. The kept background and all snow are merged by time, labelled.
    n = bt.size + st.size
    ox = np.empty(n, np.uint16); oy = np.empty(n, np.uint16)
    ot = np.empty(n, np.int64); op = np.empty(n, np.uint8); ol = np.empty(n, np.uint8)
    latest = np.full(width * height, -(1 << 60), np.int64)
    i = j = k = q = 0
    while i < bt.size or j < st.size:
        if j < st.size and (i >= bt.size or st[j] <= bt[i]):
            ox[k] = sx[j]; oy[k] = sy[j]; ot[k] = st[j]; op[k] = sp[j]; ol[k] = 1
            k += 1; j += 1
        else:
            t = bt[i]
            while q < st.size and st[q] <= t + m:
                latest[sy[q] * width + sx[q]] = st[q]
                q += 1
            if latest[by[i] * width + bx[i]] < t - w:
                ox[k] = bx[i]; oy[k] = by[i]; ot[k] = t; op[k] = bp[i]; ol[k] = 0
                k += 1
            i += 1
    return ox[:k], oy[:k], ot[:k], op[:k], ol[:k]

def read(path):
    with h5py.File(path, "r") as f:
        off = int(f["t_offset"][()])
        return (f["events/x"][:], f["events/y"][:], f["events/t"][:].astype(np.int64) + off,
                f["events/p"][:])

bg, sn = read(sys.argv[1]), read(sys.argv[2])
x, y, t, p, l = composite(*bg, *sn, 500, 10000, 640, 480)
t0 = int(t[0]) if t.size else 0
rel = (t - t0).astype(np.uint32)
blosc = hdf5plugin.Blosc(cname="zstd", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)
with h5py.File(sys.argv[3], "w") as f:
    g = f.create_group("events")
    for name, v in [("x", x), ("y", y), ("t", rel), ("p", p), ("label", l)]:
        g.create_dataset(name, data=v, chunks=(16384,), maxshape=(None,), **blosc)
    ms = np.searchsorted(rel, np.arange(0, int(rel[-1]) // 1000 + 2) * 1000)
    f.create_dataset("ms_to_idx", data=ms.astype(np.uint64), chunks=(4096,), maxshape=(None,), **blosc)
    f.create_dataset("t_offset", data=np.int64(t0))
print(x.size)
PYEOF
# Warm numba's cache once (compile time is not the pipeline's running cost).
"$PY" "$DIR/pipeline.py" "$DIR/bg.h5" "$DIR/snow.h5" "$DIR/py_out.h5" >/dev/null
NIN=$(( $(events_of "$DIR/bg.h5") + $(events_of "$DIR/snow.h5") ))
for round in $(seq 1 "$ROUNDS"); do
  timed "composite_snowkey" "$BIN" composite --background "$DIR/bg.h5" --snow "$DIR/snow.h5" \
    --luminance "$DIR/lum.png" --brightness-value 0.8 --out "$DIR/sk_out.h5"
  timed "composite_python" "$PY" "$DIR/pipeline.py" "$DIR/bg.h5" "$DIR/snow.h5" "$DIR/py_out.h5"
done
SK_BYTES=$(stat -c %s "$DIR/sk_out.h5"); PY_BYTES=$(stat -c %s "$DIR/py_out.h5")
SK_N=$(events_of "$DIR/sk_out.h5"); PY_N=$(events_of "$DIR/py_out.h5")
rm -f "$DIR/bg.h5" "$DIR/snow.h5" "$DIR/sk_out.h5" "$DIR/py_out.h5"

# 2-4. convert, inspect, writer alone on a simulated recording
"$BIN" simulate snow --duration-ms "$CONVERT_MS" --out "$DIR/rec.raw" >/dev/null 2>&1
NREC=$(events_of "$DIR/rec.raw")
for round in $(seq 1 "$ROUNDS"); do
  timed "convert" "$BIN" convert "$DIR/rec.raw" "$DIR/rec.h5"
  timed "inspect_snowkey" "$BIN" inspect "$DIR/rec.raw"
  timed "inspect_expelliarmus" "$PY" -c "import sys; from expelliarmus import Wizard; \
a = Wizard(encoding='evt3').read(sys.argv[1]); print(a.size)" "$DIR/rec.raw"
done
WRITER=$(cd "$DIR" && "$OLDPWD/target/release/examples/compression_table" rec.h5 20000000 zstd:2 | tail -1)

"$PY" - "$DIR/times" "$NIN" "$SK_N" "$PY_N" "$SK_BYTES" "$PY_BYTES" "$NREC" "$CONVERT_MS" "$WRITER" <<'PYEOF'
import sys, collections
rows = collections.defaultdict(list)
for line in open(sys.argv[1]):
    name, wall, cpu, kb = line.split()
    rows[name].append((float(wall), float(cpu), int(kb)))
nin, skn, pyn, skb, pyb, nrec = map(int, sys.argv[2:8])
ms, writer = sys.argv[8], sys.argv[9]
best = {k: (min(w for w, _, _ in v), min(c for _, c, _ in v), max(m for _, _, m in v)) for k, v in rows.items()}
def line(name, n):
    w, c, m = best[name]
    return f"| {name} | {w:.2f} s | {c:.2f} s | {n / w / 1e6:.1f} M/s | {m // 1024} MB |"
print(f"| run (best of {len(rows['convert'])}) | wall | CPU | events/s (wall) | peak RSS |\n|---|---|---|---|---|")
print(line("composite_snowkey", nin)); print(line("composite_python", nin))
print(line("convert", nrec)); print(line("inspect_snowkey", nrec)); print(line("inspect_expelliarmus", nrec))
r = lambda a, b, i: best[b][i] / best[a][i]
print(f"\ncomposite: {nin} events in; snowkey {skn} out, {skb / max(skn, 1):.2f} bytes/event; "
      f"python {pyn} out, {pyb / max(pyn, 1):.2f} bytes/event; file size ratio snowkey/python "
      f"{skb / pyb:.3f}")
pairs = lambda a, b, i: sorted(y[i] / x[i] for x, y in zip(rows[a], rows[b]))
med = lambda v: v[len(v) // 2] if len(v) % 2 else (v[len(v) // 2 - 1] + v[len(v) // 2]) / 2
for a, b in [("composite_snowkey", "composite_python"), ("inspect_snowkey", "inspect_expelliarmus")]:
    v = pairs(a, b, 0)
    print(f"{b} / {a}, wall, per round: {' '.join(f'{x:.1f}' for x in v)} (median {med(v):.1f}x)")
print(f"composite speed-up (same run): {r('composite_snowkey', 'composite_python', 0):.1f}x wall, "
      f"{r('composite_snowkey', 'composite_python', 1):.1f}x CPU")
print(f"convert: {nrec} events (simulate snow --duration-ms {ms}) at "
      f"{nrec / best['convert'][0] / 1e6:.1f} M events/s wall")
print(f"inspect speed-up over expelliarmus (same run): "
      f"{r('inspect_snowkey', 'inspect_expelliarmus', 0):.1f}x wall, "
      f"{r('inspect_snowkey', 'inspect_expelliarmus', 1):.1f}x CPU")
print(f"DSEC writer alone (compression_table, 2e7 events of the recording): {writer}")
PYEOF
