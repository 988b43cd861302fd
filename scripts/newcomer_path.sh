#!/usr/bin/env bash
# The newcomer's path, timed (docs/building.md, issue 20): a fresh clone of REPO (at COMMIT)
# into DIR/snowkey, then `make demo`, then `make test`, as the README says. Writes
# DIR/demo.log and DIR/test.log (every line prefixed with the seconds since the step
# began) and DIR/steps.txt (exit status and wall time of each step, and the total).
#
#   scripts/newcomer_path.sh DIR [REPO [COMMIT]]     (REPO defaults to this repository)
#
# For a "new machine" figure run it first thing on a machine with nothing installed; a
# second run on the same machine finds the Debian packages, pip's cache and the crates
# already there. Nothing else should run meanwhile: both steps are CPU-bound on 2 cores.
set -u
dir=${1:?usage: newcomer_path.sh DIR [REPO [COMMIT]]}
repo=${2:-$(cd "$(dirname "$0")/.." && pwd)}
commit=${3:-}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
git clone -q "$repo" "$dir/snowkey" || exit 1
cd "$dir/snowkey" || exit 1
if [ -n "$commit" ]; then git checkout -q "$commit" || exit 1; fi
git log --oneline -1 > "$dir/steps.txt"
stamp() { perl -pe 'BEGIN { $| = 1; $t0 = time() } print time() - $t0, " "'; }
t0=$SECONDS
for step in demo test; do
  t=$SECONDS
  ( time make "$step" ) 2>&1 | stamp > "$dir/$step.log"
  rc=${PIPESTATUS[0]}
  echo "make $step: exit $rc, $((SECONDS - t)) s" >> "$dir/steps.txt"
  [ "$rc" = 0 ] || break
done
echo "total $((SECONDS - t0)) s" >> "$dir/steps.txt"
cat "$dir/steps.txt"
