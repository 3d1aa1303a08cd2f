#!/usr/bin/env bash
# Compares builds of one benchmark on a noisy machine: the binaries run in turn, round after
# round, pinned to one core, and each one's median and range of a counter are printed.
#
#   bench/pinned_ab.sh FILTER COUNTER ROUNDS BINARY...
#   e.g. bench/pinned_ab.sh '^tracer/demo/batch/threads:1/' ns/eval 6 \
#          /tmp/build-old/bench/bench_particles build/bench/bench_particles
#
# On our shared 2-core VMs the speed is per core and drifts: one binary ran 67 ms on one core
# and 81 ms on the other in the same minute. Rounds across both cores then swing by ±20%,
# and a few-percent change is lost in them. One core, builds alternated, medians: the drift
# falls on every build alike. COUNTER is a user counter the benchmark prints (name=value),
# or "time" for its real time per iteration. CORE (default 0) picks the core.
set -euo pipefail
if [[ $# -lt 4 ]]; then
  sed -n '2,6p' "$0" >&2
  exit 2
fi
filter=$1 counter=$2 rounds=$3
shift 3
core=${CORE:-0}

# The counter's value in each matching benchmark's line, one per line.
values() {
  taskset -c "$core" "$1" --benchmark_filter="$filter" 2>&1 | awk -v c="$counter" '
    NF < 6 || ($3 != "ns" && $3 != "us" && $3 != "ms" && $3 != "s") { next }  # result lines only
    {
      if (c == "time") { print $2; next }
      for (i = 1; i <= NF; ++i) if (index($i, c "=") == 1) {
        v = substr($i, length(c) + 2); sub(/[a-zA-Z\/]+$/, "", v); print v
      }
    }'
}

declare -A seen
for ((r = 0; r < rounds; ++r)); do
  for b in "$@"; do seen[$b]+="$(values "$b" | tr '\n' ' ')"; done
done
for b in "$@"; do
  echo "${seen[$b]}" | tr ' ' '\n' | grep -v '^$' | sort -g |
    awk -v b="$b" -v c="$counter" '{ v[NR] = $1 } END {
      if (NR == 0) { printf "%s: no %s\n", b, c; exit }
      printf "%s: %s median %g (%g–%g, %d runs)\n", b, c, v[int((NR + 1) / 2)], v[1], v[NR], NR }'
done
