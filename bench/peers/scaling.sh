#!/usr/bin/env bash
# How pwlctl's cost grows with the horizon and with the number of plants, on the scenario of
# bench/peers/peers.toml (docs/performance.md). Prints two Markdown tables.
#
#   bash bench/peers/scaling.sh           horizons 40, 400, 4000 s; 10, 100, 1000 plants
#
# Horizon: copies of peers.toml with simulation.t_end changed (target/peers/scaling/), timed with
# `pwlctl run` (minus `pwlctl validate`: process start, parsing and validation) and with
# `pwlctl robustness` on 10 plants x 2 variants, one thread. Plants: `pwlctl robustness` at 40 s
# with 10, 100, 1000 plants x 2 variants, on 1 and 2 threads. Medians of 3 repeats (1 for the
# largest cases) of the wall time and of the CPU time (bench/peers/timecmd.py).
set -euo pipefail
export PYTHONDONTWRITEBYTECODE=1
if [ $# -ne 0 ]; then
  echo "usage: bash bench/peers/scaling.sh" >&2
  exit 2
fi
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
cargo build --release -p pwlctl --quiet
pw=target/release/pwlctl
dir=target/peers/scaling
mkdir -p "$dir"
times_of() { python3 bench/peers/timecmd.py "$@"; }

echo
echo "| t_end (s) | samples | \`run\` net: wall (s) | CPU (s) | CPU per sample (us) |" \
  "robustness 10 x 2, 1 thread: wall (s) | CPU (s) | CPU per simulation (ms) |" \
  "CPU per sample (ns) |"
echo "|---|---|---|---|---|---|---|---|---|"
for t_end in 40 400 4000; do
  f="$dir/peers-$t_end.toml"
  sed "s/^t_end = 40.0$/t_end = $t_end.0/" bench/peers/peers.toml > "$f"
  grep -q "^t_end = $t_end.0$" "$f" || { echo "could not set t_end in $f" >&2; exit 1; }
  reps=$([ "$t_end" = 4000 ] && echo 1 || echo 3)
  read -r sw sc <<< "$(times_of 3 "$pw" validate "$f")"
  read -r rw rc <<< "$(times_of "$reps" "$pw" run "$f" --out "$dir/run-$t_end")"
  read -r bw bc <<< "$(RAYON_NUM_THREADS=1 times_of "$reps" "$pw" robustness "$f" \
    --controller mrac --controller mrac:R=1.0 --plants 10)"
  awk -v t="$t_end" -v sw="$sw" -v sc="$sc" -v rw="$rw" -v rc="$rc" -v bw="$bw" -v bc="$bc" \
    'BEGIN { n = t / 0.01 + 1
      printf "| %d | %d | %.4f | %.4f | %.2f | %.3f | %.3f | %.3f | %.0f |\n", t, n, rw - sw,
        rc - sc, 1e6 * (rc - sc) / n, bw, bc, 1e3 * bc / 20, 1e9 * bc / 20 / n }'
done

echo
echo "| plants | simulations | 1 thread: wall (s) | CPU (s) | sims/s | 2 threads: wall (s) |" \
  "CPU (s) | sims/s | speed-up (wall) |"
echo "|---|---|---|---|---|---|---|---|---|"
for plants in 10 100 1000; do
  reps=$([ "$plants" = 1000 ] && echo 1 || echo 3)
  args=(robustness bench/peers/peers.toml --controller mrac --controller mrac:R=1.0
    --plants "$plants")
  read -r w1 c1 <<< "$(RAYON_NUM_THREADS=1 times_of "$reps" "$pw" "${args[@]}")"
  read -r w2 c2 <<< "$(RAYON_NUM_THREADS=2 times_of "$reps" "$pw" "${args[@]}")"
  awk -v p="$plants" -v w1="$w1" -v c1="$c1" -v w2="$w2" -v c2="$c2" 'BEGIN {
    printf "| %d | %d | %.3f | %.3f | %.0f | %.3f | %.3f | %.0f | %.2f |\n", p, 2 * p, w1, c1,
      2 * p / w1, w2, c2, 2 * p / w2, w1 / w2 }'
done
