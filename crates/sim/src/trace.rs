//! What a run records: one [`Sample`] per `t_k`, handed by the solvers to a [`Recorder`].
//!
//! * [`Trace`]: the samples in memory, stored as preallocated columns (no allocation per
//!   sample); what metrics, plots and comparisons read.
//! * [`CsvWriter`]: `trace.csv` written as the run goes (buffered; the first I/O error is kept
//!   and reported by [`CsvWriter::finish`]), so a long run needs no memory for its trace.
//! * [`Decimated`]: every `k`-th sample (and the last) into a [`Trace`], for plots of long runs.
//! * [`Metrics`](crate::metrics::OnlineMetrics) online, and tuples of recorders (`(a, b)`,
//!   `(a, b, c)`) to feed several at once.
//!
//! The CSV's default columns are `t,r,region,ref_region,stage,u,x..,xm..,e..,F..,K,xhat..`
//! (empty where a value does not exist); [`Signal`] columns are optional additions (the
//! controller's diagnostics, the plant's own signals). Numbers are in shortest round-trip form
//! (the fewest digits that read back as the same `f64`, positional between 1e-5 and 1e16,
//! scientific outside; [`Num`]), except the time column, printed on the sample grid with the
//! decimals of `dt` (`0.35`, not `0.35000000000000003`; [`CsvWriter::with_time_step`]).

use std::io::Write;

use pwlctl_core::Stage;

/// The identifier's estimate at a sample: the row estimate `a`, the input gain `b` and the
/// predictor state `xn_hat`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ident<'a> {
    /// Row estimate `a_hat` (length n).
    pub a: &'a [f64],
    /// Input-gain estimate `b_hat`.
    pub b: f64,
    /// Predictor state `xn_hat`.
    pub xn_hat: f64,
}

/// One sample `t_k` of a run, borrowed from the solver (nothing is allocated to make one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<'a> {
    /// Time (s).
    pub t: f64,
    /// Reference `r(t_k)`.
    pub r: f64,
    /// Plant region (1-based).
    pub region: usize,
    /// Reference-model region (1-based).
    pub ref_region: usize,
    /// Stage of the plant's region.
    pub stage: Stage,
    /// Whether the plant's region handed over from PID to MRAC at this sample.
    pub handover: bool,
    /// Control applied, evaluated with the states and `r` at `t_k` (controller units).
    pub u: f64,
    /// PID output (after limits).
    pub u_pid: f64,
    /// MRAC output `F x + K r` (0 for a PID controller).
    pub u_mrac: f64,
    /// MRAC weight of the blend applied (0 in the PID stage, 1 in MRAC after the blend).
    pub blend: f64,
    /// The value of the hand-over test, where evaluated at `t_k`.
    pub criterion: Option<f64>,
    /// Plant state as the controller measures it.
    pub x: &'a [f64],
    /// Reference-model state.
    pub xm: &'a [f64],
    /// Tracking error `x_m - x`.
    pub e: &'a [f64],
    /// Adaptive parameters `(F, K)` of the plant's region, where the controller has them.
    pub params: Option<(&'a [f64], f64)>,
    /// The estimated state of the paper's test, where evaluated at `t_k`.
    pub xhat: Option<&'a [f64]>,
    /// The identifier's estimate for the plant's region, where it runs.
    pub ident: Option<Ident<'a>>,
    /// The plant's own signals (see [`Trace::plant_signals`]), empty for a PWL plant.
    pub plant: &'a [f64],
}

/// Something that consumes the samples of a run as they are made.
pub trait Recorder {
    /// Takes one sample.
    fn record(&mut self, s: &Sample<'_>);
}

impl<R: Recorder + ?Sized> Recorder for &mut R {
    fn record(&mut self, s: &Sample<'_>) {
        (**self).record(s);
    }
}

impl<A: Recorder, B: Recorder> Recorder for (A, B) {
    fn record(&mut self, s: &Sample<'_>) {
        self.0.record(s);
        self.1.record(s);
    }
}

impl<A: Recorder, B: Recorder, C: Recorder> Recorder for (A, B, C) {
    fn record(&mut self, s: &Sample<'_>) {
        self.0.record(s);
        self.1.record(s);
        self.2.record(s);
    }
}

impl<R: Recorder> Recorder for Option<R> {
    fn record(&mut self, s: &Sample<'_>) {
        if let Some(r) = self {
            r.record(s);
        }
    }
}

/// A whole run in memory: samples in time order as columns, all of dimension `n`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// Number of states.
    pub n: usize,
    plant_names: Vec<&'static str>,
    t: Vec<f64>,
    r: Vec<f64>,
    region: Vec<u16>,
    ref_region: Vec<u16>,
    stage: Vec<Stage>,
    handover: Vec<bool>,
    u: Vec<f64>,
    u_pid: Vec<f64>,
    u_mrac: Vec<f64>,
    blend: Vec<f64>,
    criterion: Vec<Option<f64>>,
    /// `x, xm, e, F, xhat, a_hat` stored sample-major: `n` values per sample each.
    x: Vec<f64>,
    xm: Vec<f64>,
    e: Vec<f64>,
    f: Vec<f64>,
    k: Vec<f64>,
    has_params: Vec<bool>,
    xhat: Vec<f64>,
    has_xhat: Vec<bool>,
    ident_a: Vec<f64>,
    ident_b: Vec<f64>,
    ident_xn: Vec<f64>,
    has_ident: Vec<bool>,
    plant: Vec<f64>,
}

impl Trace {
    /// An empty trace for `n` states.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            ..Self::default()
        }
    }

    /// An empty trace for `n` states with room for `samples` samples, whose plant records the
    /// signals `plant_names` at each sample.
    pub fn with_capacity(n: usize, samples: usize, plant_names: &[&'static str]) -> Self {
        let c = samples;
        Self {
            n,
            plant_names: plant_names.to_vec(),
            t: Vec::with_capacity(c),
            r: Vec::with_capacity(c),
            region: Vec::with_capacity(c),
            ref_region: Vec::with_capacity(c),
            stage: Vec::with_capacity(c),
            handover: Vec::with_capacity(c),
            u: Vec::with_capacity(c),
            u_pid: Vec::with_capacity(c),
            u_mrac: Vec::with_capacity(c),
            blend: Vec::with_capacity(c),
            criterion: Vec::with_capacity(c),
            x: Vec::with_capacity(c * n),
            xm: Vec::with_capacity(c * n),
            e: Vec::with_capacity(c * n),
            f: Vec::with_capacity(c * n),
            k: Vec::with_capacity(c),
            has_params: Vec::with_capacity(c),
            xhat: Vec::with_capacity(c * n),
            has_xhat: Vec::with_capacity(c),
            ident_a: Vec::new(),
            ident_b: Vec::new(),
            ident_xn: Vec::new(),
            has_ident: Vec::with_capacity(c),
            plant: Vec::with_capacity(c * plant_names.len()),
        }
    }

    /// Names of the plant's own signals recorded at each sample (empty for a PWL plant).
    pub fn plant_signals(&self) -> &[&'static str] {
        &self.plant_names
    }

    /// Sets the names of the plant's signals (before the first sample).
    pub fn set_plant_signals(&mut self, names: &[&'static str]) {
        self.plant_names = names.to_vec();
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the trace has no sample.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Appends a sample (its vectors must have `n` entries and the plant signals the number of
    /// names; shorter ones are padded with NaN, longer ones cut).
    pub fn push(&mut self, s: &Sample<'_>) {
        let n = self.n;
        let put = |v: &mut Vec<f64>, src: &[f64], len: usize| {
            v.extend((0..len).map(|j| src.get(j).copied().unwrap_or(f64::NAN)));
        };
        self.t.push(s.t);
        self.r.push(s.r);
        self.region.push(s.region as u16);
        self.ref_region.push(s.ref_region as u16);
        self.stage.push(s.stage);
        self.handover.push(s.handover);
        self.u.push(s.u);
        self.u_pid.push(s.u_pid);
        self.u_mrac.push(s.u_mrac);
        self.blend.push(s.blend);
        self.criterion.push(s.criterion);
        put(&mut self.x, s.x, n);
        put(&mut self.xm, s.xm, n);
        put(&mut self.e, s.e, n);
        match s.params {
            Some((f, k)) => {
                put(&mut self.f, f, n);
                self.k.push(k);
            }
            None => {
                put(&mut self.f, &[], n);
                self.k.push(f64::NAN);
            }
        }
        self.has_params.push(s.params.is_some());
        put(&mut self.xhat, s.xhat.unwrap_or(&[]), n);
        self.has_xhat.push(s.xhat.is_some());
        if let Some(id) = s.ident {
            // The identifier's columns are filled only once it appears (most runs have none).
            let k = self.has_ident.len();
            if self.ident_b.len() < k {
                self.ident_a.resize(k * n, f64::NAN);
                self.ident_b.resize(k, f64::NAN);
                self.ident_xn.resize(k, f64::NAN);
            }
            put(&mut self.ident_a, id.a, n);
            self.ident_b.push(id.b);
            self.ident_xn.push(id.xn_hat);
        } else if !self.ident_b.is_empty() {
            put(&mut self.ident_a, &[], n);
            self.ident_b.push(f64::NAN);
            self.ident_xn.push(f64::NAN);
        }
        self.has_ident.push(s.ident.is_some());
        let p = self.plant_names.len();
        put(&mut self.plant, s.plant, p);
    }

    /// Sample `k` (`k < len`).
    ///
    /// # Panics
    /// When `k >= self.len()`.
    pub fn get<'a>(&'a self, k: usize) -> Sample<'a> {
        let n = self.n;
        let row = |v: &'a [f64]| -> &'a [f64] { &v[k * n..(k + 1) * n] };
        let p = self.plant_names.len();
        Sample {
            t: self.t[k],
            r: self.r[k],
            region: usize::from(self.region[k]),
            ref_region: usize::from(self.ref_region[k]),
            stage: self.stage[k],
            handover: self.handover[k],
            u: self.u[k],
            u_pid: self.u_pid[k],
            u_mrac: self.u_mrac[k],
            blend: self.blend[k],
            criterion: self.criterion[k],
            x: row(&self.x),
            xm: row(&self.xm),
            e: row(&self.e),
            params: self.has_params[k].then(|| (row(&self.f), self.k[k])),
            xhat: self.has_xhat[k].then(|| row(&self.xhat)),
            ident: self.has_ident[k].then(|| Ident {
                a: row(&self.ident_a),
                b: self.ident_b[k],
                xn_hat: self.ident_xn[k],
            }),
            plant: &self.plant[k * p..(k + 1) * p],
        }
    }

    /// The samples in time order.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = Sample<'_>> + ExactSizeIterator + '_ {
        (0..self.len()).map(|k| self.get(k))
    }

    /// The last sample, if any.
    pub fn last(&self) -> Option<Sample<'_>> {
        self.len().checked_sub(1).map(|k| self.get(k))
    }

    /// The times.
    pub fn t(&self) -> &[f64] {
        &self.t
    }

    /// The control.
    pub fn u(&self) -> &[f64] {
        &self.u
    }

    /// Column `j` (0-based) of the plant state.
    pub fn x(&self, j: usize) -> Vec<f64> {
        self.x
            .iter()
            .skip(j)
            .step_by(self.n.max(1))
            .copied()
            .collect()
    }

    /// Column `j` of the reference-model state.
    pub fn xm(&self, j: usize) -> Vec<f64> {
        self.xm
            .iter()
            .skip(j)
            .step_by(self.n.max(1))
            .copied()
            .collect()
    }

    /// Column `j` of the error.
    pub fn e(&self, j: usize) -> Vec<f64> {
        self.e
            .iter()
            .skip(j)
            .step_by(self.n.max(1))
            .copied()
            .collect()
    }

    /// Column `name` of the plant's own signals, if the plant records it.
    pub fn plant_signal(&self, name: &str) -> Option<Vec<f64>> {
        let p = self.plant_names.len();
        let j = self.plant_names.iter().position(|s| *s == name)?;
        Some(self.plant.iter().skip(j).step_by(p).copied().collect())
    }

    /// The hand-overs `(t, region)` (region 1-based), in time order.
    pub fn handovers(&self) -> Vec<(f64, usize)> {
        (0..self.len())
            .filter(|&k| self.handover[k])
            .map(|k| (self.t[k], usize::from(self.region[k])))
            .collect()
    }

    /// The header of the trace CSV with the default columns and `extra`.
    pub fn csv_header(&self, extra: &[Signal]) -> String {
        csv_header(self.n, extra, &self.plant_names)
    }

    /// The period of the sample grid the trace lies on: `t_1` when the first time is 0 and every
    /// time is a multiple of `t_1` (what every solver records, `t_k = k dt`), else `None` (a
    /// decimated trace whose last sample is off its grid, hand-made samples).
    pub fn time_grid(&self) -> Option<f64> {
        let (&t0, &t1) = (self.t.first()?, self.t.get(1)?);
        if t0.to_bits() != 0 {
            return None;
        }
        let g = TimeGrid::new(t1)?;
        self.t.iter().all(|&t| g.holds(t)).then_some(t1)
    }

    /// Writes the trace CSV with the default columns and `extra` (see [`CsvWriter`]), the time
    /// column on the trace's [`Self::time_grid`] where it has one
    /// ([`CsvWriter::with_time_step`]).
    ///
    /// # Errors
    /// I/O errors of `w`.
    pub fn write_csv<W: Write>(&self, w: W, extra: &[Signal]) -> std::io::Result<()> {
        let mut out = CsvWriter::new(w, self.n, extra, &self.plant_names);
        if let Some(dt) = self.time_grid() {
            out = out.with_time_step(dt);
        }
        for s in self.iter() {
            out.record(&s);
        }
        out.finish().map(|_| ())
    }
}

impl Recorder for Trace {
    fn record(&mut self, s: &Sample<'_>) {
        self.push(s);
    }
}

/// Every `k`-th sample, and the last one seen, into a [`Trace`] (for plots of long runs).
#[derive(Debug, Clone)]
pub struct Decimated {
    /// The kept samples.
    pub trace: Trace,
    every: usize,
    seen: usize,
    /// The last sample seen when it was not kept (kept at [`Self::finish`]).
    pending: Option<Trace>,
}

impl Decimated {
    /// Keeps every `every`-th sample (`every >= 1`; 1 keeps all) of a run of `n` states.
    pub fn new(n: usize, every: usize, expected: usize, plant_names: &[&'static str]) -> Self {
        let every = every.max(1);
        Self {
            trace: Trace::with_capacity(n, expected / every + 2, plant_names),
            every,
            seen: 0,
            pending: None,
        }
    }

    /// The kept samples, with the run's last sample appended if it was not kept.
    pub fn finish(mut self) -> Trace {
        if let Some(p) = self.pending.take()
            && let Some(s) = p.last()
        {
            self.trace.push(&s);
        }
        self.trace
    }
}

impl Recorder for Decimated {
    fn record(&mut self, s: &Sample<'_>) {
        if self.seen.is_multiple_of(self.every) {
            self.trace.push(s);
            self.pending = None;
        } else {
            let mut p = self
                .pending
                .take()
                .unwrap_or_else(|| Trace::with_capacity(self.trace.n, 1, &self.trace.plant_names));
            p.clear();
            p.push(s);
            self.pending = Some(p);
        }
        self.seen += 1;
    }
}

impl Trace {
    fn clear(&mut self) {
        let (n, names) = (self.n, std::mem::take(&mut self.plant_names));
        *self = Self::new(n);
        self.plant_names = names;
    }
}

/// An optional column of the trace CSV.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// The PID output after its limits (`u_pid`).
    UPid,
    /// The MRAC output (`u_mrac`).
    UMrac,
    /// The MRAC weight of the blend (`blend`).
    Blend,
    /// The hand-over test's value (`criterion`).
    Criterion,
    /// Whether the region handed over at this sample (`handover`, 0 or 1).
    Handover,
    /// The identifier's row estimate (`a_hat1..n`), input gain (`b_hat`) and predictor
    /// (`xn_hat`).
    Ident,
}

impl Signal {
    /// Every optional signal.
    pub const ALL: [Self; 6] = [
        Self::UPid,
        Self::UMrac,
        Self::Blend,
        Self::Criterion,
        Self::Handover,
        Self::Ident,
    ];

    /// The name used in `[output] signals` and `--signals`.
    pub fn name(self) -> &'static str {
        match self {
            Self::UPid => "u_pid",
            Self::UMrac => "u_mrac",
            Self::Blend => "blend",
            Self::Criterion => "criterion",
            Self::Handover => "handover",
            Self::Ident => "ident",
        }
    }

    /// The signal of this name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|x| x.name() == s)
    }
}

fn csv_header(n: usize, extra: &[Signal], plant: &[&str]) -> String {
    let mut h: Vec<String> = ["t", "r", "region", "ref_region", "stage", "u"]
        .into_iter()
        .map(String::from)
        .collect();
    for p in ["x", "xm", "e"] {
        h.extend((1..=n).map(|j| format!("{p}{j}")));
    }
    h.extend((1..=n).map(|j| format!("F{j}")));
    h.push("K".into());
    h.extend((1..=n).map(|j| format!("xhat{j}")));
    for s in extra {
        match s {
            Signal::Ident => {
                h.extend((1..=n).map(|j| format!("a_hat{j}")));
                h.push("b_hat".into());
                h.push("xn_hat".into());
            }
            other => h.push(other.name().into()),
        }
    }
    h.extend(plant.iter().map(|s| (*s).to_string()));
    h.join(",")
}

/// The trace CSV written sample by sample: header first, one row per sample, shortest
/// round-trip floats (the time column on the sample grid with [`Self::with_time_step`]), empty
/// fields where a value does not exist (no adaptive parameters, test not evaluated). Buffered; the first I/O error stops the writing and is returned by
/// [`Self::finish`], which also flushes.
#[derive(Debug)]
pub struct CsvWriter<W: Write> {
    w: std::io::BufWriter<W>,
    n: usize,
    extra: Vec<Signal>,
    line: String,
    header: Option<String>,
    error: Option<std::io::Error>,
    rows: usize,
    time: Option<TimeGrid>,
}

/// The sample grid `t_k = k dt` of the time column: `dt` and the number of decimals that print
/// it exactly (2 for 0.01).
#[derive(Debug, Clone, Copy)]
struct TimeGrid {
    dt: f64,
    decimals: usize,
}

impl TimeGrid {
    /// The grid of period `dt`, if `dt` is positive, finite and printed exactly with at most 30
    /// decimals (the fewest decimals whose fixed-point form reads back as `dt`).
    fn new(dt: f64) -> Option<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return None;
        }
        let decimals = (0..=30usize).find(|&d| {
            format!("{dt:.d$}")
                .parse::<f64>()
                .is_ok_and(|b| b.to_bits() == dt.to_bits())
        })?;
        Some(Self { dt, decimals })
    }

    /// Whether `t` is a grid time `k dt` (to a millionth of `dt`: `k as f64 * dt` for any
    /// `k` a run reaches is far closer).
    fn holds(&self, t: f64) -> bool {
        let k = (t / self.dt).round();
        (t - k * self.dt).abs() <= 1e-6 * self.dt
    }

    /// Appends `t`: with the grid's decimals on the grid (`0.35`, not `0.35000000000000003`),
    /// in shortest round-trip form off it.
    fn push(&self, line: &mut String, buf: &mut ryu::Buffer, t: f64) {
        use std::fmt::Write as _;
        if self.holds(t) {
            let _ = write!(line, "{t:.*}", self.decimals);
        } else {
            push_num(line, buf, t);
        }
    }
}

/// Appends `v` to `line` as [`Num`] prints it (shortest round-trip digits, positional between
/// 1e-5 and 1e16, scientific outside; an exact tie between two shortest decimals may end in the
/// other digit, both reading back as `v`), through `ryu` instead of the formatting machinery:
/// the trace writer's hot path. `ryu` writes an integer as `20.0` where `Num` writes
/// `20`, so a trailing `.0` is dropped; non-finite values are spelled as `Num` spells them.
#[inline]
fn push_num(line: &mut String, buf: &mut ryu::Buffer, v: f64) {
    if v.is_finite() {
        let s = buf.format_finite(v);
        line.push_str(s.strip_suffix(".0").unwrap_or(s));
    } else if v.is_nan() {
        line.push_str("NaN");
    } else if v > 0.0 {
        line.push_str("inf");
    } else {
        line.push_str("-inf");
    }
}

impl<W: Write> CsvWriter<W> {
    /// A writer of a trace of `n` states with the optional columns `extra` and the plant's own
    /// signals `plant`.
    pub fn new(w: W, n: usize, extra: &[Signal], plant: &[&str]) -> Self {
        Self {
            w: std::io::BufWriter::with_capacity(1 << 16, w),
            n,
            extra: extra.to_vec(),
            line: String::with_capacity(256),
            header: Some(csv_header(n, extra, plant)),
            error: None,
            rows: 0,
            time: None,
        }
    }

    /// Prints the time column on the sample grid `t_k = k dt`: every time with the decimals of
    /// `dt` (`0.35` for `k = 35`, `dt = 0.01`, where `35.0 * 0.01` is `0.35000000000000003`),
    /// one fixed-point format for the whole column. A time off the grid, or a `dt` that needs
    /// more than 30 decimals, is printed in shortest round-trip form as without this.
    pub fn with_time_step(mut self, dt: f64) -> Self {
        self.time = TimeGrid::new(dt);
        self
    }

    fn write_row(&mut self, s: &Sample<'_>) -> std::io::Result<()> {
        use std::fmt::Write as _;
        if let Some(h) = self.header.take() {
            writeln!(self.w, "{h}")?;
        }
        let n = self.n;
        let line = &mut self.line;
        let buf = &mut ryu::Buffer::new();
        line.clear();
        match &self.time {
            Some(g) => g.push(line, buf, s.t),
            None => push_num(line, buf, s.t),
        }
        line.push(',');
        push_num(line, buf, s.r);
        let _ = write!(line, ",{},{},{},", s.region, s.ref_region, s.stage.as_str());
        push_num(line, buf, s.u);
        let mut field = |line: &mut String, v: f64| {
            line.push(',');
            push_num(line, buf, v);
        };
        for v in s.x.iter().chain(s.xm).chain(s.e) {
            field(line, *v);
        }
        let blanks = |line: &mut String, k: usize| {
            for _ in 0..k {
                line.push(',');
            }
        };
        match s.params {
            Some((f, k)) => {
                for v in f {
                    field(line, *v);
                }
                field(line, k);
            }
            None => blanks(line, n + 1),
        }
        match s.xhat {
            Some(xh) => {
                for v in xh {
                    field(line, *v);
                }
            }
            None => blanks(line, n),
        }
        for sig in &self.extra {
            match sig {
                Signal::UPid => field(line, s.u_pid),
                Signal::UMrac => field(line, s.u_mrac),
                Signal::Blend => field(line, s.blend),
                Signal::Criterion => match s.criterion {
                    Some(c) => field(line, c),
                    None => line.push(','),
                },
                Signal::Handover => {
                    line.push(',');
                    line.push(if s.handover { '1' } else { '0' });
                }
                Signal::Ident => match s.ident {
                    Some(id) => {
                        for v in id.a {
                            field(line, *v);
                        }
                        field(line, id.b);
                        field(line, id.xn_hat);
                    }
                    None => blanks(line, n + 2),
                },
            }
        }
        for v in s.plant {
            field(line, *v);
        }
        line.push('\n');
        self.w.write_all(line.as_bytes())
    }

    /// Flushes and returns the number of rows written, or the first I/O error met.
    ///
    /// # Errors
    /// The first write or flush error.
    pub fn finish(mut self) -> std::io::Result<usize> {
        if self.error.is_none()
            && let Some(h) = self.header.take()
            && let Err(e) = writeln!(self.w, "{h}")
        {
            self.error = Some(e);
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.w.flush()?;
        Ok(self.rows)
    }
}

impl<W: Write> Recorder for CsvWriter<W> {
    fn record(&mut self, s: &Sample<'_>) {
        if self.error.is_some() {
            return;
        }
        match self.write_row(s) {
            Ok(()) => self.rows += 1,
            Err(e) => self.error = Some(e),
        }
    }
}

/// An `f64` in shortest round-trip form: positional between 1e-5 and 1e16, scientific outside
/// (Rust's `Display` and `LowerExp` both print the shortest digits that read back exactly).
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        for v in [
            0.1,
            1.0 / 3.0,
            1e-7,
            -2.5e-300,
            6.02e23,
            19.990000000000002,
            0.0,
            -0.0,
        ] {
            let s = Num(v).to_string();
            let back: f64 = s.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{s}");
        }
        assert_eq!(Num(1e-7).to_string(), "1e-7");
        assert_eq!(Num(20.0).to_string(), "20");
    }

    fn sample<'a>(t: f64, x: &'a [f64], params: Option<(&'a [f64], f64)>) -> Sample<'a> {
        Sample {
            t,
            r: 1.0,
            region: 1,
            ref_region: 2,
            stage: Stage::Mrac,
            handover: t > 0.5,
            u: 0.5,
            u_pid: 0.25,
            u_mrac: 0.75,
            blend: 0.5,
            criterion: Some(0.125),
            x,
            xm: x,
            e: x,
            params,
            xhat: None,
            ident: None,
            plant: &[],
        }
    }

    /// The columns store what was pushed; the CSV has the default columns, the optional ones
    /// in the order asked, and empty fields for absent values.
    #[test]
    fn columns_and_csv() {
        let mut tr = Trace::with_capacity(2, 4, &[]);
        tr.push(&sample(0.0, &[1.0, 2.0], None));
        tr.push(&sample(1.0, &[3.0, 4.0], Some((&[5.0, 6.0], 7.0))));
        assert_eq!(tr.len(), 2);
        assert_eq!(tr.x(1), vec![2.0, 4.0]);
        assert_eq!(tr.get(0).params, None);
        assert_eq!(tr.get(1).params, Some((&[5.0, 6.0][..], 7.0)));
        assert_eq!(tr.handovers(), vec![(1.0, 1)]);
        let mut out = Vec::new();
        tr.write_csv(&mut out, &[Signal::Blend, Signal::Criterion])
            .unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "t,r,region,ref_region,stage,u,x1,x2,xm1,xm2,e1,e2,F1,F2,K,xhat1,xhat2,blend,criterion"
        );
        assert_eq!(lines[1], "0,1,1,2,mrac,0.5,1,2,1,2,1,2,,,,,,0.5,0.125");
        assert_eq!(lines[2], "1,1,1,2,mrac,0.5,3,4,3,4,3,4,5,6,7,,,0.5,0.125");
    }

    /// The writer's own number formatting prints what `Num` (std's shortest round-trip
    /// `Display` / `LowerExp`) prints, an independent implementation: special values, the edges
    /// of the positional range, integers, and 20,000 pseudo-random bit patterns and decimals;
    /// the only difference allowed is the last digit of an exact tie, both reading back the same.
    #[test]
    fn fast_numbers_are_nums() {
        let mut vals = vec![
            0.0,
            -0.0,
            1.0,
            -20.0,
            0.1,
            0.35000000000000003,
            1e-5,
            9.999999999999999e-6,
            1.0000000000000002e-5,
            1e16,
            9999999999999998.0,
            1e15,
            123456789012345.6,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -2.5e-300,
        ];
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for k in 0..10_000 {
            // xorshift64
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            vals.push(f64::from_bits(x));
            vals.push((x % 2_000_001) as f64 / 1000.0 - 1000.0 + f64::from(k % 7) * 1e-9);
        }
        let mut buf = ryu::Buffer::new();
        let mut ties = 0;
        for v in vals {
            let mut line = String::new();
            push_num(&mut line, &mut buf, v);
            let std = Num(v).to_string();
            if line != std {
                // The one allowed difference: the exact binary value lies halfway between two
                // shortest decimals (1658206780088562.25 between ...562.2 and ...562.3), where
                // ryu rounds the last digit to even and std up. Both read back as `v`.
                ties += 1;
                assert_eq!(line.len(), std.len(), "{v:e}: {line} vs {std}");
                assert_eq!(line[..line.len() - 1], std[..std.len() - 1], "{v:e}");
                assert_eq!(
                    line.parse::<f64>().unwrap().to_bits(),
                    v.to_bits(),
                    "{line}"
                );
                assert_eq!(std.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{std}");
            }
        }
        // Ties are rare (a handful of the 20,000 random values).
        assert!(ties < 20, "{ties} ties");
    }

    /// The time column on the grid: `k dt` with the decimals of `dt` (hand-made expectations:
    /// `35 * 0.01` is `0.35000000000000003` in `f64` and prints `0.35`); off the grid, the
    /// shortest round-trip form.
    #[test]
    fn times_print_on_the_sample_grid() {
        let grid = |dt: f64| TimeGrid::new(dt).unwrap();
        assert_eq!(grid(0.01).decimals, 2);
        assert_eq!(grid(0.025).decimals, 3);
        assert_eq!(grid(1.0).decimals, 0);
        assert_eq!(grid(1e-7).decimals, 7);
        assert!(TimeGrid::new(0.0).is_none());
        assert!(TimeGrid::new(f64::NAN).is_none());
        let mut buf = ryu::Buffer::new();
        let at = |g: TimeGrid, t: f64, buf: &mut ryu::Buffer| {
            let mut s = String::new();
            g.push(&mut s, buf, t);
            s
        };
        assert_eq!(
            (35.0_f64 * 0.01).to_bits(),
            0.35000000000000003_f64.to_bits()
        );
        assert_eq!(at(grid(0.01), 35.0 * 0.01, &mut buf), "0.35");
        assert_eq!(at(grid(0.01), 0.0, &mut buf), "0.00");
        assert_eq!(at(grid(0.01), 100.0 * 0.01, &mut buf), "1.00");
        assert_eq!(at(grid(0.01), 4e7 * 0.01, &mut buf), "400000.00");
        assert_eq!(at(grid(0.01), 39_999_999.0 * 0.01, &mut buf), "399999.99");
        assert_eq!(at(grid(0.025), 3.0 * 0.025, &mut buf), "0.075");
        assert_eq!(at(grid(0.01), 0.123, &mut buf), "0.123");
        // Every sample of a run's grid, against the decimal written by hand.
        for k in 0..=10_000u32 {
            let want = format!("{}.{:02}", k / 100, k % 100);
            assert_eq!(at(grid(0.01), f64::from(k) * 0.01, &mut buf), want);
        }
    }

    /// `write_csv` finds the grid of a run's trace; a decimated trace whose last sample is off
    /// its grid keeps the shortest round-trip form for the whole column.
    #[test]
    fn write_csv_uses_the_trace_grid() {
        let times = |tr: &Trace| -> Vec<String> {
            let mut out = Vec::new();
            tr.write_csv(&mut out, &[]).unwrap();
            String::from_utf8(out)
                .unwrap()
                .lines()
                .skip(1)
                .map(|l| l.split(',').next().unwrap().to_string())
                .collect()
        };
        let mut tr = Trace::new(1);
        for k in 0..40 {
            tr.push(&sample(f64::from(k) * 0.01, &[1.0], None));
        }
        assert_eq!(tr.time_grid(), Some(0.01));
        let t = times(&tr);
        assert_eq!(t[35], "0.35");
        assert_eq!(t[0], "0.00");
        let mut d = Decimated::new(1, 10, 36, &[]);
        for k in 0..36 {
            d.record(&sample(f64::from(k) * 0.01, &[1.0], None));
        }
        let dec = d.finish();
        assert_eq!(dec.time_grid(), None);
        assert_eq!(
            times(&dec),
            ["0", "0.1", "0.2", "0.3", "0.35000000000000003"]
        );
    }

    /// A decimated trace keeps samples 0, k, 2k, ... and the last one.
    #[test]
    fn decimation_keeps_the_last_sample() {
        let mut d = Decimated::new(1, 3, 10, &[]);
        for k in 0..8 {
            d.record(&sample(k as f64, &[k as f64], None));
        }
        let tr = d.finish();
        assert_eq!(tr.t(), &[0.0, 3.0, 6.0, 7.0]);
    }

    /// A write error is kept and reported by `finish`, not lost.
    #[test]
    fn write_errors_are_reported() {
        struct Full;
        impl Write for Full {
            fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
                Err(std::io::Error::other("disk full"))
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Err(std::io::Error::other("disk full"))
            }
        }
        let mut w = CsvWriter::new(Full, 1, &[], &[]);
        w.record(&sample(0.0, &[1.0], None));
        assert!(w.finish().is_err());
    }
}
