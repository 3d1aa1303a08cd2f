#!/usr/bin/env bash
# Whole `blobtex export` processes of two builds, alternated: median wall time of ROUNDS runs
# and the peak RSS of the last, for bench_blobs_K at resolution N.
#
#   bench/compare_exports.sh OLD_BLOBTEX NEW_BLOBTEX [ROUNDS]
#   e.g. bench/compare_exports.sh /tmp/old/build/blobtex build/blobtex 5
set -euo pipefail
if [[ $# -lt 2 ]]; then
  sed -n '2,6p' "$0" >&2
  exit 2
fi
old=$1 new=$2 rounds=${3:-5}
bench=$(cd "$(dirname "$0")/../../shared/bench" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# One run: "seconds peak_KiB".
run() {
  local start end
  start=$EPOCHREALTIME
  /usr/bin/time -f '%M' -o "$tmp/rss" "$1" export "$bench/bench_blobs_$2.json" -o "$tmp/out.ply" --quiet --resolution "$3"
  end=$EPOCHREALTIME
  awk -v a="$start" -v b="$end" -v m="$(cat "$tmp/rss")" 'BEGIN { printf "%.4f %d\n", b - a, m }'
}
median() { sort -g | awk '{ v[NR] = $0 } END { print v[int((NR + 1) / 2)] }'; }

printf '%6s %6s %10s %10s %12s %12s\n' K N 'old s' 'new s' 'old MiB' 'new MiB'
for K in 16 64 256; do
  for N in 128 256 512; do
    : > "$tmp/old" && : > "$tmp/new"
    for ((r = 0; r < rounds; ++r)); do
      run "$old" "$K" "$N" >> "$tmp/old"
      run "$new" "$K" "$N" >> "$tmp/new"
    done
    o=$(cut -d' ' -f1 "$tmp/old" | median) n=$(cut -d' ' -f1 "$tmp/new" | median)
    om=$(tail -1 "$tmp/old" | cut -d' ' -f2) nm=$(tail -1 "$tmp/new" | cut -d' ' -f2)
    awk -v K="$K" -v N="$N" -v o="$o" -v n="$n" -v om="$om" -v nm="$nm" \
      'BEGIN { printf "%6d %6d %10.3f %10.3f %12.1f %12.1f\n", K, N, o, n, om / 1024, nm / 1024 }'
  done
done
