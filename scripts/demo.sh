#!/usr/bin/env bash
# The demo: a complete synthetic DSEC-Snow-like dataset with its stats, from recipes/demo.toml
# (synthetic driving scenes generated in-process by the scene generator, simulated snow).
set -euo pipefail
out=${1:-demo-out}
bin=target/release/snowkey
"$bin" --version
"$bin" validate recipes/demo.toml
echo "== generating the demo dataset in $out: 3 synthetic scenes, 6 simulated snow clips, 12 samples, stats (~1 min on 2 idle cores)"
"$bin" generate recipes/demo.toml --out "$out" --jobs "${JOBS:-2}" --resume
echo "dataset: $out (report: $out/stats/report.html)"
