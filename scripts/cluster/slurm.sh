#!/usr/bin/env bash
# Submits a binpick job to Slurm as a job array of N tasks (task.sh) and a
# finishing job (finish.sh) that starts once every task has succeeded.
#
#   scripts/cluster/slurm.sh N dataset ARGS... --out DIR [-- SBATCH_OPTION...]
#   scripts/cluster/slurm.sh N bench ARGS... --out DIR [-- SBATCH_OPTION...]
#
# Options after "--" go to both sbatch calls (a partition, an account, a time
# limit). Each task asks for 2 CPUs: binpick's stages use every core they get
# (TBB), so more per task shortens each one. DIR must be on a filesystem every
# node sees, and the binary built where the nodes can run it. Logs go to
# DIR.logs/. If a task fails, submit the same job again: the tasks that
# finished are done at once (task.sh). Not run here: this machine has no Slurm.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
# shellcheck source=scripts/cluster/common.sh
. "$here/common.sh"
n=${1:-}
[[ "$n" =~ ^[1-9][0-9]*$ ]] || die "the first argument is the number of shards, not '${n}'"
shift
job=() extra=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do job+=("$1"); shift; done
[ $# -gt 0 ] && shift && extra=("$@")
parse_job "${job[@]}"
command -v sbatch > /dev/null || die "sbatch not found: run this where Slurm's commands are, or use local.sh"

logs=${OUT%/}.logs
mkdir -p "$logs"
quoted=$(printf ' %q' "${job[@]}")
array=$(sbatch --parsable --array=0-$((n - 1)) --cpus-per-task=2 --job-name="binpick-$KIND" \
  --output="$logs/%a.log" "${extra[@]}" --wrap="$here/task.sh$quoted")
finish=$(sbatch --parsable --dependency="afterok:${array%%;*}" --cpus-per-task=2 --job-name="binpick-$KIND-finish" \
  --output="$logs/finish.log" "${extra[@]}" --wrap="$here/finish.sh$quoted")
echo "submitted array ${array%%;*} ($n tasks) and finish job ${finish%%;*}; logs in $logs"
