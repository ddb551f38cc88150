#!/usr/bin/env bash
# Remote workers placed by a real Slurm (docs/scale-out.md, "Slurm"), on this one machine:
#   1. a single-node Slurm: munged, slurmctld and slurmd as root in the foreground, with a
#      slurm.conf written here (state and spool under a temporary directory, SlurmUser=root,
#      one node with this machine's CPUs, ProctrackType=proctrack/linuxproc, TaskPlugin=task/none
#      so no cgroups are needed), all inside a private network namespace that has only loopback
#      (both daemons bind every address of their ports, and Slurm 22.05 has no setting that keeps
#      slurmctld off the others; in the namespace there are no others);
#   2. an alicebench-server that only leases (--threads 0) on 127.0.0.1, a job submitted to it,
#      and deploy/slurm/alicebench-workers.sbatch run as `sbatch --array=0-1 --wait`: two
#      alicebench-workers that run the job's tasks and exit once idle;
#   3. the same spec run by a second server on its in-process executor: both jobs must have the
#      same trials with the same digests (bit-identical results wherever a task ran).
# It says on stdout whether Slurm could start, and fails (exit 1) if it could not, naming why.
#
#   slurm_test.sh SOURCE_DIR BUILD_DIR       (as root; deploy/test.sh runs it)
set -euo pipefail

say() { echo "slurm_test: $*"; }
fail() {
  echo "slurm_test: FAIL: $*" >&2
  exit 1
}

[ $# -eq 2 ] || fail "usage: $0 SOURCE_DIR BUILD_DIR"
src=$(realpath "$1")
build=$(realpath "$2")
server_bin=$build/server/alicebench-server
cli_bin=$build/client/alicebench
worker_bin=$build/server/alicebench-worker
for b in "$server_bin" "$cli_bin" "$worker_bin"; do
  [ -x "$b" ] || fail "$b is not built"
done

# Step 0: into a network namespace of our own (the daemons' ports are then reachable from
# this namespace only, and cannot clash with anything on the host).
if [ -z "${AB_SLURM_TEST_NETNS:-}" ]; then
  [ "$(id -u)" -eq 0 ] || fail "Slurm could not start: this test must run as root (munged, slurmctld and slurmd run as root here)"
  for c in munged slurmctld slurmd sbatch sinfo; do
    command -v "$c" >/dev/null ||
      fail "Slurm could not start: $c is missing (Debian packages slurm-wlm and munge: deploy/install-deps.sh)"
  done
  command -v unshare >/dev/null || fail "Slurm could not start: unshare (util-linux) is missing"
  if ! err=$(unshare --net true 2>&1); then
    fail "Slurm could not start: no private network namespace for its daemons (unshare --net: $err)"
  fi
  exec unshare --net env AB_SLURM_TEST_NETNS=1 bash "$0" "$@"
fi
ip link set lo up 2>/dev/null || fail "Slurm could not start: cannot bring up loopback in the namespace"
# The daemons resolve their listening address with AI_ADDRCONFIG, which finds no address family
# where loopback is the only address; an address of TEST-NET-1 (RFC 5737, never routed) on lo,
# inside this namespace, gives them IPv4. Nothing outside the namespace can reach it.
ip addr add 192.0.2.1/32 dev lo 2>/dev/null ||
  fail "Slurm could not start: cannot add an address to loopback in the namespace"

tmp=$(mktemp -d /tmp/alicebench-slurm.XXXXXX)
chmod 755 "$tmp"
pids=()
cleanup() {
  local rc=$?
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  [ -S "$tmp/munge.sock" ] && munged --stop --socket="$tmp/munge.sock" >/dev/null 2>&1 || true
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  if [ "$rc" -ne 0 ]; then
    for f in "$tmp"/log/*; do
      [ -s "$f" ] || continue
      echo "--- $f (last 20 lines)" >&2
      tail -n 20 "$f" >&2
    done
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT
mkdir -p "$tmp/state" "$tmp/spool" "$tmp/log"

# munge: a key of our own, its socket in the temporary directory. --force: munged refuses to
# run as root with a root-owned key directory unless forced.
head -c 1024 /dev/urandom >"$tmp/munge.key"
chmod 600 "$tmp/munge.key"
munged --force --key-file="$tmp/munge.key" --socket="$tmp/munge.sock" \
  --pid-file="$tmp/munged.pid" --log-file="$tmp/log/munged.log" --seed-file="$tmp/munged.seed" ||
  fail "Slurm could not start: munged failed (log above)"

host=$(hostname -s)
cpus=$(nproc)
export SLURM_CONF=$tmp/slurm.conf
cat >"$SLURM_CONF" <<EOF
ClusterName=alicebench-test
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$tmp/munge.sock
CredType=cred/munge
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
MpiDefault=none
ReturnToService=2
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=alicebench Nodes=$host Default=YES MaxTime=30 State=UP
EOF
slurmctld -D -f "$SLURM_CONF" >"$tmp/log/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -f "$SLURM_CONF" >"$tmp/log/slurmd.out" 2>&1 &
pids+=($!)

# The node is up when sinfo says idle (bounded: 30 s).
state=""
for _ in $(seq 60); do
  state=$(timeout 5 sinfo -h -N -o %T 2>/dev/null || true)
  [ "$state" = idle ] && break
  sleep 0.5
done
[ "$state" = idle ] ||
  fail "Slurm could not start: node $host is '${state:-not reported}' after 30 s (daemon logs above)"
say "Slurm started: $(slurmctld -V) (slurmctld and slurmd on localhost, one node of $cpus CPUs, private network namespace)"

# start_server NAME THREADS: an alicebench-server on 127.0.0.1:0; sets $addr.
start_server() {
  local name=$1 threads=$2
  "$server_bin" --listen 127.0.0.1:0 --db "$tmp/$name.db" --threads "$threads" \
    >"$tmp/log/$name.out" 2>"$tmp/log/$name.err" &
  pids+=($!)
  addr=""
  for _ in $(seq 100); do
    addr=$(sed -n 's/^listening on //p' "$tmp/log/$name.out")
    [ -n "$addr" ] && return 0
    sleep 0.1
  done
  fail "alicebench-server ($name) did not start in 10 s"
}

# A small job: 2 algorithms x 48 trials of 300 steps, blocks of 16 trials: 6 tasks.
cat >"$tmp/spec.toml" <<'EOF'
name = "slurm-test"
horizon = 300
trials = 48
seed = 1234

[system]
A = [[1.01, 0.01, 0.0],
     [0.01, 1.01, 0.01],
     [0.0,  0.01, 1.01]]
B = [[1.0, 0.0],
     [0.0, 1.0],
     [0.5, 0.5]]

[x0]
value = [0.0, 0.0, 0.0]

[disturbance]
sigma = [1.0, 1.0, 1.0]

[cost]
convention = "DEAN"
eta = 10.0
beta = 1.0

[[algorithms]]
label = "alice"
alice = {}

[[algorithms]]
label = "optimal"
optimal = {}
EOF

start_server leased 0
leased=$addr
job=$("$cli_bin" submit "$tmp/spec.toml" --server "$leased")
say "job $job on a lease-only server at $leased; sbatch --array=0-1 --wait of deploy/slurm/alicebench-workers.sbatch"

start=$(date +%s)
timeout 300 sbatch --array=0-1 --wait --partition=alicebench --output="$tmp/log/worker-%a.log" \
  --export=ALL,ALICEBENCH_SERVER="$leased",ALICEBENCH_WORKER_BIN="$worker_bin",ALICEBENCH_IDLE_EXIT=5 \
  "$src/deploy/slurm/alicebench-workers.sbatch" >"$tmp/log/sbatch.out" 2>&1 ||
  fail "sbatch --wait failed or took more than 300 s ($(cat "$tmp/log/sbatch.out"))"
say "both array tasks ended in $(($(date +%s) - start)) s"

"$cli_bin" jobs wait "$job" --timeout 10 --server "$leased" >"$tmp/log/wait.out" ||
  fail "the job did not succeed: $(cat "$tmp/log/wait.out")"
grep -q SUCCEEDED "$tmp/log/wait.out" || fail "the job is not SUCCEEDED after the workers exited: $(cat "$tmp/log/wait.out")"
for a in 0 1; do
  [ -s "$tmp/log/worker-$a.log" ] || fail "array task $a left no output"
done

# The reference: the same spec on a server's in-process executor.
start_server local 2
local_addr=$addr
ref=$("$cli_bin" submit "$tmp/spec.toml" --server "$local_addr" --watch -q)
digests() {  # digests ADDR JOB: algorithm,trial,outcome,digest per trial, sorted
  "$cli_bin" trials "$2" --server "$1" -o csv |
    /usr/bin/python3 -c 'import csv,sys
rows = list(csv.DictReader(sys.stdin))
for r in sorted(rows, key=lambda r: (r["algorithm"], int(r["trial"]))):
    print(r["algorithm"], r["trial"], r["outcome"], r["digest"])'
}
digests "$leased" "$job" >"$tmp/remote.txt"
digests "$local_addr" "$ref" >"$tmp/local.txt"
n=$(wc -l <"$tmp/remote.txt")
[ "$n" -eq 96 ] || fail "the Slurm-run job has $n trials, expected 96 (2 algorithms x 48)"
diff -u "$tmp/local.txt" "$tmp/remote.txt" >&2 ||
  fail "the Slurm workers' trials differ from the in-process run's (diff above)"
say "PASS: $n trials run by 2 Slurm-placed workers, digests identical to the in-process run"
