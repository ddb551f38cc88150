#!/usr/bin/env bash
# The paper reproduction report's numbers and figures, regenerated from the committed presets:
# installs and builds (deploy/build.sh), starts one server on a loopback port, submits every job
# of docs/reproduction.md through it (a progress line per job), and writes the tables (.txt, .csv)
# and figures (.png) the report quotes to docs/reproduction/ (or to $1).
#
#   bash deploy/reproduce.sh [OUT_DIR]
#
# The jobs: experiments/alice_exp{1,2,3}.toml, dean2018.toml, dean2018_per_trial.toml, the
# ablations in experiments/reproduction/, and dean2018.toml again with each prime seed of
# PRIME_SEEDS (the spread over prime seeds). Every number is a function of the specs, so a second
# run writes the same tables byte for byte. The database (out/reproduction/alicebench.db) keeps
# the jobs: `alicebench-server --db out/reproduction/alicebench.db` serves them afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
cli=build/release/client/alicebench
server_bin=build/release/server/alicebench-server
out=${1:-docs/reproduction}
work=out/reproduction
# Prime seeds of the spread (numpy RandomState seeds, like the authors' 45727): ten, fixed.
PRIME_SEEDS=(1 2 3 4 5 6 7 8 9 10)

mkdir -p "$out" "$work/specs" "$work/figures"
rm -f "$work/alicebench.db" "$work/alicebench.db-wal" "$work/alicebench.db-shm"
"$server_bin" --db "$work/alicebench.db" --listen 127.0.0.1:0 --threads "$(nproc)" \
  >"$work/server.log" 2>&1 &
server_pid=$!
trap 'kill "$server_pid" 2>/dev/null || true; wait "$server_pid" 2>/dev/null || true' EXIT
addr=""
for _ in $(seq 1 100); do
  addr=$(sed -n 's/^listening on //p' "$work/server.log")
  [[ -n $addr ]] && break
  sleep 0.1
done
if [[ -z $addr ]]; then
  echo "reproduce: the server did not start: $(cat "$work/server.log")" >&2
  exit 1
fi
export ALICEBENCH_SERVER=$addr

# The spread's specs: dean2018.toml with its prime seed replaced (the line is checked first, so
# an edit of the preset that moves it fails here instead of silently running the same prime).
grep -q '^seed = 45727 ' experiments/dean2018.toml ||
  { echo "reproduce: experiments/dean2018.toml no longer has its 'seed = 45727' prime line" >&2; exit 1; }
for s in "${PRIME_SEEDS[@]}"; do
  sed -e "s/^seed = 45727 .*/seed = $s/" -e "s/^name = \"dean2018\"/name = \"dean2018_prime_$s\"/" \
    experiments/dean2018.toml >"$work/specs/dean2018_prime_$s.toml"
done

specs=(experiments/alice_exp1.toml experiments/alice_exp2.toml experiments/alice_exp3.toml
  experiments/dean2018.toml experiments/dean2018_per_trial.toml
  experiments/reproduction/exp1_ablations.toml experiments/reproduction/exp1_dean_cost.toml
  experiments/reproduction/exp2_ablations.toml experiments/reproduction/exp3_ablations.toml)
for s in "${PRIME_SEEDS[@]}"; do specs+=("$work/specs/dean2018_prime_$s.toml"); done

declare -A job
i=0
for spec in "${specs[@]}"; do
  i=$((i + 1))
  name=$(basename "$spec" .toml)
  start=$SECONDS
  echo "reproduce: [$i/${#specs[@]}] $name: submitting" >&2
  # --watch: progress on stderr until the job ends; a job that does not succeed stops the script.
  job[$name]=$("$cli" submit "$spec" --watch --label report=reproduction)
  echo "reproduce: [$i/${#specs[@]}] $name: ${job[$name]} done in $((SECONDS - start)) s" >&2
done

# curves NAME METRIC STEPS QUANTILES FILE [ALGORITHMS]
curves() {
  local extra=()
  [[ $# -ge 6 ]] && extra=(--algorithms "$6")
  "$cli" curves "${job[$1]}" --metric "$2" --at "$3" --quantiles "$4" "${extra[@]}" >"$out/$5"
}
# plot NAME FILE [ALGORITHMS] [plot flags...]
plot() {
  local name=$1 file=$2 algorithms=$3
  shift 3
  local extra=()
  [[ -n $algorithms ]] && extra=(--algorithms "$algorithms")
  # plot writes its gnuplot script and data beside the figure: keep those in $work.
  "$cli" plot "${job[$name]}" -o "$work/figures/$file" "${extra[@]}" "$@"
  mv "$work/figures/$file" "$out/$file"
}

iqr=0.25,0.5,0.75
deciles=0.1,0.25,0.5,0.75,0.9
t1=10,50,100,200,500,1000
t2=10,50,100,200

# Experiment 1 and its ablations (Figures 1 and 2).
curves alice_exp1 regret_path $t1 $iqr exp1_regret_path.txt
curves alice_exp1 regret_avg $t1 $iqr exp1_regret_avg.txt
curves alice_exp1 state_norm2 $t1 $deciles exp1_state_norm2.txt
curves alice_exp1 state_norminf $t1 $iqr exp1_state_norminf.txt
plot alice_exp1 exp1.png "" --metric regret_path
plot alice_exp1 exp1_log.png "" --metric regret_path --logx --logy
plot alice_exp1 exp1_norminf.png "" --metric state_norminf
curves exp1_dean_cost regret_avg $t1 $iqr exp1_dean_cost_regret_avg.txt
for arm in deadband gamma alpha lambda t_w; do
  curves exp1_ablations regret_path $t1 $iqr "exp1_${arm}_regret_path.txt" "$arm[*]"
  curves exp1_ablations state_norm2 $t1 $iqr "exp1_${arm}_state_norm2.txt" "$arm[*]"
  plot exp1_ablations "exp1_$arm.png" "$arm[*],optimal" --metric regret_path
done
curves exp1_ablations regret_path $t1 $iqr exp1_break_literal_regret_path.txt break_literal
curves exp1_ablations state_norm2 $t1 $iqr exp1_break_literal_state_norm2.txt break_literal

# Experiment 2 (Figure 3) and its ablations.
curves alice_exp2 regret_path $t2 $iqr exp2_regret_path.txt
curves alice_exp2 state_norm2 $t2 $deciles exp2_state_norm2.txt
plot alice_exp2 exp2.png "" --metric regret_path
plot alice_exp2 exp2_log.png "" --metric regret_path --logy
curves exp2_ablations state_norm2 $t2 $iqr exp2_ablations_state_norm2.txt
plot exp2_ablations exp2_zero.png "*deadband_action=ZERO*" --metric regret_path --logy
plot exp2_ablations exp2_hold.png "*deadband_action=HOLD*" --metric regret_path --logy

# Experiment 3 (Figure 4) and its ablations.
curves alice_exp3 regret_path $t2 $iqr exp3_regret_path.txt
curves alice_exp3 state_norm2 $t2 $deciles exp3_state_norm2.txt
plot alice_exp3 exp3.png "" --metric regret_path --logy
curves exp3_ablations state_norm2 $t2 $deciles exp3_ablations_state_norm2.txt
for arm in deadband lambda t_w; do
  plot exp3_ablations "exp3_$arm.png" "$arm[*]" --metric regret_path --logy
done
"$cli" trials "${job[exp3_ablations]}" -o csv >"$work/exp3_ablations_trials.csv"
"$cli" trials "${job[alice_exp3]}" -o csv >"$work/alice_exp3_trials.csv"

# Dean et al.'s comparison: their prime, per-trial primes, and the spread over prime seeds.
for name in dean2018 dean2018_per_trial; do
  curves $name regret_avg 50,100,200 0.5,0.9 "${name}_regret_avg.txt"
  plot $name "$name.png" "" --metric regret_avg
done
{
  echo "prime_seed,algorithm,median_R_avg_200,q90_R_avg_200"
  for s in 45727 "${PRIME_SEEDS[@]}"; do
    name=dean2018_prime_$s
    [[ $s == 45727 ]] && name=dean2018
    "$cli" curves "${job[$name]}" --metric regret_avg --at 200 --quantiles 0.5,0.9 -o csv |
      awk -F, -v seed="$s" 'NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
        { printf "%s,%s,%s,%s\n", seed, $col["algorithm"], $col["median"], $col["q90"] }'
  done
} >"$out/dean2018_prime_spread.csv"

# Sweep points with the paper's settings are the presets' own Alice, trial for trial (the same
# label stream, noise and parameters): compare their digests.
# The trials CSV's columns, counted from the right: a label with a comma is one quoted field.
digests() {
  "$cli" trials "$1" --algorithm "$2" -o csv |
    awk -F, 'NR > 1 { print $(NF - 8), $(NF - 6), $NF }'
}
same_as() {
  local ref=$1 ref_label=$2 name=$3 point=$4 n
  n=$(digests "${job[$ref]}" "$ref_label" | wc -l)
  if cmp -s <(digests "${job[$ref]}" "$ref_label") <(digests "${job[$name]}" "$point"); then
    echo "$name $point: the $n trials' outcomes and digests equal $ref's $ref_label"
  else
    echo "$name $point: DIFFERS from $ref's $ref_label"
  fi
}
{
  for point in "deadband[deadband_action=ZERO]" "alpha[alpha=0.9]" "t_w[t_w=1]" \
    "lambda[lambda_norm=FROBENIUS,lambda=0.001]"; do
    same_as alice_exp1 alice exp1_ablations "$point"
  done
  for point in "deadband[deadband_action=ZERO,alpha=0.9]" "t_w[t_w=1]" \
    "lambda[lambda_norm=FROBENIUS,lambda=0.001]"; do
    same_as alice_exp3 alice exp3_ablations "$point"
  done
  # The cost convention changes what Alice is charged, not what she does: her state and input
  # quantiles (the columns before the convention's) are the same at every checkpoint.
  for metric in state_norm2 input_norm2; do
    a=$("$cli" curves "${job[alice_exp1]}" --algorithms alice --metric $metric -o csv | cut -d, -f1-9)
    b=$("$cli" curves "${job[exp1_dean_cost]}" --algorithms alice --metric $metric -o csv | cut -d, -f1-9)
    if [[ $a == "$b" ]]; then
      echo "exp1_dean_cost alice: $metric quantiles at every checkpoint equal alice_exp1's alice"
    else
      echo "exp1_dean_cost alice: $metric DIFFERS from alice_exp1's alice"
    fi
  done
} >"$out/identity.txt"
cat "$out/identity.txt" >&2
echo "reproduce: tables and figures in $out/ (jobs in $work/alicebench.db)" >&2
