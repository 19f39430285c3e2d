#!/usr/bin/env bash
# Issue 9's long-horizon targets on the scenario of bench/peers/peers.toml (docs/performance.md):
# a 1e7-sample run with its trace.csv written (t_end = 1e5 s, dt = 0.01 s; about 2.4 GB) and a
# 1e8-sample run with --no-trace (t_end = 1e6 s). Prints a Markdown table of wall time, CPU time
# (user + system) and peak resident memory of each `pwlctl run`, measured with the child's
# resource usage (bench/peers/rusage.py), and the size of the trace written.
#
#   bash bench/peers/long.sh [DIR]    DIR: where the 2.4 GB trace goes (default target/peers/long;
#                                     its file system needs about 3 GB free); removed afterwards
set -euo pipefail
export PYTHONDONTWRITEBYTECODE=1
if [ $# -gt 1 ]; then
  echo "usage: bash bench/peers/long.sh [DIR]" >&2
  exit 2
fi
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
dir="${1:-target/peers/long}"
mkdir -p "$dir"
cargo build --release -p pwlctl --quiet
pw=target/release/pwlctl

echo
echo "| run | samples | wall (s) | CPU (s) | user (s) | system (s) | peak RSS (MB) | trace.csv |"
echo "|---|---|---|---|---|---|---|---|"
for case in "1e5 trace" "1e6 no-trace"; do
  read -r t_end mode <<< "$case"
  scen="$dir/peers-$t_end.toml"
  sed "s/^t_end = .*/t_end = $t_end/" bench/peers/peers.toml > "$scen"
  if ! grep -q "^t_end = $t_end$" "$scen"; then
    echo "could not set t_end in $scen" >&2
    exit 1
  fi
  out="$dir/out-$t_end"
  rm -rf "$out"
  args=(run "$scen" --out "$out")
  [ "$mode" = no-trace ] && args+=(--no-trace)
  read -r wall user sys rss <<< "$(python3 bench/peers/rusage.py "$pw" "${args[@]}")"
  samples=$(awk -v t="$t_end" 'BEGIN { printf "%.0f", t / 0.01 + 1 }')
  size="-"
  if [ -f "$out/trace.csv" ]; then
    size="$(du -h --apparent-size "$out/trace.csv" | cut -f1)"
  fi
  awk -v m="$mode" -v n="$samples" -v w="$wall" -v u="$user" -v s="$sys" -v r="$rss" -v z="$size" \
    'BEGIN { printf "| %s | %d | %.2f | %.2f | %.2f | %.2f | %.1f | %s |\n", m, n, w, u + s, u, s, r / 1024, z }'
  rm -rf "$out"
done
