#!/usr/bin/env bash
# Fingerprints of every committed preset's results, to show that a change which must not alter
# results (a refactor) did not: for each experiments/*.toml it runs the job through the service,
# then stores the median-regret table `run` printed, every trial's outcome and digest
# (`alicebench trials -o csv`) and the quantile curves of every metric (`curves -o csv`), and
# prints one sha256 per file. Compare two checkouts with `diff` of the printed lists.
#
#   bash bench/preset_identity.sh [BUILD_DIR] [OUT_DIR]      (defaults: build/release, out/identity)
#
# Loopback only: the server binds 127.0.0.1 on a free port and is stopped at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build/release}
out=${2:-out/identity}
cli=$build/client/alicebench
server=$build/server/alicebench-server
rm -rf "$out"
mkdir -p "$out"
for spec in experiments/*.toml; do
  name=$(basename "$spec" .toml)
  dir=$out/$name
  mkdir -p "$dir"
  echo "== $name" >&2
  "$cli" run "$spec" --db "$dir/db" --quiet >"$dir/table.txt"
  "$server" --db "$dir/db" --listen 127.0.0.1:0 --threads 1 >"$dir/server.log" 2>&1 &
  pid=$!
  addr=""
  for _ in $(seq 1 100); do
    addr=$(sed -n 's/^listening on //p' "$dir/server.log")
    [[ -n $addr ]] && break
    sleep 0.1
  done
  if [[ -z $addr ]]; then
    kill "$pid" 2>/dev/null || true
    echo "server did not start for $name: $(cat "$dir/server.log")" >&2
    exit 1
  fi
  job=$("$cli" jobs list --server "$addr" -o json |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["jobs"][0]["name"])')
  "$cli" trials "$job" --server "$addr" -o csv >"$dir/trials.csv"
  for metric in regret_path regret_avg cum_cost state_norm2 state_norminf input_norm2; do
    # A metric a preset does not define (regret_avg when A_t varies) is refused: the refusal
    # itself is fingerprinted, so a change in what is defined shows too.
    "$cli" curves "$job" --server "$addr" --metric "$metric" -o csv >"$dir/curves_$metric.csv" \
      2>&1 || echo "(exit $?)" >>"$dir/curves_$metric.csv"
  done
  kill "$pid"
  wait "$pid" 2>/dev/null || true
  rm -f "$dir/db" "$dir/db-wal" "$dir/db-shm" "$dir/server.log"
done
(cd "$out" && sha256sum */*.txt */*.csv)
