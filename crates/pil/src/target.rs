//! The target: the firmware of `firmware/pil` built for the controller's sizes, run under QEMU
//! (`qemu-system-arm -M mps2-an386`), spoken to over its UART on QEMU's stdio with the frames of
//! [`crate::proto`]; and [`PilController`], the target behind the same [`SampledController`]
//! interface as the host's controller.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use pwlctl_core::Stage;
use pwlctl_sim::build::{ControlError, ControlOutput, SampledController};

use crate::proto::{self, Bye, Event, Parser};

/// Why a PIL run could not be done.
#[derive(Debug, thiserror::Error)]
pub enum PilError {
    /// QEMU is not installed (or not where `PWLCTL_QEMU` says).
    #[error(
        "`{program}` not found: processor-in-the-loop needs QEMU's Arm system emulator \
         (Debian/Ubuntu: `apt-get install --no-install-recommends qemu-system-arm`), or set \
         PWLCTL_QEMU to its path"
    )]
    QemuMissing {
        /// The program looked for.
        program: String,
    },
    /// The firmware could not be built.
    #[error("building the PIL firmware failed: {0}")]
    Build(String),
    /// The scenario does not fit the firmware.
    #[error("{0}")]
    Unsupported(String),
    /// The emulator or the link failed.
    #[error("target: {0}")]
    Link(String),
    /// The target refused the configuration.
    #[error("the target refused the configuration: {0}")]
    Refused(String),
    /// The scenario or the host controller could not be built.
    #[error(transparent)]
    Scenario(#[from] pwlctl_sim::scenario::ScenarioError),
    /// Writing the results failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Sizes a firmware build supports: `N`, `L`, `H` up to these.
pub const MAX_SIZES: [usize; 3] = [4, 4, 4];

/// The capacities of one firmware build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Sizes {
    /// States.
    pub n: usize,
    /// Regions.
    pub l: usize,
    /// Half-spaces per region.
    pub h: usize,
}

impl Sizes {
    /// Checks the sizes against [`MAX_SIZES`].
    ///
    /// # Errors
    /// [`PilError::Unsupported`] naming the size that is too large.
    pub fn check(self) -> Result<Self, PilError> {
        for (what, v, max) in [
            ("states", self.n, MAX_SIZES[0]),
            ("regions", self.l, MAX_SIZES[1]),
            ("half-spaces per region", self.h, MAX_SIZES[2]),
        ] {
            if v == 0 || v > max {
                return Err(PilError::Unsupported(format!(
                    "the PIL firmware supports 1 to {max} {what}, the scenario has {v}"
                )));
            }
        }
        Ok(self)
    }
}

/// Where the firmware's sources are: `PWLCTL_PIL_FIRMWARE_DIR`, else `firmware/pil` of this
/// repository.
pub fn firmware_dir() -> PathBuf {
    std::env::var_os("PWLCTL_PIL_FIRMWARE_DIR").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../firmware/pil"),
        PathBuf::from,
    )
}

/// Builds the firmware for `sizes` with the controller kinds `kinds` (cargo features `pid`,
/// `mrac`, `switch`), in a target folder of its own per configuration so that builds of other
/// sizes stay cached (`firmware/pil/target/n2-l2-h1-switch/`). Returns the ELF.
///
/// # Errors
/// [`PilError::Build`] when cargo fails (the thumbv7em-none-eabihf target not installed, ...).
pub fn build_firmware(sizes: Sizes, kinds: &[&str]) -> Result<PathBuf, PilError> {
    let sizes = sizes.check()?;
    let dir = firmware_dir();
    let tag = format!("n{}-l{}-h{}-{}", sizes.n, sizes.l, sizes.h, kinds.join("-"));
    let target_dir = dir.join("target").join(&tag);
    let elf = target_dir.join("thumbv7em-none-eabihf/release/pwlctl-pil-firmware");
    if !elf.exists() {
        eprintln!(
            "building the PIL firmware for N={} L={} H={} ({}) in {} (the first build of a \
             size takes a minute or more)",
            sizes.n,
            sizes.l,
            sizes.h,
            kinds.join(", "),
            target_dir.display()
        );
    }
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(&dir)
        .args([
            "build",
            "--release",
            "--quiet",
            "--target",
            "thumbv7em-none-eabihf",
            "--no-default-features",
            "--features",
        ])
        .arg(kinds.join(","))
        .arg("--target-dir")
        .arg(&target_dir)
        .env("PWLCTL_PIL_N", sizes.n.to_string())
        .env("PWLCTL_PIL_L", sizes.l.to_string())
        .env("PWLCTL_PIL_H", sizes.h.to_string())
        // A parent `cargo run` of the host workspace must not leak its settings into this
        // separate workspace's build.
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("RUSTFLAGS")
        .output()
        .map_err(|e| PilError::Build(format!("cannot run cargo in {}: {e}", dir.display())))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let hint = if err.contains("thumbv7em-none-eabihf") && err.contains("target") {
            " (install the target: `rustup target add thumbv7em-none-eabihf`)"
        } else {
            ""
        };
        return Err(PilError::Build(format!(
            "cargo build in {} failed{hint}:\n{}",
            dir.display(),
            err.trim()
        )));
    }
    Ok(elf)
}

/// The QEMU program: `PWLCTL_QEMU`, else `qemu-system-arm`.
pub fn qemu_program() -> String {
    std::env::var("PWLCTL_QEMU").unwrap_or_else(|_| "qemu-system-arm".into())
}

/// What the target said at start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Hello {
    /// The firmware's capacities.
    pub sizes: Sizes,
    /// Instructions per SysTick tick, calibrated on a known loop (40 on mps2-an386 under
    /// `-icount shift=0`: one instruction per nanosecond, the processor clock at 25 MHz).
    pub instructions_per_tick: u32,
    /// The counter's own overhead, subtracted from every count (instructions).
    pub overhead: u32,
    /// What the counter gave for a loop of [`Self::check_true`] instructions.
    pub check_counted: u32,
    /// The check loop's true length (instructions).
    pub check_true: u32,
}

/// A running emulator with the firmware, and its UART.
pub struct Target {
    child: Child,
    stdin: ChildStdin,
    frames: Receiver<(u8, Vec<u8>)>,
    timeout: Duration,
    /// What the target said at start-up.
    pub hello: Hello,
}

impl std::fmt::Debug for Target {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Target")
            .field("hello", &self.hello)
            .finish()
    }
}

impl Target {
    /// Starts QEMU on `elf` (with `-icount shift=0`: one instruction per nanosecond of virtual
    /// time, so that SysTick counts instructions) and waits for the firmware's `HELLO`.
    ///
    /// # Errors
    /// [`PilError::QemuMissing`] when QEMU cannot be started, [`PilError::Link`] when it does not
    /// answer within `timeout` or answers nonsense.
    pub fn start(elf: &Path, timeout: Duration) -> Result<Self, PilError> {
        Self::start_with(&qemu_program(), elf, timeout)
    }

    /// [`Self::start`] with the QEMU program `program`.
    ///
    /// # Errors
    /// As [`Self::start`].
    pub fn start_with(program: &str, elf: &Path, timeout: Duration) -> Result<Self, PilError> {
        let mut child = Command::new(program)
            .args([
                "-M",
                "mps2-an386",
                "-cpu",
                "cortex-m4",
                "-display",
                "none",
                "-monitor",
                "none",
                "-icount",
                "shift=0",
                "-semihosting-config",
                "enable=on,target=native",
                "-chardev",
                "stdio,id=uart0,signal=off",
                "-serial",
                "chardev:uart0",
                "-kernel",
            ])
            .arg(elf)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::NotFound => PilError::QemuMissing {
                    program: program.to_string(),
                },
                _ => PilError::Link(format!("cannot start {program}: {e}")),
            })?;
        let (Some(stdin), Some(mut stdout)) = (child.stdin.take(), child.stdout.take()) else {
            let _ = child.kill();
            return Err(PilError::Link("no pipes to QEMU".into()));
        };
        let (tx, frames) = channel();
        std::thread::spawn(move || {
            let mut parser = Parser::new();
            let mut buf = [0u8; 4096];
            loop {
                let n = match stdout.read(&mut buf) {
                    Ok(0) | Err(_) => return,
                    Ok(n) => n,
                };
                for &b in &buf[..n] {
                    let ev = parser.push(b);
                    let msg = match ev {
                        Event::Pending => continue,
                        Event::Frame(k) => (k, parser.payload().to_vec()),
                        // A corrupted frame from the target: reported as a frame of type 0.
                        Event::BadCrc | Event::TooLong => (0, Vec::new()),
                    };
                    if tx.send(msg).is_err() {
                        return;
                    }
                }
            }
        });
        let mut t = Self {
            child,
            stdin,
            frames,
            timeout,
            hello: Hello {
                sizes: Sizes { n: 0, l: 0, h: 0 },
                instructions_per_tick: 0,
                overhead: 0,
                check_counted: 0,
                check_true: 0,
            },
        };
        let p = t.expect(proto::T_HELLO)?;
        if p.len() != proto::HELLO_LEN || p[0] != proto::VERSION {
            return Err(PilError::Link(format!(
                "unexpected HELLO from the firmware ({} bytes, version {:?}; this host speaks \
                 version {})",
                p.len(),
                p.first(),
                proto::VERSION
            )));
        }
        let word = |i: usize| u32::from_le_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]]);
        t.hello = Hello {
            sizes: Sizes {
                n: usize::from(p[1]),
                l: usize::from(p[2]),
                h: usize::from(p[3]),
            },
            instructions_per_tick: word(4),
            overhead: word(8),
            check_counted: word(12),
            check_true: word(16),
        };
        Ok(t)
    }

    /// Sends one frame.
    ///
    /// # Errors
    /// [`PilError::Link`] when the emulator's stdin is closed.
    pub fn send(&mut self, kind: u8, payload: &[u8]) -> Result<(), PilError> {
        let mut buf = vec![0u8; payload.len() + proto::OVERHEAD];
        let n = proto::write_frame(kind, payload, &mut buf)
            .ok_or_else(|| PilError::Link(format!("payload of {} bytes", payload.len())))?;
        self.stdin
            .write_all(&buf[..n])
            .and_then(|()| self.stdin.flush())
            .map_err(|e| self.died(&format!("writing to the target: {e}")))
    }

    /// Waits for the next frame and checks its type.
    ///
    /// # Errors
    /// [`PilError::Link`] on a time-out, a dead emulator, a corrupted frame or another type.
    pub fn expect(&mut self, kind: u8) -> Result<Vec<u8>, PilError> {
        match self.frames.recv_timeout(self.timeout) {
            Ok((k, p)) if k == kind => Ok(p),
            Ok((proto::T_ERROR, p)) => Err(PilError::Link(format!(
                "the target dropped a frame (error code {:?}: 1 bad CRC, 2 too long, 3 \
                 unexpected, 4 bad length)",
                p.first()
            ))),
            Ok((0, _)) => Err(PilError::Link(
                "corrupted frame from the target (bad CRC)".into(),
            )),
            Ok((k, _)) => Err(PilError::Link(format!(
                "expected frame type {kind:#04x} from the target, got {k:#04x}"
            ))),
            Err(RecvTimeoutError::Timeout) => Err(self.died(&format!(
                "no answer within {:.1} s",
                self.timeout.as_secs_f64()
            ))),
            Err(RecvTimeoutError::Disconnected) => Err(self.died("the emulator closed its UART")),
        }
    }

    fn died(&mut self, what: &str) -> PilError {
        let status = match self.child.try_wait() {
            Ok(Some(s)) => format!(" (QEMU exited: {s})"),
            _ => String::new(),
        };
        let mut err = String::new();
        if let Ok(Some(_)) = self.child.try_wait()
            && let Some(mut e) = self.child.stderr.take()
        {
            let _ = e.read_to_string(&mut err);
        }
        let err = err.trim();
        PilError::Link(if err.is_empty() {
            format!("{what}{status}")
        } else {
            format!("{what}{status}: {err}")
        })
    }

    /// Ends the session: `END`, the target's [`Bye`], and QEMU's exit status (0 from the
    /// firmware's semihosting `SYS_EXIT`).
    ///
    /// # Errors
    /// [`PilError::Link`] when the target does not report or QEMU does not exit cleanly.
    pub fn finish(mut self) -> Result<Bye, PilError> {
        self.send(proto::H_END, &[])?;
        let p = self.expect(proto::T_BYE)?;
        let bye = Bye::decode(&p)
            .map_err(|e| PilError::Link(format!("malformed report from the target: {e:?}")))?;
        let t0 = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(s)) if s.success() => return Ok(bye),
                Ok(Some(s)) => return Err(PilError::Link(format!("QEMU exited with {s}"))),
                Ok(None) if t0.elapsed() < self.timeout => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                Ok(None) => return Err(PilError::Link("QEMU did not exit after the run".into())),
                Err(e) => return Err(PilError::Link(format!("waiting for QEMU: {e}"))),
            }
        }
    }
}

impl Drop for Target {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// The target behind the [`SampledController`] interface: each `step` is one `STEP` / `OUTPUT`
/// exchange. A failure of the link (not a refusal by the controller) ends the run: `step` then
/// returns [`ControlError::Dimension`] with `found: usize::MAX` (the interface has no variant for
/// a lost link) and [`PilController::failure`] holds the real error.
#[derive(Debug)]
pub struct PilController {
    target: Option<Target>,
    n: usize,
    payload: Vec<u8>,
    /// Instructions of every step so far (as the target counted them).
    pub instructions: Vec<u32>,
    /// Size of the sampled controller (configuration and state) on the target (bytes).
    pub controller_bytes: u32,
    failure: Option<PilError>,
}

impl PilController {
    /// Sends the configuration `config` ([`proto::encode_config`]) to a started target.
    ///
    /// # Errors
    /// [`PilError::Refused`] when the target refuses it, [`PilError::Link`] on a link failure.
    pub fn configure(mut target: Target, n: usize, config: &[u8]) -> Result<Self, PilError> {
        target.send(proto::H_CONFIG, config)?;
        let p = target.expect(proto::T_CONFIGURED)?;
        let controller_bytes = match p.as_slice() {
            [0, _, _, a, b, c, d] => u32::from_le_bytes([*a, *b, *c, *d]),
            [st, code, detail, ..] => {
                return Err(PilError::Refused(format!(
                    "status {st}, code {code}, detail {detail} (see proto::configured_status)"
                )));
            }
            _ => return Err(PilError::Link("malformed CONFIGURED".into())),
        };
        Ok(Self {
            controller_bytes,
            target: Some(target),
            n,
            payload: Vec::with_capacity(4 * (n + 2)),
            instructions: Vec::new(),
            failure: None,
        })
    }

    /// The link failure that ended the run, if any.
    pub fn failure(&self) -> Option<&PilError> {
        self.failure.as_ref()
    }

    /// What the target said at start-up.
    pub fn hello(&self) -> Option<Hello> {
        self.target.as_ref().map(|t| t.hello)
    }

    /// Ends the session (see [`Target::finish`]).
    ///
    /// # Errors
    /// The stored link failure, or that of [`Target::finish`].
    pub fn finish(mut self) -> Result<Bye, PilError> {
        if let Some(e) = self.failure.take() {
            return Err(e);
        }
        match self.target.take() {
            Some(t) => t.finish(),
            None => Err(PilError::Link("the session is closed".into())),
        }
    }

    fn exchange(&mut self, r: f32, x: &[f32], dt: f32) -> Result<proto::Output, PilError> {
        let Some(t) = self.target.as_mut() else {
            return Err(PilError::Link("the session is closed".into()));
        };
        self.payload.clear();
        for v in [r, dt].iter().chain(x) {
            self.payload.extend_from_slice(&v.to_le_bytes());
        }
        t.send(proto::H_STEP, &self.payload)?;
        let p = t.expect(proto::T_OUTPUT)?;
        proto::Output::decode(&p)
            .map_err(|e| PilError::Link(format!("malformed OUTPUT from the target: {e:?}")))
    }
}

impl SampledController<f32> for PilController {
    fn states(&self) -> usize {
        self.n
    }

    fn step(&mut self, r: f32, x: &[f32], dt: f32) -> Result<ControlOutput<f32>, ControlError> {
        if x.len() != self.n {
            return Err(ControlError::Dimension {
                expected: self.n,
                found: x.len(),
            });
        }
        let lost = ControlError::Dimension {
            expected: self.n,
            found: usize::MAX,
        };
        if self.failure.is_some() {
            return Err(lost);
        }
        match self.exchange(r, x, dt) {
            Ok(o) => {
                self.instructions.push(o.instructions);
                match o.error {
                    Some(e) => Err(ControlError::Step(e)),
                    None => Ok(ControlOutput {
                        u: o.u,
                        u_pid: o.u_pid,
                        u_mrac: o.u_mrac,
                        region: usize::from(o.region) + 1,
                        ref_region: usize::from(o.ref_region) + 1,
                        stage: o.stage,
                        handover: o.handover,
                        criterion: o.criterion,
                        // The wire carries none of these: unknown, not zero.
                        n: self.n,
                        blend: f32::NAN,
                        xm: [f32::NAN; pwlctl_sim::scenario::MAX_STATES],
                        e: [f32::NAN; pwlctl_sim::scenario::MAX_STATES],
                        params: None,
                        x_hat: None,
                        ident: None,
                    }),
                }
            }
            Err(e) => {
                self.failure = Some(e);
                Err(lost)
            }
        }
    }

    /// The firmware has no reset message: a reset ends the session (start a new target).
    fn reset(&mut self) {
        if self.failure.is_none() {
            self.failure = Some(PilError::Link(
                "reset is not supported by the target; start a new session".into(),
            ));
        }
    }
}

/// The stage as a trace label (for reports).
pub fn stage_name(s: Stage) -> &'static str {
    match s {
        Stage::Pid => "pid",
        Stage::Mrac => "mrac",
    }
}
