#!/usr/bin/env bash
# One build (docs/building.md): every crate that `cargo build`, `cargo test`, `cargo bench`
# and maturin's build of the Python package compile must be compiled with ONE feature set,
# or Cargo builds it (and everything above it, the snowkey library included) twice.
# Compares, in the four unit graphs (`--unit-graph` needs a nightly toolchain), the snowkey
# library unit and everything below it, and fails on any difference.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
graph() {
  local name=$1; shift
  cargo +nightly "$@" --unit-graph -Z unstable-options > "$tmp/$name.json"
}
graph build build --release --bin snowkey
graph test test --release --no-run
graph bench bench --no-run
graph wheel rustc --release -p snowkey-python --lib
python3 - "$tmp" <<'PY'
import json, sys
def closure(name):
    """(package, features) of the snowkey library unit and everything it links."""
    g = json.load(open(f"{sys.argv[1]}/{name}.json"))
    units = g["units"]
    roots = [i for i, u in enumerate(units)
             if u["pkg_id"].split("#")[-1].startswith("snowkey@")
             and u["target"]["kind"] == ["lib"] and u["mode"] == "build"]
    assert roots, f"{name}: no snowkey library unit"
    seen, todo = set(), list(roots)
    while todo:
        i = todo.pop()
        if i in seen:
            continue
        seen.add(i)
        todo += [d["index"] for d in units[i]["dependencies"]]
    return {(units[i]["pkg_id"].split("#")[-1], units[i]["mode"],
             ",".join(sorted(units[i]["features"]))) for i in seen}
graphs = {n: closure(n) for n in ("build", "test", "bench", "wheel")}
ref = graphs["build"]
bad = 0
for n, g in graphs.items():
    for pkg, mode, feats in sorted(g ^ ref):
        bad += 1
        side = n if (pkg, mode, feats) in g else "build"
        print(f"{n} vs build: {pkg} ({mode}) features [{feats}] only in `{side}`")
print(f"snowkey library: {len(ref)} units below it; {bad} differences between build, test, bench and the wheel")
sys.exit(1 if bad else 0)
PY
