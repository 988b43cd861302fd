#!/usr/bin/env bash
# Peak RSS of reading a 1e8-event DSEC-layout file window by window (50 ms windows).
#
#   scripts/dsec_rss.sh            # or: make rss
#   N=100000000 LIMIT_MB=300 FILE=target/dsec_rss/synth_1e8.h5 scripts/dsec_rss.sh
#
# Writes the file once with snowkey's streaming writer (examples/dsec_synth.rs, 1.5 Mev/s,
# ~67 s of events, about 270 MB on disk), then reads it with examples/dsec_readloop.rs
# under /usr/bin/time -v and fails if the peak RSS reaches LIMIT_MB.
set -euo pipefail
cd "$(dirname "$0")/.."
N=${N:-100000000}
LIMIT_MB=${LIMIT_MB:-300}
FILE=${FILE:-target/dsec_rss/synth_1e8.h5}
WINDOW_MS=${WINDOW_MS:-50}
if [ ! -x /usr/bin/time ]; then
  echo "error: /usr/bin/time is missing (apt-get install time, or run make setup)" >&2
  exit 2
fi
cargo build --release --example dsec_synth --example dsec_readloop
mkdir -p "$(dirname "$FILE")"
if [ ! -f "$FILE" ]; then
  echo "writing $FILE ($N events)"
  /usr/bin/time -f "write: %e s wall, %M KB peak RSS" target/release/examples/dsec_synth "$FILE" "$N"
fi
LOG=$(mktemp)
trap 'rm -f "$LOG"' EXIT
/usr/bin/time -v target/release/examples/dsec_readloop "$FILE" "$WINDOW_MS" 2>"$LOG"
KB=$(awk -F: '/Maximum resident set size/ {gsub(/ /, "", $2); print $2}' "$LOG")
WALL=$(awk '/Elapsed \(wall clock\)/ {print $NF}' "$LOG")
MB=$((KB / 1024))
echo "read in ${WINDOW_MS} ms windows: peak RSS ${MB} MB (${KB} KB), wall ${WALL}, limit ${LIMIT_MB} MB"
if [ "$MB" -ge "$LIMIT_MB" ]; then
  echo "error: peak RSS ${MB} MB is not under ${LIMIT_MB} MB" >&2
  exit 1
fi
