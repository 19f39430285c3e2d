#!/usr/bin/env bash
# The peer benchmark (bench/peers/README.md): pwlctl beside a C loop, numpy, SciPy solve_ivp,
# python-control and a high-accuracy reference on the scenario of bench/peers/peers.toml.
#
#   bash bench/peers/run.sh           the full run (a few minutes on an idle 2-core machine)
#   bash bench/peers/run.sh --quick   a smoke run: few repeats, 20 plants (under 2 minutes once
#                                     the Python packages are installed)
#
# Creates target/peers-venv (numpy, scipy, control from PyPI if missing), builds the C program
# and pwlctl, runs everything one after another, prints one table and the ratios of issue 9,
# and exits non-zero if a peer's MSE is further from its yardstick than its semantics explains.
# Results: target/peers/results.jsonl. The long-horizon runs (1e7 and 1e8 samples): bench/peers/long.sh.
set -euo pipefail
# No __pycache__ in the source tree.
export PYTHONDONTWRITEBYTECODE=1

quick=0
case "${1:-}" in
  "") ;;
  --quick) quick=1 ;;
  *) echo "usage: bash bench/peers/run.sh [--quick]" >&2; exit 2 ;;
esac

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
here="$root/bench/peers"
out=target/peers
mkdir -p "$out"

if [ "$quick" = 1 ]; then
  c_repeats=20; plants=20; np_repeats=1; np_batch_repeats=1; sp_repeats=2; ct_repeats=1
  cli_repeats=3
else
  c_repeats=300; plants=1000; np_repeats=3; np_batch_repeats=3; sp_repeats=7; ct_repeats=5
  cli_repeats=11
fi

# Tolerances: the largest relative difference of a row's MSE (both states) to its yardstick.
tols=(
  # The reference (DOP853, rtol 1e-12) against the figures measured earlier, given to 10
  # significant digits: rounding (5e-10) plus the solver's own error, far below 1e-8.
  --tol reference=1e-8
  # The C loop per stage against the figures measured earlier with the same loop, given to 8
  # digits: rounding only (5e-8 relative); gcc -O2 without -ffast-math keeps the IEEE order.
  --tol c-stage-figures=1e-7
  # Fixed-step RK4 whose regions change inside a step: a step that straddles a boundary is only
  # first-order accurate, O(dt^2) per crossing with dt = 0.01, a few crossings: about 1e-4
  # absolute on x, measured 2e-5 / 6.5e-4 relative on the MSE; bound 2e-3.
  --tol c-stage=2e-3
  # Regions, P_i and r frozen over each 10 ms step: the reference model and P_i switch up to one
  # sample late, a systematic first-order error: measured earlier "about 0.6 %" off at any
  # tolerance; bound 1 %.
  --tol c-frozen=1e-2
  # The same arithmetic as the C loop per stage, vectorised: rounding only. Also bounds the
  # batch's mean MSE against C's on the same seeded plants.
  --tol numpy=1e-12
  # RK45 at rtol 1e-6, atol 1e-9 with every discontinuity located: the global error of an
  # adaptive solver is its local tolerance times a modest factor (10-100): 1e-4.
  --tol scipy=1e-4
  # The same RK45 tolerances without event location: each discontinuity is crossed by step
  # rejection until the local error estimate passes, so the error stays of the order of the
  # tolerance: the same 1e-4.
  --tol python-control=1e-4
  # pwlctl's joint_rk4 and the C loop frozen per sample are the same algorithm; only the order
  # of floating-point operations differs, which a stable loop keeps at rounding level: 1e-12 on
  # the MSE and 1e-12 absolute on every sample of x and x_m (both are of order 1).
  --tol pwlctl=1e-12
  --tol pwlctl-trace=1e-12
  # pwlctl's adaptive solver locates the plant's crossings but switches the reference model
  # and P_i at the samples only: the same first-order lag as "frozen" for those two, measured
  # earlier "about 0.6 %" off at any tolerance; bound 1 %.
  --tol pwlctl-adaptive=1e-2
  # pwlctl's adaptive solver with every region change located: the semantics of the reference,
  # so only the solver's tolerance: the same bound as SciPy's, 1e-4.
  --tol pwlctl-located=1e-4
)

# --- environment -------------------------------------------------------------------------
venv=target/peers-venv
if [ ! -x "$venv/bin/python" ]; then
  echo "creating $venv"
  python3 -m venv "$venv"
fi
py="$root/$venv/bin/python"
if ! "$py" -c "import numpy, scipy, control" 2>/dev/null; then
  echo "installing numpy, scipy, control into $venv"
  "$py" -m pip install --quiet numpy scipy control
fi

echo "building the C loop and pwlctl"
gcc -O2 -Wall -Wextra -o "$out/peers_c" "$here/peers.c" -lm
cargo build --release -p pwlctl --quiet
pw=target/release/pwlctl
scenario=bench/peers/peers.toml
"$pw" validate "$scenario"

# "WALL CPU": median wall and CPU time in seconds of running "$@" `reps` times.
times_of() {
  local reps=$1; shift
  "$py" "$here/timecmd.py" "$reps" "$@"
}

# Attach a row name and label to a peer's JSON line.
tag() {
  "$py" -c 'import json, sys
d = json.loads(sys.stdin.read()); d["row"], d["label"] = sys.argv[1], sys.argv[2]
print(json.dumps(d))' "$1" "$2"
}

# The script's own output folders from an earlier run (possibly of an older pwlctl).
rm -rf "$out"/pwlctl-*
results="$out/results.jsonl"
: > "$results"

echo "C loop (gcc -O2), regions per stage"
"$out/peers_c" --semantics stage --repeats "$c_repeats" --plants "$plants" \
  | tag c-stage "C gcc -O2 RK4" >> "$results"
echo "C loop (gcc -O2), regions frozen per sample"
"$out/peers_c" --semantics frozen --repeats 0 --plants 0 --trace "$out/c_frozen.csv" > /dev/null
"$out/peers_c" --semantics frozen --repeats "$c_repeats" --plants "$plants" \
  | tag c-frozen "C gcc -O2 RK4" >> "$results"

echo "pwlctl run"
run_dir="$out/pwlctl-run"
"$pw" run "$scenario" --out "$run_dir" > /dev/null
read -r start_w start_c <<< "$(times_of "$cli_repeats" "$pw" validate "$scenario")"
read -r run_w run_c <<< "$(times_of "$cli_repeats" "$pw" run "$scenario" --out "$run_dir")"
net_w=$(awk -v a="$run_w" -v b="$start_w" 'BEGIN { printf "%.9f", a - b }')
net_c=$(awk -v a="$run_c" -v b="$start_c" 'BEGIN { printf "%.9f", a - b }')
echo "  run $run_w s wall ($run_c s CPU), validate (process start, parsing, validation)" \
  "$start_w s ($start_c s)"
"$py" "$here/pwlctl_row.py" run "$run_dir/trace.csv" "$out/c_frozen.csv" "$net_w" "$net_c" \
  >> "$results"

echo "pwlctl robustness, $plants plants x 2 variants, 1 and 2 threads"
robust=("$pw" robustness "$scenario" --controller mrac --controller mrac:R=1.0 --plants "$plants")
reps=$([ "$quick" = 1 ] && echo 1 || echo 3)
for threads in 1 2; do
  read -r w c <<< "$(RAYON_NUM_THREADS=$threads times_of "$reps" "${robust[@]}")"
  "$py" "$here/pwlctl_row.py" robustness "$threads" "$plants" "$w" "$c" >> "$results"
done

echo "pwlctl adaptive solver (Dormand-Prince 5(4), rtol 1e-6, atol 1e-9)"
adaptive="$out/peers-adaptive.toml"
sed 's/^solver = "joint_rk4"$/solver = "adaptive"\nrtol = 1e-6\natol = 1e-9/' "$scenario" \
  > "$adaptive"
if ! grep -q '^solver = "adaptive"$' "$adaptive"; then
  echo "could not set the solver in $adaptive" >&2
  exit 1
fi
"$pw" run "$adaptive" --out "$out/pwlctl-adaptive" > /dev/null
# As many plants as the joint rows: a robustness study's start-up and figures (20-25 ms) are
# then a few per cent of the time per simulation; at 100 plants they were 28 % of the located
# row's (valgrind: 346 M instructions fixed, 4.5 M per simulation).
a_plants=$plants
read -r w c <<< "$(RAYON_NUM_THREADS=1 times_of "$reps" "$pw" robustness "$adaptive" \
  --controller mrac --controller mrac:R=1.0 --plants "$a_plants")"
"$py" "$here/pwlctl_row.py" adaptive "$out/pwlctl-adaptive/trace.csv" "$a_plants" "$w" "$c" \
  >> "$results"

echo "pwlctl adaptive solver with every region change located (switching = \"located\")"
# The semantics of the SciPy peer and the reference ("events"): at rtol 1e-6 (SciPy's setting)
# and at 1e-7, the tolerance at which pwlctl is at least as accurate as SciPy at 1e-6 (issue 9's
# ratio is taken at the same or better accuracy).
for lt in 1e-6 1e-7; do
  located="$out/peers-located-$lt.toml"
  la=$(awk -v r="$lt" 'BEGIN { printf "%g", r / 1000 }')
  sed "s/^solver = \"joint_rk4\"\$/solver = \"adaptive\"\nswitching = \"located\"\nrtol = $lt\natol = $la/" \
    "$scenario" > "$located"
  if ! grep -q '^switching = "located"$' "$located"; then
    echo "could not set the solver in $located" >&2
    exit 1
  fi
  "$pw" run "$located" --out "$out/pwlctl-located-$lt" > /dev/null
  read -r w c <<< "$(RAYON_NUM_THREADS=1 times_of "$reps" "$pw" robustness "$located" \
    --controller mrac --controller mrac:R=1.0 --plants "$a_plants")"
  "$py" "$here/pwlctl_row.py" located "$lt" "$out/pwlctl-located-$lt/trace.csv" "$a_plants" \
    "$w" "$c" >> "$results"
done

cd "$here"
echo "numpy"
"$py" peers_numpy.py --repeats "$np_repeats" --plants "$plants" \
  --batch-repeats "$np_batch_repeats" | tag numpy "numpy RK4 (vectorised)" >> "$root/$results"
echo "SciPy solve_ivp"
"$py" peers_scipy.py --repeats "$sp_repeats" \
  | tag scipy "SciPy solve_ivp RK45" >> "$root/$results"
if [ "${PEERS_SKIP_CONTROL:-0}" = 1 ]; then
  echo "python-control skipped (PEERS_SKIP_CONTROL=1)"
else
  echo "python-control"
  "$py" peers_control.py --repeats "$ct_repeats" \
    | tag python-control "python-control nlsys" >> "$root/$results"
fi
echo "high-accuracy reference"
"$py" peers_reference.py | tag reference "reference DOP853 1e-12" >> "$root/$results"
cd "$root"

"$py" "$here/table.py" "$results" "${tols[@]}"
