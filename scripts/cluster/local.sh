#!/usr/bin/env bash
# A binpick job in N shards on this machine: N task.sh processes side by side,
# then finish.sh. What a scheduler does with slurm.sh or k8s_job.yaml, without one.
#
#   scripts/cluster/local.sh N dataset ARGS... --out DIR
#   scripts/cluster/local.sh N bench ARGS... --out DIR
#
# Each task's output goes to DIR.logs/i.log. If a task fails, the job stops
# after the others, names its log and leaves DIR unfinished. Run the same
# command again: the tasks that finished are done at once (task.sh), and
# the others run again before the finish.
set -euo pipefail
here=$(dirname "$0")
# shellcheck source=scripts/cluster/common.sh
. "$here/common.sh"
n=${1:-}
[[ "$n" =~ ^[1-9][0-9]*$ ]] || die "the first argument is the number of shards, not '${n}'"
shift
parse_job "$@"

logs=${OUT%/}.logs
mkdir -p "$logs"
pids=()
for ((i = 0; i < n; ++i)); do
  BINPICK_SHARD=$i/$n "$here/task.sh" "$@" > "$logs/$i.log" 2>&1 &
  pids+=($!)
done
failed=()
for ((i = 0; i < n; ++i)); do
  wait "${pids[$i]}" || failed+=("$logs/$i.log")
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "$(basename "$0"): ${#failed[@]} of $n shards failed; see ${failed[*]}" >&2
  tail -3 "${failed[0]}" >&2
  exit 1
fi
"$here/finish.sh" "$@"
