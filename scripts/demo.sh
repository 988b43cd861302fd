#!/usr/bin/env bash
# The demo: the most complete end-to-end path the toolkit has.
set -euo pipefail
out=${1:-demo-out}
bin=target/release/snowkey
mkdir -p "$out"
"$bin" --version
