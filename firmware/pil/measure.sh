#!/usr/bin/env bash
# Cost and footprint of the controllers on the emulated Cortex-M4F (docs/firmware.md): runs each
# controller kind and switch criterion under processor-in-the-loop and prints one table row per
# run (instructions per step, stack peaks, flash, RAM). Needs qemu-system-arm and the
# thumbv7em-none-eabihf target. Usage, from the repository root:
#   firmware/pil/measure.sh [OUT_DIR]        (default target/pil-cost)
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-target/pil-cost}
mkdir -p "$out"
cargo build --release -p pwlctl-pil --quiet
pil=target/release/pwlctl-pil

# name | scenario | extra arguments
runs=(
  "PID|examples/sine-eq45.toml|--controller pid"
  "MRAC|examples/sine-eq45.toml|--controller mrac"
  "switch, paper (16)|examples/paper/eq43-case1.toml|--as-sampled 10"
  "switch, residual|examples/switching/eq43-case2-residual.toml|--as-sampled 10"
  "switch, identifier|examples/switching/eq45-case1-identifier.toml|--as-sampled 10"
)
table="$out/table.md"
{
  echo "| controller | scenario | samples | instructions min | mean | max | stack (step / config) | flash | static RAM | vs host f32 |"
  echo "|---|---|---|---|---|---|---|---|---|---|"
} > "$table"
i=0
for r in "${runs[@]}"; do
  IFS='|' read -r name file args <<< "$r"
  dir="$out/run$i"
  # shellcheck disable=SC2086
  "$pil" "$file" $args --check --out "$dir" > "$dir.txt"
  python3 - "$name" "$file" "$dir/pil.json" >> "$table" <<'PY'
import json, sys
name, file, path = sys.argv[1:]
d = json.load(open(path))
i, s, f, h = d["instructions"], d["stack"], d["footprint"], d["host_f32"]
same = "identical" if h["mismatches"] == 0 and h["closed_loop_identical"] else f'{h["mismatches"]} differ'
print(f'| {name} | `{file}` | {h["samples"]} | {i["min"]:.0f} | {i["mean"]:.0f} | {i["max"]:.0f} | '
      f'{s["stack_step"]} / {s["stack_config"]} B | {f["text"] + f["rodata"] + f["data"]} B | '
      f'{f["data"] + f["bss"]} B | {same} |')
PY
  i=$((i + 1))
done
cat "$table"
