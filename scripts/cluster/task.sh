#!/usr/bin/env bash
# One task of an array job: runs this task's shard of a binpick job.
#
#   scripts/cluster/task.sh dataset ARGS... --out DIR
#   scripts/cluster/task.sh bench ARGS... --out DIR
#
# The shard i/N comes from, in this order:
#   BINPICK_SHARD=i/N                            set by hand, or by local.sh
#   SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT   a Slurm job array (--array=0-N-1; slurm.sh)
#   JOB_COMPLETION_INDEX and BINPICK_SHARDS=N    a Kubernetes Indexed Job (completions N; k8s_job.yaml)
# dataset: every task writes into DIR itself (one folder on a shared
#   filesystem; binpick writes each file atomically and the last task to finish
#   writes the lists).
# bench: task i writes DIR.shards/i (shard.json and its overlays).
# A task may run again (a scheduler's retry, the job submitted again): a
# dataset task redoes no finished frame, and a bench task whose shard.json
# is there is done at once (bench --resume).
# When every task is done, run scripts/cluster/finish.sh with the same job.
set -euo pipefail
# shellcheck source=scripts/cluster/common.sh
. "$(dirname "$0")/common.sh"
parse_job "$@"

if [ -n "${BINPICK_SHARD:-}" ]; then
  shard=$BINPICK_SHARD
elif [ -n "${SLURM_ARRAY_TASK_ID:-}" ]; then
  [ -n "${SLURM_ARRAY_TASK_COUNT:-}" ] || die "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not (Slurm 18.08 or later sets both)"
  shard=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))/$SLURM_ARRAY_TASK_COUNT
elif [ -n "${JOB_COMPLETION_INDEX:-}" ]; then
  [ -n "${BINPICK_SHARDS:-}" ] || die "JOB_COMPLETION_INDEX is set but BINPICK_SHARDS is not: set it to the Job's completions"
  shard=$JOB_COMPLETION_INDEX/$BINPICK_SHARDS
else
  die "no shard: set BINPICK_SHARD=i/N, or run as a Slurm array or Kubernetes Indexed Job task"
fi
[[ "$shard" =~ ^[0-9]+/[0-9]+$ ]] || die "shard '$shard' is not i/N"

if [ "$KIND" = dataset ]; then
  exec "$B" dataset "${ARGS[@]}" --shard "$shard" --no-progress --out "$OUT"
else
  exec "$B" bench "${ARGS[@]}" --shard "$shard" --resume --no-progress --out "$(shard_dir "${shard%/*}")"
fi
