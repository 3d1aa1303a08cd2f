#!/usr/bin/env bash
# What the second core can give a benchmark on this machine, against what it gets in-process.
#
#   bench/two_core_ceiling.sh BINARY ONE_THREAD_FILTER TWO_THREAD_FILTER [ROUNDS]
#   e.g. bench/two_core_ceiling.sh build/bench/bench_particles \
#          '^tracer/demo/batch/threads:1' '^tracer/demo/batch/threads:2'
#
# Runs the 1-thread benchmark alone, then two copies of it as separate processes at the same
# time (ROUNDS runs each, back to back, so that they overlap throughout), then the 2-thread
# benchmark. Two independent processes share nothing of ours, so their combined speed-up is
# the machine's ceiling for that work (on our 2-core VMs each core runs some 15% slower while
# the other is busy); the in-process speed-up is then reported as a share of that ceiling.
# Times are the benchmarks' real time per iteration, medians over the rounds.
set -euo pipefail
if [[ $# -lt 3 ]]; then
  sed -n '2,6p' "$0" >&2
  exit 2
fi
binary=$1 one=$2 two=$3 rounds=${4:-3}

# Real time per iteration of every benchmark matching $1, one line each, in milliseconds.
times() {
  "$binary" --benchmark_filter="$1" --benchmark_format=csv 2>/dev/null |
    awk -F, 'NR > 1 && $1 !~ /^name/ {
      t = $3; u = $5; gsub(/"/, "", u)
      if (u == "ns") t /= 1e6; else if (u == "us") t /= 1e3; else if (u == "s") t *= 1e3
      print t }'
}
median() { sort -g | awk '{ v[NR] = $1 } END { print v[int((NR + 1) / 2)] }'; }
repeat() { for ((r = 0; r < rounds; ++r)); do times "$1"; done; }

alone=$(repeat "$one" | median)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
repeat "$one" > "$tmp/a" &
repeat "$one" > "$tmp/b"
wait
paired=$(cat "$tmp/a" "$tmp/b" | median)
threads=$(repeat "$two" | median)

awk -v a="$alone" -v p="$paired" -v t="$threads" -v n="$(nproc)" 'BEGIN {
  ceiling = 2 * a / p; speedup = a / t
  printf "cores %d\n1 thread alone       %9.2f ms\n", n, a
  printf "two processes at once %8.2f ms each: ceiling %.2fx\n", p, ceiling
  printf "2 threads in-process  %8.2f ms: speed-up %.2fx = %.0f%% of the ceiling\n", t, speedup, 100 * speedup / ceiling
}'
