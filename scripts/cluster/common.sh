# shellcheck shell=bash
# Sourced by task.sh, finish.sh, local.sh and slurm.sh: the job's kind and
# arguments, split from its --out. A job is `dataset ARGS... --out DIR` or
# `bench ARGS... --out DIR`, the binpick command one machine would run.
B=${BINPICK:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)/build/bench/binpick}

die() {
  echo "$(basename "$0"): $*" >&2
  exit 2
}

# Sets KIND, OUT, ARGS (the arguments without --out) and GATES (a bench
# job's --min-precision / --min-recall / --min-ar, which gate the whole run: the merge
# takes them, the shards do not) from "$@".
parse_job() {
  KIND=${1:-}
  case "$KIND" in
    dataset | bench) shift ;;
    *) die "the job is 'dataset ARGS... --out DIR' or 'bench ARGS... --out DIR', not '${KIND}'" ;;
  esac
  OUT="" ARGS=() GATES=()
  while [ $# -gt 0 ]; do
    case "$KIND $1" in
      "bench --min-precision" | "bench --min-recall" | "bench --min-ar") [ $# -ge 2 ] || die "$1 needs a value"; GATES+=("$1" "$2"); shift 2; continue ;;
      "bench --min-precision="* | "bench --min-recall="* | "bench --min-ar="*) GATES+=("$1"); shift; continue ;;
    esac
    case "$1" in
      --out) [ $# -ge 2 ] || die "--out needs a folder"; OUT=$2; shift 2 ;;
      --out=*) OUT=${1#--out=}; shift ;;
      --shard | --shard=* | --merge | --resume) die "$1 is this script's to set; leave it out of the job" ;;
      *) ARGS+=("$1"); shift ;;
    esac
  done
  [ -n "$OUT" ] || die "the job has no --out DIR"
  [ -x "$B" ] || die "$B not found. Run scripts/build.sh first, or set BINPICK to the binpick binary"
}

# Where bench task i writes its shard: beside OUT, so that OUT stays new for the merge.
shard_dir() { echo "${OUT%/}.shards/$1"; }
