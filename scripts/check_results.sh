#!/usr/bin/env bash
# Checks that committed results still come from the commands written beside
# them: reruns each result's "Regenerate" command into a scratch folder and
# compares every committed file with the new one, byte for byte.
#
#   scripts/check_results.sh                 the quick ones (about 90 s on 2 cores)
#   scripts/check_results.sh --all           every result with a command (about 80 min)
#   scripts/check_results.sh results/NAME... the named ones
#
# Run after scripts/build.sh. Nothing under results/ is written. Not compared:
# README.md files (written by hand), and the lines of a generated report
# (report.md, sweep.md, noise.md) that hold wall-clock times, since those
# differ on every run. results/perf holds timings only and is never rerun
# here. Floats come from Embree and libm, so another CPU may differ in the
# last bits: a difference there says "look", not "wrong". Exit status: 0
# when every result matches, 1 when one differs, 2 on a usage error.
set -euo pipefail
cd "$(dirname "$0")/.."
B=$PWD/build/bench/binpick
QUICK=(results/frames results/scenes results/sensor_noise results/paper_reproduction)

usage() {  # the header above; exit status $1
  awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
  exit "$1"
}
targets=()
for a in "$@"; do
  case "$a" in
    --all) for d in results/*/; do [ "$d" = results/perf/ ] || targets+=("${d%/}"); done ;;
    -h | --help) usage 0 ;;
    -*) echo "check_results: unknown option $a" >&2; usage 2 >&2 ;;
    *) targets+=("${a%/}") ;;
  esac
done
[ ${#targets[@]} -gt 0 ] || targets=("${QUICK[@]}")
[ -x "$B" ] || { echo "check_results: $B not found. Run scripts/build.sh first" >&2; exit 2; }

# A result folder's documents with a "Regenerate" block: its own, or its
# sub-folders' (results/sensor_noise/NAME/noise.md).
docs_of() {
  local d=$1 f
  for f in "$d"/report.md "$d"/sweep.md "$d"/README.md "$d"/noise.md "$d"/*/noise.md; do
    [ -f "$f" ] && grep -q '^Regenerate' "$f" && echo "$f"
  done
  return 0
}
# The command lines of the first code block after "Regenerate".
commands_of() {
  awk '/^Regenerate/ { want = 1; next } want && /^```/ { if (inside) exit; inside = 1; next } inside' "$1"
}
# A generated report less its wall-clock lines.
untimed() {
  grep -v -E '^\| time per |wall[- ]clock' "$1" || true
}

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
failed=()
for d in "${targets[@]}"; do
  [ -d "$d" ] || { echo "check_results: $d is no folder. Name folders under results/" >&2; exit 2; }
  if [ "$d" = results/perf ]; then
    echo "check_results: results/perf holds timings only, which differ on every run. Rerun its benchmarks as its files say" >&2
    exit 2
  fi
  mapfile -t docs < <(docs_of "$d")
  if [ ${#docs[@]} -eq 0 ]; then
    echo "check_results: $d has no \"Regenerate\" block in report.md, sweep.md, README.md or noise.md" >&2
    failed+=("$d (no command)")
    continue
  fi
  start=$SECONDS
  ok=1
  mkdir -p "$WORK/$d"
  for doc in "${docs[@]}"; do
    while IFS= read -r line; do
      case "$line" in
        "" | scripts/build.sh*) continue ;;
        "bash results/"*/run.sh) cmd=(bash "${line#bash }" "$WORK/$(dirname "${line#bash }")") ;;
        binpick\ * | build/bench/binpick\ *)
          # shellcheck disable=SC2206  # the documented command is plain words
          words=(${line#build/bench/})
          cmd=("$B")
          for w in "${words[@]:1}"; do
            case "$w" in results/*) cmd+=("$WORK/$w") ;; *) cmd+=("$w") ;; esac
          done ;;
        *) echo "check_results: $doc: cannot run \"$line\"" >&2; ok=0; continue ;;
      esac
      if ! "${cmd[@]}" > "$WORK/log" 2>&1; then
        echo "check_results: $doc: \"$line\" failed:" >&2
        tail -5 "$WORK/log" >&2
        ok=0
      fi
    done < <(commands_of "$doc")
  done
  differ=()
  while IFS= read -r f; do
    case "$f" in */README.md | */run.sh) continue ;; esac
    new="$WORK/$f"
    if [ ! -f "$new" ]; then
      differ+=("$f (not written)")
    elif [[ "$f" == *.md || "$f" == */sensor_fit.yaml ]]; then
      # A generated report (and a fitted profile's header) names its own
      # --out: the scratch folder here.
      cmp -s <(untimed "$f") <(untimed "$new" | sed "s|$WORK/||g") || differ+=("$f")
    elif [[ "$f" == */scores.json ]]; then
      # binpick eval's average_time_per_image_s is the run's own wall-clock time.
      cmp -s <(grep -v average_time_per_image_s "$f") <(grep -v average_time_per_image_s "$new") || differ+=("$f")
    else
      cmp -s "$f" "$new" || differ+=("$f")
    fi
  done < <(git ls-files "$d")
  if [ $ok = 1 ] && [ ${#differ[@]} -eq 0 ]; then
    echo "same     $d ($(git ls-files "$d" | wc -l) files, $((SECONDS - start)) s)"
  else
    echo "DIFFERS  $d ($((SECONDS - start)) s)"
    for f in "${differ[@]}"; do echo "         $f"; done
    failed+=("$d")
  fi
done
[ ${#failed[@]} -eq 0 ] || { echo "check_results: ${#failed[@]} of ${#targets[@]} differ: ${failed[*]}" >&2; exit 1; }
