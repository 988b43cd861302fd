#!/usr/bin/env bash
# make test-cluster: a real one-node SLURM cluster on this machine runs the job script of
# docs/cluster.md (scripts/slurm_generate.sbatch) as a 3-task array, `snowkey merge` joins
# the shards, and the result must equal a single run byte for byte (stats/ aside).
# Installs Debian's slurm-wlm and munge if missing (root: apt-get). Config, state, logs and
# the munge key live in a temporary folder (SLURM_CONF points there); the daemons started
# here are stopped by their PIDs at the end, also on failure. If SLURM cannot start, this
# says why and fails.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
BIN=${SNOWKEY_BIN:-$REPO/target/release/snowkey}
RECIPE=${CLUSTER_RECIPE:-$REPO/tests/data/cluster/recipe.toml}
SHARDS=${CLUSTER_SHARDS:-3}
[ -x "$BIN" ] || { echo "test-cluster: $BIN missing (make build first)"; exit 1; }

fail() { echo "test-cluster: FAILED: $*" >&2; exit 1; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    [ "$(id -u)" = 0 ] || fail "slurm-wlm and munge are not installed and this is not root (apt-get needs root)"
    echo "== installing slurm-wlm and munge (apt, ~1 min)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null \
        || fail "apt-get install slurm-wlm munge failed"
fi
[ "$(id -u)" = 0 ] || fail "the one-node cluster runs its daemons as root (SlurmUser=root); run as root"

T=$(mktemp -d /tmp/snowkey-cluster.XXXXXX)
chmod 755 "$T"
PIDS=()
cleanup() {
    local rc=$?
    for f in "$T/slurmd.pid" "$T/slurmctld.pid" "$T/munge/munged.pid"; do
        if [ -s "$f" ]; then
            local pid; pid=$(cat "$f")
            kill "$pid" 2>/dev/null || true
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -9 "$pid" 2>/dev/null || true
        fi
    done
    if [ $rc -ne 0 ]; then
        echo "== logs (test failed, rc $rc)"
        for l in "$T"/log/*.log "$T"/munge/munged.log; do [ -f "$l" ] && { echo "--- $l"; tail -n 20 "$l"; }; done
        for l in "$T"/out/slurm-*.out; do [ -f "$l" ] && { echo "--- $l"; tail -n 20 "$l"; }; done
    fi
    rm -rf "$T"
    exit $rc
}
trap cleanup EXIT INT TERM

# munge: its own key, socket, pid and log in $T (munged as root with --force).
mkdir -p "$T/munge" "$T/log" "$T/state" "$T/spool" "$T/out"
chmod 700 "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$T/munge/munge.key"
SOCK=$T/munge/munge.socket
munged --force --socket="$SOCK" --key-file="$T/munge/munge.key" --pid-file="$T/munge/munged.pid" \
    --log-file="$T/munge/munged.log" --seed-file="$T/munge/munged.seed" \
    || fail "munged did not start (log: $(tail -n 3 "$T/munge/munged.log" 2>/dev/null))"
munge -n -S "$SOCK" | unmunge -S "$SOCK" >/dev/null || fail "munge -n | unmunge failed"

HOST=$(hostname -s)
MEM=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
CPUS=$(nproc)
export SLURM_CONF=$T/slurm.conf
cat >"$SLURM_CONF" <<CONF
ClusterName=snowkey-test
SlurmctldHost=$HOST
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCK
SlurmUser=root
SlurmdUser=root
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
ReturnToService=2
SlurmctldPort=$((20000 + RANDOM % 10000))
SlurmdPort=$((30000 + RANDOM % 10000))
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/log/slurmctld.log
SlurmdLogFile=$T/log/slurmd.log
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=test Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld || fail "slurmctld did not start: $(tail -n 5 "$T/log/slurmctld.log" 2>/dev/null)"
slurmd || fail "slurmd did not start: $(tail -n 5 "$T/log/slurmd.log" 2>/dev/null)"
for _ in $(seq 60); do
    sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' && break
    sleep 1
done
sinfo -h -o %t | grep -qE '^(idle|mix|alloc)' || fail "the node did not come up: $(sinfo 2>&1 | tail -n 2)"
echo "== SLURM up: $(sinfo -h -o '%P %D %t %c CPUs')"

W=$T/work
mkdir -p "$W"
t0=$(date +%s.%N)
if [ -n "${CLUSTER_SINGLE:-}" ]; then
    # A single run made before (of the same recipe), e.g. to time several shard counts.
    ln -s "$CLUSTER_SINGLE" "$W/single"
else
    echo "== single run of $(basename "$RECIPE")"
    "$BIN" generate "$RECIPE" --out "$W/single" --jobs 1 --no-stats >"$T/out/single.log" 2>&1 \
        || { tail -n 20 "$T/out/single.log"; fail "single run failed"; }
fi
t1=$(date +%s.%N)
echo "== sbatch --array=0-$((SHARDS - 1)) scripts/slurm_generate.sbatch"
RECIPE=$RECIPE OUT=$W/run SNOWKEY=$BIN sbatch --wait --array=0-$((SHARDS - 1)) \
    --output="$T/out/slurm-%A_%a.out" --export=ALL,RECIPE="$RECIPE",OUT="$W/run",SNOWKEY="$BIN" \
    scripts/slurm_generate.sbatch || fail "the job array failed"
t2=$(date +%s.%N)
for i in $(seq 0 $((SHARDS - 1))); do
    grep -h "^shard \|^cache " "$T"/out/slurm-*_"$i".out | sed "s/^/  task $i: /"
done
"$BIN" merge "$W/merged" "$W"/run/shard-* --no-stats
echo "== comparing the merged dataset with the single run"
cmp_tree() { (cd "$1/" && find . -path ./.snowkey -prune -o -type f -print | LC_ALL=C sort); }
diff <(cmp_tree "$W/single") <(cmp_tree "$W/merged") || fail "file lists differ"
n=0
while read -r f; do
    cmp -s "$W/single/$f" "$W/merged/$f" || fail "$f differs"
    n=$((n + 1))
done < <(cmp_tree "$W/single")
links=$(find "$W/merged" -type f -links +1 | wc -l)
printf '== OK: %d files identical; %d hard links; single run %.1f s, %d-task array %.1f s (wall)\n' \
    "$n" "$links" "$(awk "BEGIN {print $t1 - $t0}")" "$SHARDS" "$(awk "BEGIN {print $t2 - $t1}")"
