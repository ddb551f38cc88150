#!/usr/bin/env bash
# The systemd units of deploy/systemd/, checked with systemd's own tools:
#   - `systemd-analyze verify` of the server unit, of an instance of the regression timer and
#     service (alicebench-regress@paper.*) and of a worker (alicebench-worker@1.service), failing on any diagnostic that names our units, not
#     only on its exit code (verify reports a bad value and ignores it with exit 0);
#   - the same with a bindir that does not exist must fail (so the check can fail);
#   - `systemd-analyze calendar` of the timer's OnCalendar=, with the host in another zone
#     (TZ=JST-9): the next elapses are 02:00:00 UTC on consecutive days; and the timer's
#     RandomizedDelaySec= keeps a delayed run inside the UTC day of its trigger, the @daily slot.
#   - the service runs exactly `alicebench regress run --suite %i --slot @daily`.
#
#   systemd_units_test.sh SOURCE_DIR SERVER_BIN CLI_BIN WORKER_BIN
#     renders the templates with deploy/packaging/render_units.cmake (what an install runs) into
#     a temporary directory, with a bindir that links the build's three binaries;
#   systemd_units_test.sh --installed UNIT_DIR BINDIR
#     checks units already installed in UNIT_DIR (tests/deploy/package_test.sh).
set -euo pipefail

fail() {
  echo "systemd_units_test: FAIL: $*" >&2
  exit 1
}
command -v systemd-analyze >/dev/null || fail "systemd-analyze is missing (Debian package systemd, deploy/install-deps.sh)"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# verify_units DIR: systemd-analyze verify on the units of DIR; prints its diagnostics and
# returns non-zero if it failed or said anything about our units.
verify_units() {
  local dir=$1 out rc=0
  out=$(systemd-analyze verify "$dir/alicebench-server.service" \
    "$dir/alicebench-regress@paper.timer" "$dir/alicebench-regress@paper.service" \
    "$dir/alicebench-worker@1.service" 2>&1) || rc=$?
  [ -n "$out" ] && printf '%s\n' "$out" | sed 's/^/  verify: /' >&2
  [ "$rc" -eq 0 ] || return 1
  if printf '%s\n' "$out" | grep -q alicebench; then return 1; fi
  return 0
}

if [ "${1:-}" = --installed ]; then
  [ $# -eq 3 ] || fail "usage: $0 --installed UNIT_DIR BINDIR"
  units=$2
  bindir=$3
  source_dir=""
else
  [ $# -eq 4 ] || fail "usage: $0 SOURCE_DIR SERVER_BIN CLI_BIN WORKER_BIN"
  source_dir=$1
  [ -x "$2" ] || fail "server binary $2 is not executable"
  [ -x "$3" ] || fail "CLI binary $3 is not executable"
  [ -x "$4" ] || fail "worker binary $4 is not executable"
  bindir=$tmp/bin
  units=$tmp/units
  mkdir -p "$bindir"
  ln -s "$(realpath "$2")" "$bindir/alicebench-server"
  ln -s "$(realpath "$3")" "$bindir/alicebench"
  ln -s "$(realpath "$4")" "$bindir/alicebench-worker"
  render() {  # render OUT_DIR BINDIR
    cmake -DAB_SOURCE_DIR="$source_dir" -DAB_UNIT_OUT_DIR="$1" -DALICEBENCH_UNIT_BINDIR="$2" \
      -DALICEBENCH_UNIT_SYSCONFDIR="$tmp/etc" -DALICEBENCH_UNIT_DOCDIR="$source_dir/docs" \
      -P "$source_dir/deploy/packaging/render_units.cmake"
  }
  render "$units" "$bindir"
fi
for f in alicebench-server.service alicebench-regress@.timer alicebench-regress@.service \
  alicebench-worker@.service; do
  [ -f "$units/$f" ] || fail "$units/$f is missing"
done

verify_units "$units" || fail "systemd-analyze verify rejected the units in $units"
echo "systemd_units_test: verify: alicebench-server.service, alicebench-regress@paper.{timer,service}, alicebench-worker@1.service clean"

if [ -n "$source_dir" ]; then
  render "$tmp/broken" /nonexistent/bin
  if verify_units "$tmp/broken" 2>/dev/null; then
    fail "systemd-analyze verify accepted units whose ExecStart= binaries do not exist"
  fi
  echo "systemd_units_test: verify: refuses the same units with a missing bindir (the check can fail)"
fi

# The worker's command line: the server, CA and token come from its environment (the token
# never on a command line), the instance names it.
worker_line=$(sed -n 's/^ExecStart=//p' "$units/alicebench-worker@.service")
[ "$worker_line" = "$bindir/alicebench-worker --threads \${ALICEBENCH_WORKER_THREADS} --worker-id %H-%i" ] ||
  fail "alicebench-worker@.service runs '$worker_line'"

# The service's command line, word for word (the slot logic is the client's: --slot @daily).
exec_line=$(sed -n 's/^ExecStart=//p' "$units/alicebench-regress@.service")
[ "$exec_line" = "$bindir/alicebench regress run --suite %i --slot @daily" ] ||
  fail "alicebench-regress@.service runs '$exec_line'"

timer=$units/alicebench-regress@.timer
on_calendar=$(sed -n 's/^OnCalendar=//p' "$timer")
[ -n "$on_calendar" ] || fail "$timer has no OnCalendar="
grep -qx 'Persistent=true' "$timer" || fail "$timer lacks Persistent=true (missed runs)"
# A host in UTC+9: the expression itself must pin UTC, or the "(in UTC)" lines show 17:00.
cal=$(TZ=JST-9 systemd-analyze calendar --iterations=3 "$on_calendar") ||
  fail "systemd-analyze calendar '$on_calendar' failed"
mapfile -t elapses < <(printf '%s\n' "$cal" | sed -n 's/^ *(in UTC): //p')
[ "${#elapses[@]}" -eq 3 ] || fail "expected 3 elapses of '$on_calendar', got: $cal"
prev=""
for e in "${elapses[@]}"; do
  [[ $e =~ ^[A-Z][a-z][a-z]\ ([0-9]{4}-[0-9]{2}-[0-9]{2})\ 02:00:00\ UTC$ ]] ||
    fail "'$on_calendar' elapses at '$e', not 02:00:00 UTC"
  day=${BASH_REMATCH[1]}
  if [ -n "$prev" ]; then
    [ "$(date -u -d "$prev + 1 day" +%F)" = "$day" ] || fail "elapses $prev then $day: not daily"
  fi
  prev=$day
done
first=$(date -u -d "${elapses[0]#* }" +%s)
now=$(date -u +%s)
((first > now && first <= now + 86400)) || fail "next elapse ${elapses[0]} is not within a day"
echo "systemd_units_test: calendar: '$on_calendar' elapses ${elapses[*]}"

# RandomizedDelaySec= must leave the delayed run inside the UTC day (the @daily slot) that
# contains its trigger: 02:00 plus the largest delay before 24:00.
delay_spec=$(sed -n 's/^RandomizedDelaySec=//p' "$timer")
[ -n "$delay_spec" ] || fail "$timer has no RandomizedDelaySec="
delay_us=$(systemd-analyze timespan "$delay_spec" | sed -n 's/^ *μs: //p')
[ -n "$delay_us" ] || fail "systemd-analyze timespan '$delay_spec' gave no value"
trigger_s=$((first % 86400))
((trigger_s * 1000000 + delay_us < 86400 * 1000000)) ||
  fail "RandomizedDelaySec=$delay_spec carries a run triggered at $((trigger_s / 3600)):00 UTC past midnight"
echo "systemd_units_test: RandomizedDelaySec=$delay_spec ends before the trigger's UTC day does"
echo "systemd_units_test: ok"
