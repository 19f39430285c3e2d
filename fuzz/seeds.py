#!/usr/bin/env python3
"""Writes the seed inputs of the fuzz targets (run from fuzz/: `python3 seeds.py`).

seeds/scenario/: the repository's example scenarios (the `csv` one is skipped by the target).
seeds/step/: a few closed-loop-like sequences in the byte format of `StepInput` (src/lib.rs):
one header byte (odd = RK4), then per sample four values of 9 bytes, a tag byte and a
little-endian u64 payload; tag 2 means `(payload as i32) * 1e-4`, tag 1 `SPECIALS[payload % 24]`.
"""
import pathlib
import shutil
import struct

here = pathlib.Path(__file__).resolve().parent
scen = here / "seeds" / "scenario"
step = here / "seeds" / "step"
scen.mkdir(parents=True, exist_ok=True)
step.mkdir(parents=True, exist_ok=True)
for f in sorted((here.parent / "examples").rglob("*.toml")):
    shutil.copy(f, scen / f"{f.parent.name}-{f.name}")


def small(v):
    """Tag 2: v rounded to 1e-4 as a two's-complement i32 payload."""
    return struct.pack("<BQ", 2, int(round(v * 1e4)) & 0xFFFFFFFF)


def special(i):
    return struct.pack("<BQ", 1, i)


def write(name, rk4, samples):
    data = bytes([1 if rk4 else 0]) + b"".join(b"".join(s) for s in samples)
    (step / name).write_bytes(data)


# A rise through the threshold x1 = 0.1 with r = 1, dt = 10 ms.
rise = [[small(1.0), small(0.002 * k), small(0.2), small(0.01)] for k in range(80)]
write("rise-rk4", True, rise)
write("rise-euler", False, rise)
# r = 10 (Case 2) with the plant at rest, then a reversal r = -1.
write("case2", True, [[small(10.0), small(0.0), small(0.0), small(0.01)]] * 40
      + [[small(-1.0), small(0.15), small(-0.5), small(0.01)]] * 40)
# Special values: 1e38 (index 9), f32::MAX (11), subnormals (15, 17), NaN (19), inf (20).
write("specials", True, [[special(i % 24), small(0.05), small(0.0), small(0.01)] for i in range(24)]
      + [[small(1.0), special(i % 24), small(0.0), small(0.01)] for i in range(24)]
      + [[small(1.0), small(0.0), small(0.0), special(i % 24)] for i in range(24)])
