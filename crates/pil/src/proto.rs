//! The processor-in-the-loop wire protocol, shared word for word by the host driver and the
//! firmware (`firmware/pil` includes this file with `#[path]`), so that both ends encode and
//! decode with the same code. `no_std`, no allocation, no panics: only `core`, `nalgebra` and
//! `pwlctl-core`.
//!
//! # Frames
//!
//! ```text
//! 0xA5 | type (u8) | length (u16 LE) | payload (length bytes) | CRC (u16 LE)
//! ```
//!
//! The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection, no
//! final XOR) over the type, the two length bytes and the payload. Numbers are little-endian;
//! reals are IEEE-754 `f32`. A receiver that sees a bad CRC or an over-long frame drops it and
//! resynchronises on the next `0xA5`; the firmware then answers [`T_ERROR`].
//!
//! # Messages
//!
//! Host to target:
//!
//! | type | name | payload |
//! |---|---|---|
//! | `0x01` | [`H_CONFIG`] | the controller configuration ([`encode_config`]) |
//! | `0x02` | [`H_STEP`] | `r`, `dt`, `x[0..n]` (f32 each) |
//! | `0x03` | [`H_END`] | empty: report and exit |
//!
//! Target to host:
//!
//! | type | name | payload |
//! |---|---|---|
//! | `0x81` | [`T_HELLO`] | version, `N`, `L`, `H` (u8 each); instructions per SysTick tick, counter overhead, counted and true length of a check loop (u32 each): 20 bytes |
//! | `0x82` | [`T_CONFIGURED`] | status (0 ok, 1 malformed, 2 refused), code, detail (u8 each), controller size (u32) |
//! | `0x83` | [`T_OUTPUT`] | see [`Output`]: 28 bytes |
//! | `0x84` | [`T_BYE`] | see [`Bye`]: 16 bytes |
//! | `0x8F` | [`T_ERROR`] | code (u8): 1 bad CRC, 2 frame too long, 3 unexpected message, 4 bad length |
//!
//! The session: the target sends `HELLO` once its UART is up; the host sends `CONFIG`, the
//! target answers `CONFIGURED`; then one `STEP` / `OUTPUT` pair per sample; `END` makes the
//! target send `BYE` (stack peaks) and exit through semihosting `SYS_EXIT`.

use nalgebra::{RowSVector, SMatrix, SVector};
use pwlctl_core::block::Method;
use pwlctl_core::limits::CommandLimits;
use pwlctl_core::mrac::{Mrac, MracSpec, ParamSharing};
use pwlctl_core::pid::{AntiWindup, IntegratorPolicy, Pid, PidGains, PidSpec};
use pwlctl_core::refmodel::{RefRegionSource, ReferenceModel};
use pwlctl_core::region::{Partition, Region};
use pwlctl_core::switch::{Criterion, Latch, MracInit, Rls, Switch, SwitchSpec};
use pwlctl_core::{ConfigError, Stage, StepError};

/// Protocol version (in [`T_HELLO`] and the configuration).
pub const VERSION: u8 = 3;
/// First byte of every frame.
pub const SYNC: u8 = 0xA5;
/// Largest payload either end accepts (bytes).
pub const MAX_PAYLOAD: usize = 2048;
/// Bytes of framing around a payload (sync, type, length, CRC).
pub const OVERHEAD: usize = 6;

/// Host: the controller configuration.
pub const H_CONFIG: u8 = 0x01;
/// Host: one sample.
pub const H_STEP: u8 = 0x02;
/// Host: end of the run.
pub const H_END: u8 = 0x03;
/// Target: ready, with its sizes and the counter calibration.
pub const T_HELLO: u8 = 0x81;
/// Size of a [`T_HELLO`] payload.
pub const HELLO_LEN: usize = 20;
/// Target: the configuration was taken or refused.
pub const T_CONFIGURED: u8 = 0x82;
/// Target: the output of one sample.
pub const T_OUTPUT: u8 = 0x83;
/// Target: the final report, sent before the target exits.
pub const T_BYE: u8 = 0x84;
/// Target: a frame was dropped.
pub const T_ERROR: u8 = 0x8F;

/// CRC-16/CCITT-FALSE of `data`, continuing from `crc` (start with `0xFFFF`).
pub fn crc16(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Writes the frame of `(kind, payload)` into `out`; returns its length, or `None` when the
/// payload is too long or `out` too short.
pub fn write_frame(kind: u8, payload: &[u8], out: &mut [u8]) -> Option<usize> {
    let n = payload.len();
    let total = n + OVERHEAD;
    if n > MAX_PAYLOAD || out.len() < total {
        return None;
    }
    let len = u16::try_from(n).ok()?.to_le_bytes();
    let head = [SYNC, kind, len[0], len[1]];
    out.get_mut(..4)?.copy_from_slice(&head);
    out.get_mut(4..4 + n)?.copy_from_slice(payload);
    let crc = crc16(crc16(0xFFFF, &head[1..]), payload).to_le_bytes();
    out.get_mut(4 + n..total)?.copy_from_slice(&crc);
    Some(total)
}

/// What [`Parser::push`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// Nothing complete yet.
    Pending,
    /// A complete, valid frame of this type; its payload is [`Parser::payload`].
    Frame(u8),
    /// A frame with a bad CRC was dropped.
    BadCrc,
    /// A frame announcing more than [`MAX_PAYLOAD`] bytes was dropped.
    TooLong,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ParseState {
    Sync,
    Kind,
    Len0,
    Len1,
    Payload,
    Crc0,
    Crc1,
}

/// A byte-at-a-time frame parser with its own payload buffer (no allocation).
#[derive(Debug, Clone)]
pub struct Parser {
    state: ParseState,
    kind: u8,
    len: usize,
    got: usize,
    crc: u16,
    buf: [u8; MAX_PAYLOAD],
}

impl Default for Parser {
    fn default() -> Self {
        Self::new()
    }
}

impl Parser {
    /// A parser waiting for a sync byte.
    pub const fn new() -> Self {
        Self {
            state: ParseState::Sync,
            kind: 0,
            len: 0,
            got: 0,
            crc: 0,
            buf: [0; MAX_PAYLOAD],
        }
    }

    /// The payload of the last [`Event::Frame`].
    pub fn payload(&self) -> &[u8] {
        self.buf.get(..self.len).unwrap_or(&[])
    }

    /// Feeds one byte.
    pub fn push(&mut self, b: u8) -> Event {
        match self.state {
            ParseState::Sync => {
                if b == SYNC {
                    self.state = ParseState::Kind;
                }
            }
            ParseState::Kind => {
                self.kind = b;
                self.crc = crc16(0xFFFF, &[b]);
                self.state = ParseState::Len0;
            }
            ParseState::Len0 => {
                self.len = usize::from(b);
                self.crc = crc16(self.crc, &[b]);
                self.state = ParseState::Len1;
            }
            ParseState::Len1 => {
                self.len |= usize::from(b) << 8;
                self.crc = crc16(self.crc, &[b]);
                self.got = 0;
                if self.len > MAX_PAYLOAD {
                    self.state = ParseState::Sync;
                    self.len = 0;
                    return Event::TooLong;
                }
                self.state = if self.len == 0 {
                    ParseState::Crc0
                } else {
                    ParseState::Payload
                };
            }
            ParseState::Payload => {
                if let Some(slot) = self.buf.get_mut(self.got) {
                    *slot = b;
                }
                self.got += 1;
                self.crc = crc16(self.crc, &[b]);
                if self.got >= self.len {
                    self.state = ParseState::Crc0;
                }
            }
            ParseState::Crc0 => {
                self.got = usize::from(b);
                self.state = ParseState::Crc1;
            }
            ParseState::Crc1 => {
                self.state = ParseState::Sync;
                let crc = (self.got | (usize::from(b) << 8)) as u16;
                if crc != self.crc {
                    return Event::BadCrc;
                }
                return Event::Frame(self.kind);
            }
        }
        Event::Pending
    }
}

/// Little-endian writer into a byte slice.
#[derive(Debug)]
pub struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
    overflow: bool,
}

impl<'a> Writer<'a> {
    /// A writer at the start of `buf`.
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self {
            buf,
            pos: 0,
            overflow: false,
        }
    }

    /// Appends bytes (sets the overflow flag when they do not fit).
    pub fn bytes(&mut self, b: &[u8]) {
        match self.buf.get_mut(self.pos..self.pos + b.len()) {
            Some(dst) => {
                dst.copy_from_slice(b);
                self.pos += b.len();
            }
            None => self.overflow = true,
        }
    }

    /// Appends a byte.
    pub fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }

    /// Appends a `u32`.
    pub fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    /// Appends an `f32`.
    pub fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }

    /// The bytes written, or `None` after an overflow.
    pub fn finish(self) -> Option<usize> {
        (!self.overflow).then_some(self.pos)
    }
}

/// Little-endian reader over a byte slice.
#[derive(Debug)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn take<const K: usize>(&mut self) -> Result<[u8; K], DecodeError> {
        let s = self
            .buf
            .get(self.pos..self.pos + K)
            .ok_or(DecodeError::Truncated)?;
        let mut a = [0u8; K];
        a.copy_from_slice(s);
        self.pos += K;
        Ok(a)
    }

    /// Reads a byte.
    ///
    /// # Errors
    /// [`DecodeError::Truncated`] at the end of the input.
    pub fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take::<1>()?[0])
    }

    /// Reads a `u32`.
    ///
    /// # Errors
    /// [`DecodeError::Truncated`] at the end of the input.
    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.take::<4>()?))
    }

    /// Reads an `f32`.
    ///
    /// # Errors
    /// [`DecodeError::Truncated`] at the end of the input.
    pub fn f32(&mut self) -> Result<f32, DecodeError> {
        Ok(f32::from_le_bytes(self.take::<4>()?))
    }

    /// Whether every byte was read.
    pub fn at_end(&self) -> bool {
        self.pos == self.buf.len()
    }
}

/// Why a configuration or message could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// The input ended early.
    Truncated,
    /// Bytes were left over.
    Trailing,
    /// The configuration's protocol version is not [`VERSION`].
    Version(u8),
    /// An enumeration tag out of range; the number says which field (see [`field_name`]).
    BadTag(u8),
    /// The configuration's sizes do not fit the firmware: `(n, regions, half-spaces)`.
    Sizes(u8, u8, u8),
    /// The core refused the decoded configuration.
    Config(ConfigError),
    /// The configuration's controller kind is not in this build (see [`kind`]).
    KindNotBuilt(u8),
}

/// Field numbers of [`DecodeError::BadTag`].
pub mod field {
    /// Controller kind.
    pub const KIND: u8 = 1;
    /// Discretisation method.
    pub const METHOD: u8 = 2;
    /// Reference-model region source.
    pub const SOURCE: u8 = 3;
    /// PID integrator policy.
    pub const INTEGRATOR: u8 = 4;
    /// PID anti-windup.
    pub const ANTI_WINDUP: u8 = 5;
    /// MRAC parameter sharing.
    pub const SHARING: u8 = 6;
    /// Switch criterion.
    pub const CRITERION: u8 = 7;
    /// Switch latch.
    pub const LATCH: u8 = 8;
    /// Switch MRAC initialisation.
    pub const MRAC_INIT: u8 = 9;
    /// A boolean.
    pub const BOOL: u8 = 10;
}

/// The name of a [`field`] number.
pub fn field_name(f: u8) -> &'static str {
    match f {
        field::KIND => "controller kind",
        field::METHOD => "method",
        field::SOURCE => "reference-model region source",
        field::INTEGRATOR => "PID integrator policy",
        field::ANTI_WINDUP => "PID anti-windup",
        field::SHARING => "MRAC parameter sharing",
        field::CRITERION => "switch criterion",
        field::LATCH => "switch latch",
        field::MRAC_INIT => "switch MRAC initialisation",
        field::BOOL => "flag",
        _ => "unknown field",
    }
}

/// Controller kind tags of the configuration, and the bits of the `kinds` mask of
/// [`decode_config`].
pub mod kind {
    /// Every kind.
    pub const ALL: u8 = 0b111;
    /// PID.
    pub const PID: u8 = 0;
    /// MRAC.
    pub const MRAC: u8 = 1;
    /// The switch controller.
    pub const SWITCH: u8 = 2;
}

/// A controller decoded from a configuration, in the firmware's capacities.
#[derive(Debug, Clone)]
pub enum Built<const N: usize, const L: usize, const H: usize> {
    /// PID.
    Pid(Pid<f32, N, L, H>),
    /// MRAC.
    Mrac(Mrac<f32, N, L, H>),
    /// The switch controller.
    Switch(Switch<f32, N, L, H>),
}

/// A controller to encode (the host's, any capacities).
#[derive(Debug, Clone, Copy)]
pub enum ToEncode<'a, const N: usize, const L: usize, const H: usize> {
    /// PID.
    Pid(&'a Pid<f32, N, L, H>),
    /// MRAC.
    Mrac(&'a Mrac<f32, N, L, H>),
    /// The switch controller.
    Switch(&'a Switch<f32, N, L, H>),
}

fn method_tag(m: Method) -> u8 {
    match m {
        Method::Euler => 0,
        Method::Rk4 => 1,
    }
}

fn row<const N: usize>(w: &mut Writer<'_>, v: &RowSVector<f32, N>) {
    for x in v.iter() {
        w.f32(*x);
    }
}

fn col<const N: usize>(w: &mut Writer<'_>, v: &SVector<f32, N>) {
    for x in v.iter() {
        w.f32(*x);
    }
}

fn mat<const N: usize>(w: &mut Writer<'_>, m: &SMatrix<f32, N, N>) {
    for r in 0..N {
        for c in 0..N {
            w.f32(m[(r, c)]);
        }
    }
}

fn encode_rm<const N: usize, const L: usize, const H: usize>(
    w: &mut Writer<'_>,
    rm: &ReferenceModel<f32, N, L, H>,
) {
    let part = rm.partition();
    let l = part.count();
    w.u8(l as u8);
    w.u8(match rm.source() {
        RefRegionSource::ReferenceState => 0,
        RefRegionSource::PlantState => 1,
    });
    for reg in part.regions().iter().take(l) {
        w.u8(reg.len() as u8);
        for k in 0..reg.len() {
            for c in 0..N {
                w.f32(reg.rows()[(k, c)]);
            }
            w.f32(reg.rhs()[k]);
        }
    }
    for i in 0..l {
        mat(w, rm.a(i));
        col(w, rm.b(i));
    }
}

fn encode_pid<const N: usize, const L: usize>(
    w: &mut Writer<'_>,
    s: &PidSpec<f32, N, L>,
    l: usize,
) {
    for g in s.gains.iter().take(l) {
        row(w, &g.kp);
        row(w, &g.ki);
        row(w, &g.kd);
    }
    w.f32(s.derivative_filter);
    w.f32(s.u_min);
    w.f32(s.u_max);
    w.u8(match s.integrator {
        IntegratorPolicy::Shared => 0,
        IntegratorPolicy::PerRegion => 1,
        IntegratorPolicy::ResetOnEntry => 2,
    });
    match s.anti_windup {
        AntiWindup::None => w.u8(0),
        AntiWindup::Clamping => w.u8(1),
        AntiWindup::BackCalculation { tracking_time } => {
            w.u8(2);
            w.f32(tracking_time);
        }
    }
}

fn encode_mrac<const N: usize, const L: usize>(
    w: &mut Writer<'_>,
    s: &MracSpec<f32, N, L>,
    l: usize,
) {
    for i in 0..l {
        mat(w, &s.p[i]);
        w.f32(s.gamma_f[i]);
        w.f32(s.gamma_k[i]);
        row(w, &s.f0[i]);
        w.f32(s.k0[i]);
    }
    row(w, &s.f_min);
    row(w, &s.f_max);
    w.f32(s.k_min);
    w.f32(s.k_max);
    w.f32(s.sigma);
    w.f32(s.dead_zone);
    w.u8(match s.sharing {
        ParamSharing::PerRegion => 0,
        ParamSharing::Shared => 1,
    });
    encode_limits(w, &s.limits);
}

/// Command limits (protocol version 3): `u_min`, `u_max`, rate limit, protection flag.
fn encode_limits(w: &mut Writer<'_>, l: &CommandLimits<f32>) {
    w.f32(l.u_min);
    w.f32(l.u_max);
    w.f32(l.rate_limit);
    w.u8(u8::from(l.protect_adaptation));
}

fn decode_limits(r: &mut Reader<'_>) -> Result<CommandLimits<f32>, DecodeError> {
    Ok(CommandLimits {
        u_min: r.f32()?,
        u_max: r.f32()?,
        rate_limit: r.f32()?,
        protect_adaptation: bool_tag(r.u8()?)?,
    })
}

fn encode_switch(w: &mut Writer<'_>, s: &SwitchSpec<f32>) {
    match s.criterion {
        Criterion::Paper {
            eps,
            pinv_zero,
            singular_guard,
        } => {
            w.u8(0);
            w.f32(eps);
            w.u8(u8::from(pinv_zero));
            w.f32(singular_guard);
        }
        Criterion::Identifier {
            eps_id,
            lambda,
            gamma,
            b_min,
            a0,
            b0,
            rls,
        } => {
            w.u8(1);
            for v in [eps_id, lambda, gamma, b_min, a0, b0] {
                w.f32(v);
            }
            match rls {
                None => w.u8(0),
                Some(r) => {
                    w.u8(1);
                    w.f32(r.forgetting);
                    w.f32(r.p0);
                    w.f32(r.p_max);
                }
            }
        }
        Criterion::Residual {
            eps_u,
            eps_rel,
            u_floor,
        } => {
            w.u8(2);
            match eps_u {
                None => {
                    w.u8(0);
                    w.f32(0.0);
                }
                Some(e) => {
                    w.u8(1);
                    w.f32(e);
                }
            }
            w.f32(eps_rel);
            w.f32(u_floor);
        }
    }
    w.u8(match s.latch {
        Latch::Latched => 0,
        Latch::RestartOnEntry => 1,
    });
    w.u8(match s.mrac_init {
        MracInit::Continue => 0,
        MracInit::Zero => 1,
        MracInit::CertaintyEquivalence => 2,
    });
    w.u8(u8::from(s.adapt_in_pid));
    for v in [s.t_min, s.t_hold, s.t_blend, s.t_max] {
        w.f32(v);
    }
    encode_limits(w, &s.limits);
}

/// The largest number of half-spaces of any region of `part` (at least 1): the `H` a firmware
/// build needs.
pub fn halfspaces_needed<const N: usize, const L: usize, const H: usize>(
    part: &Partition<f32, N, L, H>,
) -> usize {
    part.regions()
        .iter()
        .take(part.count())
        .map(Region::len)
        .max()
        .unwrap_or(0)
        .max(1)
}

/// Encodes a controller (its validated configuration, as the core holds it) and the
/// discretisation into `out`; returns the number of bytes, or `None` when `out` is too short.
pub fn encode_config<const N: usize, const L: usize, const H: usize>(
    ctl: ToEncode<'_, N, L, H>,
    method: Method,
    out: &mut [u8],
) -> Option<usize> {
    let mut w = Writer::new(out);
    w.u8(VERSION);
    let (k, rm) = match ctl {
        ToEncode::Pid(c) => (kind::PID, c.reference_model()),
        ToEncode::Mrac(c) => (kind::MRAC, c.reference_model()),
        ToEncode::Switch(c) => (kind::SWITCH, c.reference_model()),
    };
    w.u8(k);
    w.u8(method_tag(method));
    w.u8(N as u8);
    encode_rm(&mut w, rm);
    let l = rm.partition().count();
    match ctl {
        ToEncode::Pid(c) => encode_pid(&mut w, c.spec(), l),
        ToEncode::Mrac(c) => encode_mrac(&mut w, c.law().spec(), l),
        ToEncode::Switch(c) => {
            encode_pid(&mut w, c.pid(), l);
            encode_mrac(&mut w, c.mrac().spec(), l);
            encode_switch(&mut w, c.spec());
        }
    }
    w.finish()
}

fn bool_tag(v: u8) -> Result<bool, DecodeError> {
    match v {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(DecodeError::BadTag(field::BOOL)),
    }
}

fn read_row<const N: usize>(r: &mut Reader<'_>) -> Result<RowSVector<f32, N>, DecodeError> {
    let mut v = RowSVector::<f32, N>::zeros();
    for x in v.iter_mut() {
        *x = r.f32()?;
    }
    Ok(v)
}

fn read_col<const N: usize>(r: &mut Reader<'_>) -> Result<SVector<f32, N>, DecodeError> {
    let mut v = SVector::<f32, N>::zeros();
    for x in v.iter_mut() {
        *x = r.f32()?;
    }
    Ok(v)
}

fn read_mat<const N: usize>(r: &mut Reader<'_>) -> Result<SMatrix<f32, N, N>, DecodeError> {
    let mut m = SMatrix::<f32, N, N>::zeros();
    for i in 0..N {
        for j in 0..N {
            m[(i, j)] = r.f32()?;
        }
    }
    Ok(m)
}

fn decode_rm<const N: usize, const L: usize, const H: usize>(
    r: &mut Reader<'_>,
) -> Result<ReferenceModel<f32, N, L, H>, DecodeError> {
    let l = r.u8()?;
    let source = match r.u8()? {
        0 => RefRegionSource::ReferenceState,
        1 => RefRegionSource::PlantState,
        _ => return Err(DecodeError::BadTag(field::SOURCE)),
    };
    if usize::from(l) > L {
        return Err(DecodeError::Sizes(N as u8, l, 0));
    }
    let mut regions = [Region::<f32, N, H>::whole(); L];
    for slot in regions.iter_mut().take(usize::from(l)) {
        let hs = r.u8()?;
        if usize::from(hs) > H {
            return Err(DecodeError::Sizes(N as u8, l, hs));
        }
        let mut reg = Region::whole();
        for _ in 0..hs {
            let rowv = read_row::<N>(r)?;
            let rhs = r.f32()?;
            reg = reg.with(rowv, rhs).map_err(DecodeError::Config)?;
        }
        *slot = reg;
    }
    let part = Partition::try_new(regions, usize::from(l)).map_err(DecodeError::Config)?;
    let mut a = [SMatrix::<f32, N, N>::zeros(); L];
    let mut b = [SVector::<f32, N>::zeros(); L];
    for i in 0..usize::from(l) {
        a[i] = read_mat(r)?;
        b[i] = read_col(r)?;
    }
    ReferenceModel::try_new(part, a, b, source).map_err(DecodeError::Config)
}

fn decode_pid<const N: usize, const L: usize>(
    r: &mut Reader<'_>,
    l: usize,
) -> Result<PidSpec<f32, N, L>, DecodeError> {
    let mut gains = [PidGains::pi(RowSVector::zeros(), RowSVector::zeros()); L];
    for g in gains.iter_mut().take(l) {
        let kp = read_row(r)?;
        let ki = read_row(r)?;
        let kd = read_row(r)?;
        *g = PidGains::pid(kp, ki, kd);
    }
    let mut s = PidSpec::new(gains);
    s.derivative_filter = r.f32()?;
    s.u_min = r.f32()?;
    s.u_max = r.f32()?;
    s.integrator = match r.u8()? {
        0 => IntegratorPolicy::Shared,
        1 => IntegratorPolicy::PerRegion,
        2 => IntegratorPolicy::ResetOnEntry,
        _ => return Err(DecodeError::BadTag(field::INTEGRATOR)),
    };
    s.anti_windup = match r.u8()? {
        0 => AntiWindup::None,
        1 => AntiWindup::Clamping,
        2 => AntiWindup::BackCalculation {
            tracking_time: r.f32()?,
        },
        _ => return Err(DecodeError::BadTag(field::ANTI_WINDUP)),
    };
    Ok(s)
}

fn decode_mrac<const N: usize, const L: usize>(
    r: &mut Reader<'_>,
    l: usize,
) -> Result<MracSpec<f32, N, L>, DecodeError> {
    let mut s = MracSpec::new([SMatrix::<f32, N, N>::identity(); L]);
    for i in 0..l {
        s.p[i] = read_mat(r)?;
        s.gamma_f[i] = r.f32()?;
        s.gamma_k[i] = r.f32()?;
        s.f0[i] = read_row(r)?;
        s.k0[i] = r.f32()?;
    }
    s.f_min = read_row(r)?;
    s.f_max = read_row(r)?;
    s.k_min = r.f32()?;
    s.k_max = r.f32()?;
    s.sigma = r.f32()?;
    s.dead_zone = r.f32()?;
    s.sharing = match r.u8()? {
        0 => ParamSharing::PerRegion,
        1 => ParamSharing::Shared,
        _ => return Err(DecodeError::BadTag(field::SHARING)),
    };
    s.limits = decode_limits(r)?;
    Ok(s)
}

fn decode_switch(r: &mut Reader<'_>) -> Result<SwitchSpec<f32>, DecodeError> {
    let criterion = match r.u8()? {
        0 => Criterion::Paper {
            eps: r.f32()?,
            pinv_zero: bool_tag(r.u8()?)?,
            singular_guard: r.f32()?,
        },
        1 => {
            let eps_id = r.f32()?;
            let lambda = r.f32()?;
            let gamma = r.f32()?;
            let b_min = r.f32()?;
            let a0 = r.f32()?;
            let b0 = r.f32()?;
            let rls = if bool_tag(r.u8()?)? {
                Some(Rls {
                    forgetting: r.f32()?,
                    p0: r.f32()?,
                    p_max: r.f32()?,
                })
            } else {
                None
            };
            Criterion::Identifier {
                eps_id,
                lambda,
                gamma,
                b_min,
                a0,
                b0,
                rls,
            }
        }
        2 => {
            let given = bool_tag(r.u8()?)?;
            let e = r.f32()?;
            Criterion::Residual {
                eps_u: given.then_some(e),
                eps_rel: r.f32()?,
                u_floor: r.f32()?,
            }
        }
        _ => return Err(DecodeError::BadTag(field::CRITERION)),
    };
    let latch = match r.u8()? {
        0 => Latch::Latched,
        1 => Latch::RestartOnEntry,
        _ => return Err(DecodeError::BadTag(field::LATCH)),
    };
    let mrac_init = match r.u8()? {
        0 => MracInit::Continue,
        1 => MracInit::Zero,
        2 => MracInit::CertaintyEquivalence,
        _ => return Err(DecodeError::BadTag(field::MRAC_INIT)),
    };
    let adapt_in_pid = bool_tag(r.u8()?)?;
    Ok(SwitchSpec {
        criterion,
        latch,
        mrac_init,
        adapt_in_pid,
        t_min: r.f32()?,
        t_hold: r.f32()?,
        t_blend: r.f32()?,
        t_max: r.f32()?,
        limits: decode_limits(r)?,
    })
}

/// Decodes a configuration into a controller of capacities `N`, `L`, `H`, validated by the
/// core's `try_new` exactly as the host validated it.
///
/// # Errors
/// A [`DecodeError`]: truncated or trailing bytes, a wrong version, an unknown tag, sizes the
/// capacities cannot hold, or the core's [`ConfigError`].
/// Only the kinds whose bit (`1 << tag`) is set in `kinds` are decoded, so that a firmware
/// built for one kind does not link the others' code.
pub fn decode_config<const N: usize, const L: usize, const H: usize>(
    bytes: &[u8],
    kinds: u8,
) -> Result<(Built<N, L, H>, Method), DecodeError> {
    let mut r = Reader::new(bytes);
    let v = r.u8()?;
    if v != VERSION {
        return Err(DecodeError::Version(v));
    }
    let k = r.u8()?;
    if k > kind::SWITCH {
        return Err(DecodeError::BadTag(field::KIND));
    }
    if kinds & (1 << k) == 0 {
        return Err(DecodeError::KindNotBuilt(k));
    }
    let method = match r.u8()? {
        0 => Method::Euler,
        1 => Method::Rk4,
        _ => return Err(DecodeError::BadTag(field::METHOD)),
    };
    let n = r.u8()?;
    if usize::from(n) != N {
        return Err(DecodeError::Sizes(n, 0, 0));
    }
    let rm = decode_rm::<N, L, H>(&mut r)?;
    let l = rm.partition().count();
    let built = match k {
        kind::PID => {
            let p = decode_pid(&mut r, l)?;
            Built::Pid(Pid::try_new(rm, p).map_err(DecodeError::Config)?)
        }
        kind::MRAC => {
            let m = decode_mrac(&mut r, l)?;
            Built::Mrac(Mrac::try_new(rm, m).map_err(DecodeError::Config)?)
        }
        kind::SWITCH => {
            let p = decode_pid(&mut r, l)?;
            let m = decode_mrac(&mut r, l)?;
            let s = decode_switch(&mut r)?;
            Built::Switch(Switch::try_new(rm, p, m, s).map_err(DecodeError::Config)?)
        }
        _ => return Err(DecodeError::BadTag(field::KIND)),
    };
    if !r.at_end() {
        return Err(DecodeError::Trailing);
    }
    Ok((built, method))
}

/// `(status, code, detail)` of a [`T_CONFIGURED`] for a decode result: `(0, 0, 0)` for success,
/// `(1, what, x)` for a malformed configuration, `(2, variant, region)` for one the core
/// refused (the variant number in the order of [`ConfigError`]'s declaration).
pub fn configured_status(e: Option<&DecodeError>) -> (u8, u8, u8) {
    match e {
        None => (0, 0, 0),
        Some(DecodeError::Truncated) => (1, 1, 0),
        Some(DecodeError::Trailing) => (1, 2, 0),
        Some(DecodeError::Version(v)) => (1, 3, *v),
        Some(DecodeError::BadTag(f)) => (1, 4, *f),
        Some(DecodeError::Sizes(n, l, h)) => (1, 5, (*n).max(*l).max(*h)),
        Some(DecodeError::KindNotBuilt(k)) => (1, 6, *k),
        Some(DecodeError::Config(c)) => {
            let (code, region) = match c {
                ConfigError::RegionCount { .. } => (1, 0),
                ConfigError::TooManyHalfSpaces { region, .. } => (2, *region),
                ConfigError::StateIndex { .. } => (3, 0),
                ConfigError::NonFinite { region, .. } => (4, region.unwrap_or(0)),
                ConfigError::ZeroHalfSpace { region } => (5, *region),
                ConfigError::NotHurwitz { region } => (6, *region),
                ConfigError::NotSymmetric { region, .. } => (7, *region),
                ConfigError::NotPositiveDefinite { region, .. } => (8, *region),
                ConfigError::NotPositive { .. } => (9, 0),
                ConfigError::Negative { .. } => (10, 0),
                ConfigError::BoundsOrder { .. } => (11, 0),
                ConfigError::InitialOutsideBounds { region, .. } => (12, *region),
                ConfigError::DerivativeNeedsFilter { region } => (13, *region),
                ConfigError::BumplessImpossible => (14, 0),
                ConfigError::OutOfRange { .. } => (15, 0),
                ConfigError::Incompatible { .. } => (16, 0),
                // `ConfigError` is `#[non_exhaustive]`: a refusal this protocol does not know yet.
                _ => (17, 0),
            };
            (2, code, region.min(255) as u8)
        }
    }
}

/// The payload of a [`T_OUTPUT`]: what one sample returned, and its cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// `None` when the step succeeded, else the core's refusal.
    pub error: Option<StepError>,
    /// Plant region (0-based).
    pub region: u8,
    /// Reference-model region (0-based).
    pub ref_region: u8,
    /// The stage of the plant's region.
    pub stage: Stage,
    /// Whether the region handed over at this sample.
    pub handover: bool,
    /// The control.
    pub u: f32,
    /// The PID output after its limits.
    pub u_pid: f32,
    /// The MRAC output.
    pub u_mrac: f32,
    /// The hand-over test's value, where evaluated.
    pub criterion: Option<f32>,
    /// Instructions the step took (the firmware's SysTick counter under `-icount shift=0`).
    pub instructions: u32,
}

/// Size of an encoded [`Output`].
pub const OUTPUT_LEN: usize = 28;

impl Output {
    /// The payload bytes.
    pub fn encode(&self) -> [u8; OUTPUT_LEN] {
        let mut b = [0u8; OUTPUT_LEN];
        let mut w = Writer::new(&mut b);
        let (status, idx) = match self.error {
            None => (0, 0),
            Some(StepError::NonFiniteReference) => (1, 0),
            Some(StepError::NonFiniteState { index }) => (2, index.min(255) as u8),
            Some(StepError::StateOutsidePartition) => (3, 0),
            Some(StepError::ReferenceOutsidePartition) => (4, 0),
            Some(StepError::BadTimeStep) => (5, 0),
            // 255 stands for the reference (`index: None`).
            Some(StepError::InputOutOfRange { index }) => {
                (6, index.map_or(255, |i| i.min(254) as u8))
            }
            Some(StepError::NonFiniteOutput) => (7, 0),
            Some(StepError::NonFiniteUpdate) => (8, 0),
        };
        w.u8(status);
        w.u8(idx);
        w.u8(self.region);
        w.u8(self.ref_region);
        w.u8(match self.stage {
            Stage::Pid => 0,
            Stage::Mrac => 1,
        });
        w.u8(u8::from(self.handover));
        w.u8(u8::from(self.criterion.is_some()));
        w.u8(0);
        w.f32(self.u);
        w.f32(self.u_pid);
        w.f32(self.u_mrac);
        w.f32(self.criterion.unwrap_or(0.0));
        w.u32(self.instructions);
        let _ = w.finish();
        b
    }

    /// Reads a payload.
    ///
    /// # Errors
    /// [`DecodeError::Truncated`] / [`DecodeError::Trailing`] for a wrong length,
    /// [`DecodeError::BadTag`] for an unknown status or stage.
    pub fn decode(p: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader::new(p);
        let status = r.u8()?;
        let idx = r.u8()?;
        let error = match status {
            0 => None,
            1 => Some(StepError::NonFiniteReference),
            2 => Some(StepError::NonFiniteState {
                index: usize::from(idx),
            }),
            3 => Some(StepError::StateOutsidePartition),
            4 => Some(StepError::ReferenceOutsidePartition),
            5 => Some(StepError::BadTimeStep),
            6 => Some(StepError::InputOutOfRange {
                index: (idx != 255).then_some(usize::from(idx)),
            }),
            7 => Some(StepError::NonFiniteOutput),
            8 => Some(StepError::NonFiniteUpdate),
            _ => return Err(DecodeError::BadTag(field::KIND)),
        };
        let region = r.u8()?;
        let ref_region = r.u8()?;
        let stage = match r.u8()? {
            0 => Stage::Pid,
            1 => Stage::Mrac,
            _ => return Err(DecodeError::BadTag(field::KIND)),
        };
        let handover = bool_tag(r.u8()?)?;
        let has_crit = bool_tag(r.u8()?)?;
        let _pad = r.u8()?;
        let u = r.f32()?;
        let u_pid = r.f32()?;
        let u_mrac = r.f32()?;
        let crit = r.f32()?;
        let instructions = r.u32()?;
        if !r.at_end() {
            return Err(DecodeError::Trailing);
        }
        Ok(Self {
            error,
            region,
            ref_region,
            stage,
            handover,
            u,
            u_pid,
            u_mrac,
            criterion: has_crit.then_some(crit),
            instructions,
        })
    }
}

/// The payload of a [`T_BYE`]: the stack the firmware used (found by painting) and the samples
/// it stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bye {
    /// Peak stack depth while stepping (bytes below the initial stack pointer).
    pub stack_step: u32,
    /// Peak stack depth while receiving and building the configuration (bytes).
    pub stack_config: u32,
    /// The stack region's size (bytes).
    pub stack_size: u32,
    /// Samples stepped.
    pub steps: u32,
}

/// Size of an encoded [`Bye`].
pub const BYE_LEN: usize = 16;

impl Bye {
    /// The payload bytes.
    pub fn encode(&self) -> [u8; BYE_LEN] {
        let mut b = [0u8; BYE_LEN];
        let mut w = Writer::new(&mut b);
        w.u32(self.stack_step);
        w.u32(self.stack_config);
        w.u32(self.stack_size);
        w.u32(self.steps);
        let _ = w.finish();
        b
    }

    /// Reads a payload.
    ///
    /// # Errors
    /// [`DecodeError::Truncated`] / [`DecodeError::Trailing`] for a wrong length.
    pub fn decode(p: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader::new(p);
        let b = Self {
            stack_step: r.u32()?,
            stack_config: r.u32()?,
            stack_size: r.u32()?,
            steps: r.u32()?,
        };
        if !r.at_end() {
            return Err(DecodeError::Trailing);
        }
        Ok(b)
    }
}
