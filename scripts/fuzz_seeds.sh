#!/usr/bin/env bash
# Seed corpora for the fuzz targets from the shared fixtures (read-only) and small
# hand-made inputs. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
F=${SNOWKEY_FIXTURES:-../shared/fixtures}/prophesee
C=fuzz/corpus
mkdir -p $C/{evt3,evt2,dat,csv,npy,detect}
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
