#!/usr/bin/env bash
# After every task of an array job (task.sh) is done: completes the job.
#
#   scripts/cluster/finish.sh dataset ARGS... --out DIR
#   scripts/cluster/finish.sh bench ARGS... --out DIR
#
# dataset: `binpick dataset ... --resume` on DIR. It redoes nothing that a
#   task finished and writes what a task left undone (a task that was killed,
#   or shards copied together from machines without a shared filesystem), so
#   DIR ends byte-identical to one run of the job.
# bench: `binpick bench --merge DIR.shards/* --out DIR`, which writes what one
#   run of the job writes and stops, writing nothing, if a shard is missing.
#   The job's gates (--min-precision, --min-recall, --min-ar) go to the merge: exit 4
#   when a config is under one.
#   The shard folders are kept; remove DIR.shards once DIR is what you want.
set -euo pipefail
# shellcheck source=scripts/cluster/common.sh
. "$(dirname "$0")/common.sh"
parse_job "$@"

if [ "$KIND" = dataset ]; then
  exec "$B" dataset "${ARGS[@]}" --resume --no-progress --out "$OUT"
else
  shards=$(shard_dir "")
  [ -d "$shards" ] || die "$shards: no shards. Run scripts/cluster/task.sh for each shard first"
  exec "$B" bench --merge "$shards"* "${GATES[@]}" --out "$OUT"
fi
