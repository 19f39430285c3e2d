//! Processor-in-the-loop firmware for QEMU's `mps2-an386` (a Cortex-M4F): receives a
//! controller configuration over the UART, builds the `pwlctl-core` controller with the core's
//! own validation, then per sample reads `(r, dt, x)` from the UART, calls `Sampled::step` and
//! writes back `u`, the status, the regions and the stage, with the instructions the step took (SysTick under QEMU's
//! `-icount shift=0`, synchronised to tick edges).
//! The protocol is `crates/pil/src/proto.rs` (included below, the same file the host uses).
//!
//! Peripherals, all polled: the CMSDK APB UART0 at `0x4000_4000`, SysTick on the processor
//! clock, semihosting `SYS_EXIT` to end the run. The stack is painted at start-up and scanned
//! after the configuration and at the end, for its peak depth.
#![no_std]
#![no_main]

use core::arch::asm;
use core::hint::black_box;
use core::ptr::{read_volatile, write_volatile};

use cortex_m_rt::entry;
use nalgebra::SVector;
use pwlctl_core::block::{Block, Sampled};
use pwlctl_core::output::Stage;

#[path = "../../../crates/pil/src/proto.rs"]
#[allow(dead_code)]
mod proto;

mod sizes {
    include!(concat!(env!("OUT_DIR"), "/sizes.rs"));
}
use sizes::{H, L, N};

use proto::{Built, Bye, Event, Output, Parser};

/// The kinds this build decodes (cargo features `pid`, `mrac`, `switch`).
const KINDS: u8 = (if cfg!(feature = "pid") {
    1 << proto::kind::PID
} else {
    0
}) | (if cfg!(feature = "mrac") {
    1 << proto::kind::MRAC
} else {
    0
}) | (if cfg!(feature = "switch") {
    1 << proto::kind::SWITCH
} else {
    0
});

// ---------------------------------------------------------------------------------------------
// UART0 (Arm CMSDK APB UART, as QEMU's mps2 models it).

const UART: usize = 0x4000_4000;
const UART_DATA: usize = UART;
const UART_STATE: usize = UART + 0x04;
const UART_CTRL: usize = UART + 0x08;
const UART_BAUDDIV: usize = UART + 0x10;
const STATE_TX_FULL: u32 = 1;
const STATE_RX_FULL: u32 = 2;

fn mmio_read(addr: usize) -> u32 {
    // SAFETY: `addr` is one of the aligned device registers above (UART, SysTick), which QEMU's
    // mps2-an386 maps; a read has no side effect other than the device's own.
    unsafe { read_volatile(addr as *const u32) }
}

fn mmio_write(addr: usize, v: u32) {
    // SAFETY: as in `mmio_read`.
    unsafe { write_volatile(addr as *mut u32, v) }
}

fn uart_init() {
    // The smallest divider the CMSDK UART accepts; QEMU ignores the rate itself.
    mmio_write(UART_BAUDDIV, 16);
    mmio_write(UART_CTRL, 0b11); // TX and RX enabled, no interrupts
}

fn uart_getc() -> u8 {
    while mmio_read(UART_STATE) & STATE_RX_FULL == 0 {}
    (mmio_read(UART_DATA) & 0xFF) as u8
}

fn uart_write(bytes: &[u8]) {
    for &b in bytes {
        while mmio_read(UART_STATE) & STATE_TX_FULL != 0 {}
        mmio_write(UART_DATA, u32::from(b));
    }
}

fn send(kind: u8, payload: &[u8]) {
    let mut buf = [0u8; 64];
    if let Some(n) = proto::write_frame(kind, payload, &mut buf) {
        uart_write(buf.get(..n).unwrap_or(&[]));
    }
}

// ---------------------------------------------------------------------------------------------
// SysTick on the processor clock: a 24-bit down-counter.

const SYST_CSR: usize = 0xE000_E010;
const SYST_RVR: usize = 0xE000_E014;
const SYST_CVR: usize = 0xE000_E018;
const SYST_MASK: u32 = 0x00FF_FFFF;

fn systick_init() {
    mmio_write(SYST_RVR, SYST_MASK);
    mmio_write(SYST_CVR, 0);
    mmio_write(SYST_CSR, 0b101); // enabled, processor clock, no interrupt
}

fn ticks_between(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & SYST_MASK
}

/// Ticks for `2 k` instructions (`subs; bne` per iteration), to convert ticks into
/// instructions under `-icount shift=0` (one instruction per nanosecond of virtual time).
fn calibrate(k: u32) -> u32 {
    let t0 = mmio_read(SYST_CVR);
    spin(k);
    let t1 = mmio_read(SYST_CVR);
    ticks_between(t0, t1)
}

/// Exactly `2 k` instructions (`k >= 1`).
#[inline(always)]
fn spin(k: u32) {
    // SAFETY: a register-only countdown loop; touches no memory and no stack.
    unsafe {
        asm!(
            "2:",
            "subs {0}, {0}, #1",
            "bne 2b",
            inout(reg) k.max(1) => _,
            options(nomem, nostack),
        );
    }
}

/// Waits for the next SysTick decrement and returns the new value (a 3-instruction loop:
/// `ldr; cmp; beq`), so that what follows starts within 3 instructions of a tick edge.
#[inline(always)]
fn tick_edge() -> u32 {
    let v: u32;
    // SAFETY: reads the SysTick current-value register (mapped, aligned) in a loop.
    unsafe {
        asm!(
            "ldr {v0}, [{a}]",
            "2:",
            "ldr {v}, [{a}]",
            "cmp {v}, {v0}",
            "beq 2b",
            a = in(reg) SYST_CVR,
            v0 = out(reg) _,
            v = out(reg) v,
            options(nostack),
        );
    }
    v
}

/// Reads SysTick, then counts the iterations of a 4-instruction loop (`ldr; adds; cmp; beq`)
/// until it decrements: returns `(value read, iterations)`.
#[inline(always)]
fn tick_tail() -> (u32, u32) {
    let (t, n): (u32, u32);
    // SAFETY: reads the SysTick current-value register (mapped, aligned) in a loop.
    unsafe {
        asm!(
            "ldr {t}, [{a}]",
            "movs {n}, #0",
            "2:",
            "ldr {v}, [{a}]",
            "adds {n}, {n}, #1",
            "cmp {v}, {t}",
            "beq 2b",
            a = in(reg) SYST_CVR,
            t = out(reg) t,
            n = out(reg) n,
            v = out(reg) _,
            options(nostack),
        );
    }
    (t, n)
}

/// Instructions between a tick edge and the next edge after `f`, less the tail loop: `f`'s
/// instructions plus a constant (measured once on an empty `f`), to within the 3 + 4
/// instructions of the two polling loops.
#[inline(always)]
fn raw_count<R>(ipt: u32, f: impl FnOnce() -> R) -> (R, u32) {
    let t0 = tick_edge();
    let r = f();
    let (t1, n) = tick_tail();
    let total = (ticks_between(t0, t1) + 1) * ipt;
    (r, total.saturating_sub(4 * n))
}

// ---------------------------------------------------------------------------------------------
// Stack painting.

const PAINT: u32 = 0xC0DE_5AFE;

unsafe extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

fn stack_bounds() -> (usize, usize) {
    // Only the addresses of the linker symbols are taken, never their values.
    (
        &raw const _stack_end as usize,
        &raw const _stack_start as usize,
    )
}

fn sp() -> usize {
    let v: usize;
    // SAFETY: reads the stack pointer into a register.
    unsafe { asm!("mov {}, sp", out(reg) v, options(nomem, nostack, preserves_flags)) };
    v
}

/// Paints the unused stack, from its bottom to 64 bytes below this function's frame.
#[inline(never)]
fn paint() {
    let (bottom, _) = stack_bounds();
    let limit = sp().saturating_sub(64) & !3;
    let mut a = bottom;
    while a < limit {
        // SAFETY: `a` is a word between the stack's bottom (`_stack_end`, above every static)
        // and 64 bytes below the live stack: memory nothing else uses.
        unsafe { write_volatile(a as *mut u32, PAINT) };
        a += 4;
    }
}

/// Peak stack depth since the last `paint` (bytes below the initial stack pointer).
#[inline(never)]
fn stack_peak() -> u32 {
    let (bottom, top) = stack_bounds();
    let mut a = bottom;
    // SAFETY: reads words of the stack region below the live stack pointer's paint limit.
    while a < top && unsafe { read_volatile(a as *const u32) } == PAINT {
        a += 4;
    }
    (top - a) as u32
}

// ---------------------------------------------------------------------------------------------
// Semihosting and panics.

/// `SYS_EXIT` with `ADP_Stopped_ApplicationExit` (QEMU exits 0) or `ADP_Stopped_InternalError`
/// (QEMU exits 1).
fn exit(ok: bool) -> ! {
    let reason: u32 = if ok { 0x2_0026 } else { 0x2_0024 };
    loop {
        // SAFETY: the semihosting call `SYS_EXIT` (0x18) with the reason in r1; under QEMU with
        // `-semihosting` it ends the emulation.
        unsafe {
            asm!("bkpt #0xab", inout("r0") 0x18u32 => _, in("r1") reason, options(nostack));
        }
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    exit(false)
}

/// The instruction counter: SysTick ticks times instructions per tick, synchronised to tick
/// edges, less the measured overhead.
#[derive(Clone, Copy)]
struct Cost {
    /// Instructions per tick (40 on mps2-an386 under `-icount shift=0`).
    ipt: u32,
    /// What `raw_count` returns for an empty closure.
    overhead: u32,
    /// What the counter gives for a known `CHECK_INSTRUCTIONS`-instruction loop.
    check: u32,
}

/// The length of the check loop (instructions).
const CHECK_INSTRUCTIONS: u32 = 2 * 2000;

impl Cost {
    fn calibrate() -> Self {
        const CAL: u32 = 100_000;
        let ticks = calibrate(CAL).max(1);
        let ipt = (2 * CAL + ticks / 2) / ticks;
        let (_, overhead) = raw_count(ipt, || {});
        let (_, raw) = raw_count(ipt, || spin(CHECK_INSTRUCTIONS / 2));
        Self {
            ipt,
            overhead,
            check: raw.saturating_sub(overhead),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The session.

fn f32_at(p: &[u8], i: usize) -> f32 {
    let mut b = [0u8; 4];
    if let Some(s) = p.get(4 * i..4 * i + 4) {
        b.copy_from_slice(s);
    }
    f32::from_le_bytes(b)
}

/// Waits for the next valid frame, answering dropped ones with `T_ERROR`.
fn next_frame(parser: &mut Parser) -> u8 {
    loop {
        match parser.push(uart_getc()) {
            Event::Pending => {}
            Event::Frame(k) => return k,
            Event::BadCrc => send(proto::T_ERROR, &[1]),
            Event::TooLong => send(proto::T_ERROR, &[2]),
        }
    }
}

fn serve<B: Block<f32, N>>(
    mut ctl: Sampled<f32, N, B>,
    parser: &mut Parser,
    stack_config: u32,
    cost: Cost,
) {
    paint();
    let mut steps = 0u32;
    loop {
        match next_frame(parser) {
            proto::H_STEP => {
                let p = parser.payload();
                if p.len() != 4 * (2 + N) {
                    send(proto::T_ERROR, &[4]);
                    continue;
                }
                let r = f32_at(p, 0);
                let dt = f32_at(p, 1);
                let x = SVector::<f32, N>::from_fn(|i, _| f32_at(p, 2 + i));
                let (res, raw) = raw_count(cost.ipt, || {
                    black_box(ctl.step(black_box(r), black_box(&x), black_box(dt)))
                });
                let instructions = raw.saturating_sub(cost.overhead);
                let out = match res {
                    Ok(o) => Output {
                        error: None,
                        region: o.region as u8,
                        ref_region: o.ref_region as u8,
                        stage: o.stage,
                        handover: o.handover,
                        u: o.u,
                        u_pid: o.u_pid_sat,
                        u_mrac: o.u_mrac,
                        criterion: o.criterion,
                        instructions,
                    },
                    Err(e) => Output {
                        error: Some(e),
                        region: 0,
                        ref_region: 0,
                        stage: Stage::Pid,
                        handover: false,
                        u: 0.0,
                        u_pid: 0.0,
                        u_mrac: 0.0,
                        criterion: None,
                        instructions,
                    },
                };
                send(proto::T_OUTPUT, &out.encode());
                steps = steps.wrapping_add(1);
            }
            proto::H_END => break,
            _ => send(proto::T_ERROR, &[3]),
        }
    }
    let (bottom, top) = stack_bounds();
    let bye = Bye {
        stack_step: stack_peak(),
        stack_config,
        stack_size: (top - bottom) as u32,
        steps,
    };
    send(proto::T_BYE, &bye.encode());
}

#[entry]
fn main() -> ! {
    // cortex-m-rt turns a `static mut` declared in the entry function into a `&'static mut`:
    // the frame buffer lives in .bss, not on the stack.
    static mut PARSER: Parser = Parser::new();
    paint();
    uart_init();
    systick_init();
    let cost = Cost::calibrate();
    let mut hello = [0u8; proto::HELLO_LEN];
    hello[0] = proto::VERSION;
    hello[1] = N as u8;
    hello[2] = L as u8;
    hello[3] = H as u8;
    for (i, v) in [cost.ipt, cost.overhead, cost.check, CHECK_INSTRUCTIONS]
        .iter()
        .enumerate()
    {
        hello[4 + 4 * i..8 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    send(proto::T_HELLO, &hello);
    loop {
        if next_frame(PARSER) != proto::H_CONFIG {
            send(proto::T_ERROR, &[3]);
            continue;
        }
        let res = proto::decode_config::<N, L, H>(PARSER.payload(), KINDS);
        let (st, code, detail) = proto::configured_status(res.as_ref().err());
        // The size of the sampled controller (configuration and state) this build steps.
        let size = match &res {
            Ok((Built::Pid(_), _)) => {
                size_of::<Sampled<f32, N, pwlctl_core::pid::Pid<f32, N, L, H>>>()
            }
            Ok((Built::Mrac(_), _)) => {
                size_of::<Sampled<f32, N, pwlctl_core::mrac::Mrac<f32, N, L, H>>>()
            }
            Ok((Built::Switch(_), _)) => {
                size_of::<Sampled<f32, N, pwlctl_core::switch::Switch<f32, N, L, H>>>()
            }
            Err(_) => 0,
        };
        let mut p = [st, code, detail, 0, 0, 0, 0];
        p[3..7].copy_from_slice(&(size as u32).to_le_bytes());
        let stack_config = stack_peak();
        send(proto::T_CONFIGURED, &p);
        match res {
            Ok((Built::Pid(c), m)) => serve(Sampled::new(c, m), PARSER, stack_config, cost),
            Ok((Built::Mrac(c), m)) => serve(Sampled::new(c, m), PARSER, stack_config, cost),
            Ok((Built::Switch(c), m)) => serve(Sampled::new(c, m), PARSER, stack_config, cost),
            Err(_) => continue,
        }
        exit(true);
    }
}
