#!/bin/bash
# alicebench workers as a Slurm job array: each array task is one alicebench-worker that leases
# (algorithm, block) tasks from a running alicebench-server, runs them on the CPUs Slurm gave
# it, and exits once the server has had nothing for it for ALICEBENCH_IDLE_EXIT seconds, so the
# allocation ends by itself when the queue is drained (docs/scale-out.md, "Slurm").
#
#   export ALICEBENCH_SERVER=head-node:7340        # the server, HOST:PORT (required)
#   export ALICEBENCH_CA=/shared/alicebench/ca.pem  # the server's CA (TLS; optional on loopback)
#   export ALICEBENCH_TOKEN_FILE=/shared/alicebench/work.token   # a `work`-role token (a file)
#   sbatch --array=0-15 --cpus-per-task=8 deploy/slurm/alicebench-workers.sbatch
#
# Add `--wait` to sbatch to block until every worker has exited. A worker killed or preempted
# mid-task loses nothing: its leases expire and the server hands the tasks to another worker;
# results are stored once, checked by their digests (docs/scale-out.md, "Guarantees").
#SBATCH --job-name=alicebench-workers
#SBATCH --array=0-1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
# SIGTERM 60 s before the time limit: the worker releases its leases and exits 0.
#SBATCH --signal=TERM@60
set -euo pipefail

: "${ALICEBENCH_SERVER:?set ALICEBENCH_SERVER=HOST:PORT of the alicebench-server}"
worker=${ALICEBENCH_WORKER_BIN:-alicebench-worker}
args=(--server "$ALICEBENCH_SERVER"
      --threads "${SLURM_CPUS_PER_TASK:-1}"
      --exit-when-idle "${ALICEBENCH_IDLE_EXIT:-60}"
      --worker-id "slurm-${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-0}}-${SLURM_ARRAY_TASK_ID:-0}")
[ -n "${ALICEBENCH_CA:-}" ] && args+=(--ca "$ALICEBENCH_CA")
# The token stays in its file: the worker reads ALICEBENCH_TOKEN_FILE itself.

exec srun --ntasks=1 --cpus-per-task="${SLURM_CPUS_PER_TASK:-1}" "$worker" "${args[@]}"
