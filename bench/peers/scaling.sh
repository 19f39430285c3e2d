#!/usr/bin/env bash
# How pwlctl's cost grows with the horizon and with the number of plants, on the scenario of
# bench/peers/peers.toml (docs/performance.md). Prints two Markdown tables.
#
#   bash bench/peers/scaling.sh           horizons 40, 400, 4000 s; 10, 100, 1000 plants
#
# Horizon: copies of peers.toml with simulation.t_end changed (target/peers/scaling/), timed with
# `pwlctl run` (minus `pwlctl validate`, i.e. process start, parsing and validation) and with
# `pwlctl robustness` on 10 plants x 2 variants, one thread. Plants: `pwlctl robustness` at
# 40 s with 10, 100, 1000 plants x 2 variants, on 1 and 2 threads. Wall times are medians of
# 3 repeats (1 for the largest cases).
set -euo pipefail
if [ $# -ne 0 ]; then
  echo "usage: bash bench/peers/scaling.sh" >&2
  exit 2
fi
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
cargo build --release -p pwlctl --quiet
pw=target/release/pwlctl
dir=target/peers/scaling
mkdir -p "$dir"

median_wall() {
  local reps=$1; shift
  local ts=() t0 t1
  for ((i = 0; i < reps; i++)); do
    t0=$(date +%s%N)
    "$@" > /dev/null
    t1=$(date +%s%N)
    ts+=($((t1 - t0)))
  done
  printf '%s\n' "${ts[@]}" | sort -n | awk '{a[NR] = $1} END {
    m = (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2; printf "%.6f\n", m / 1e9 }'
}

echo
echo "| t_end (s) | samples | pwlctl run, net (s) | per sample (us) | robustness 10 plants x 2, 1 thread (s) | per simulation (ms) | per sample (ns) |"
echo "|---|---|---|---|---|---|---|"
for t_end in 40 400 4000; do
  f="$dir/peers-$t_end.toml"
  sed "s/^t_end = 40.0$/t_end = $t_end.0/" bench/peers/peers.toml > "$f"
  grep -q "^t_end = $t_end.0$" "$f" || { echo "could not set t_end in $f" >&2; exit 1; }
  reps=$([ "$t_end" = 4000 ] && echo 1 || echo 3)
  start=$(median_wall 3 "$pw" validate "$f")
  run=$(median_wall "$reps" "$pw" run "$f" --out "$dir/run-$t_end")
  rob=$(RAYON_NUM_THREADS=1 median_wall "$reps" "$pw" robustness "$f" \
    --controller mrac --controller mrac:R=1.0 --plants 10)
  awk -v t="$t_end" -v s="$start" -v r="$run" -v b="$rob" 'BEGIN {
    n = t / 0.01; net = r - s
    printf "| %d | %d | %.4f | %.2f | %.3f | %.3f | %.0f |\n", t, n + 1, net, 1e6 * net / (n + 1),
      b, 1e3 * b / 20, 1e9 * b / 20 / (n + 1) }'
done

echo
echo "| plants | simulations | 1 thread: wall (s) | sims/s | 2 threads: wall (s) | sims/s | speed-up |"
echo "|---|---|---|---|---|---|---|"
for plants in 10 100 1000; do
  reps=$([ "$plants" = 1000 ] && echo 1 || echo 3)
  args=(robustness bench/peers/peers.toml --controller mrac --controller mrac:R=1.0 --plants "$plants")
  w1=$(RAYON_NUM_THREADS=1 median_wall "$reps" "$pw" "${args[@]}")
  w2=$(RAYON_NUM_THREADS=2 median_wall "$reps" "$pw" "${args[@]}")
  awk -v p="$plants" -v a="$w1" -v b="$w2" 'BEGIN {
    printf "| %d | %d | %.3f | %.0f | %.3f | %.0f | %.2f |\n", p, 2 * p, a, 2 * p / a, b, 2 * p / b, a / b }'
done
