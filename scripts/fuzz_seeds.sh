#!/usr/bin/env bash
# Seed corpora for the fuzz targets from the shared fixtures (read-only) and small
# hand-made inputs. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
F=${SNOWKEY_FIXTURES:-../shared/fixtures}/prophesee
C=fuzz/corpus
mkdir -p $C/{evt3,evt2,dat,csv,npy,detect,blosc,hdf5}
payload() { # file -> bytes after the header
  python3 - "$1" <<'PY'
import sys
b = open(sys.argv[1], 'rb').read()
i = 0
while b[i:i+2] == b'% ':
    i = b.index(b'\n', i) + 1
sys.stdout.buffer.write(b[i:])
PY
}
if [ -f $F/evk3_gen41_evt3.raw ]; then
  # Decoder targets: 3 bytes of parameters (size, split), then words.
  { printf '\x9f\x59\x10'; payload $F/evk3_gen41_evt3.raw | head -c 4096; } > $C/evt3/fixture
  { printf '\x4f\x3b\x10'; payload $F/fx3_gen3_evt2.raw | head -c 4096; } > $C/evt2/fixture
  head -c 4096 $F/evk3_gen41_evt3.raw > $C/detect/evt3
  head -c 4096 $F/fx3_gen3_evt2.raw > $C/detect/evt2
fi
printf 't,x,y,p\n1,2,3,1\n2,3,4,0\n' > $C/csv/basic
printf '\x00x y p t\n1 2 1 0.5\n' > $C/csv/seconds
printf '%% Width 640\n%% Height 480\n\x0c\x08\x01\x00\x00\x00\x05\x40\x00\x10' > $C/detect/dat
printf '\x4f\x3b\x01\x01\x00\x00\x00\x05\x40\x00\x10' > $C/dat/basic
printf 't,x,y,p\n5,1,1,1\n' > $C/detect/csv
printf '\x02\x00\x00\x00\x00\x00\x00\x00\x00\x01\x00\x02\x00\x01' > $C/npy/one_row
# HDF5 and Blosc seeds: small files written by h5py + hdf5plugin (DSEC layout with zstd
# and lz4, EVSnow's root layout), and their stored Blosc chunks. Needs the venv.
PY=.venv/bin/python
if [ -x $PY ]; then
  $PY - "$C" <<'PY'
import sys, struct
import numpy as np, h5py, hdf5plugin
C = sys.argv[1]
rng = np.random.default_rng(1)
n = 3000
t = np.sort(rng.integers(0, 40_000, n)).astype(np.uint32)
x = rng.integers(0, 640, n).astype(np.uint16)
y = rng.integers(0, 480, n).astype(np.uint16)
p = rng.integers(0, 2, n).astype(np.uint8)
ms = np.searchsorted(t, np.arange(0, 41) * 1000).astype(np.uint64)
for cname in ["zstd", "lz4"]:
    path = f"{C}/hdf5/dsec_{cname}.h5"
    with h5py.File(path, "w") as f:
        kw = hdf5plugin.Blosc(cname=cname, clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)
        for k, v in dict(x=x, y=y, t=t, p=p).items():
            f.create_dataset(f"events/{k}", data=v, chunks=(1024,), **kw)
        f.create_dataset("ms_to_idx", data=ms, chunks=(16,), **kw)
        f.create_dataset("t_offset", data=np.int64(1_000_000))
    with h5py.File(path, "r") as f:
        for k in ["x", "t", "p"]:
            d = f[f"events/{k}"]
            _, raw = d.id.read_direct_chunk((0,))
            size = 1024 * d.dtype.itemsize
            open(f"{C}/blosc/{cname}_{k}", "wb").write(struct.pack("<I", size)[:3] + raw)
with h5py.File(f"{C}/hdf5/evsnow.h5", "w") as f:
    for k, v in dict(x=x[:500], y=y[:500], t=t[:500].astype(np.int64), p=p[:500]).items():
        f.create_dataset(k, data=v)
PY
fi
