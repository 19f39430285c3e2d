//! Size check of `pwlctl-core` on a Cortex-M4F: builds the presets' `Switch<f32, 2, 2, 1>`
//! (docs/specs/presets.md: the paper's reference models, PI gains (49), `P_m` (50), R = 1, bounds
//! [-1000, 1000], criterion (16) with eps = 0.01) and runs `Sampled::step` (RK4, dt = 10 ms) in
//! a loop on inputs read with `read_volatile` from a static, writing `u` to a static with
//! `write_volatile`, so the optimiser can remove neither.
#![no_std]
#![no_main]

use core::ptr::{read_volatile, write_volatile};

use cortex_m_rt::entry;
use nalgebra::{Matrix2, RowVector2, Vector2};
use panic_halt as _;
use pwlctl_core::prelude::*;

type Ctl = Switch<f32, 2, 2, 1>;

/// Measurements `(r, x1, x2)`, as a sensor driver would leave them.
static INPUTS: [[f32; 3]; 4] = [
    [1.0, 0.0, 0.0],
    [1.0, 0.05, 0.8],
    [1.0, 0.15, 0.2],
    [-1.0, 0.12, -0.6],
];

/// The control output, as an actuator driver would read it.
static mut U: f32 = 0.0;

/// The presets' switch controller; every constructor returns a `Result`, so a bad
/// configuration is an error value, not a panic.
fn build() -> Result<Ctl, ConfigError> {
    let part = Partition::threshold(0, 0.1)?;
    let am = [
        Matrix2::new(0.0, 1.0, -10.0, -5.0),
        Matrix2::new(0.0, 1.0, -5.0, -5.0),
    ];
    let bm = [Vector2::new(0.0, 2.0); 2];
    let rm = ReferenceModel::try_new(part, am, bm, RefRegionSource::ReferenceState)?;
    let pid = PidSpec::new([
        PidGains::pi(RowVector2::new(20.0, 1.0), RowVector2::new(10.0, 1.0)),
        PidGains::pi(RowVector2::new(15.0, 3.0), RowVector2::new(2.0, 2.0)),
    ]);
    let p = [
        Matrix2::new(3.0, 1.0, 1.0, 1.0),
        Matrix2::new(3.0, 1.0, 1.0, 2.0),
    ];
    let mrac = MracSpec::new(p).with_bounds(-1000.0, 1000.0);
    Switch::try_new(rm, pid, mrac, SwitchSpec::paper())
}

/// One sample, kept out of line so its code can be inspected on its own
/// (`llvm-objdump --disassemble-symbols=...`).
#[inline(never)]
fn control_step(ctl: &mut Sampled<f32, 2, Ctl>, k: usize) -> f32 {
    let s = &INPUTS[k % INPUTS.len()];
    // SAFETY: reading an initialised, aligned static through a shared reference.
    let (r, x1, x2) = unsafe {
        (
            read_volatile(&s[0]),
            read_volatile(&s[1]),
            read_volatile(&s[2]),
        )
    };
    match ctl.step(r, &Vector2::new(x1, x2), 0.01) {
        Ok(out) => out.u,
        // A refused sample (NaN measurement, state outside the partition): hold zero.
        Err(_) => 0.0,
    }
}

#[entry]
fn main() -> ! {
    let Ok(block) = build() else {
        loop {
            core::hint::spin_loop();
        }
    };
    let mut ctl = Sampled::new(block, Method::Rk4);
    let mut k = 0usize;
    loop {
        let u = control_step(&mut ctl, k);
        // SAFETY: single-threaded; the only access to `U` is this raw-pointer write.
        unsafe { write_volatile(&raw mut U, u) };
        k = k.wrapping_add(1);
    }
}
