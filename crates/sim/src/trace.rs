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
    #[inline]
    fn record(&mut self, s: &Sample<'_>) {
        (**self).record(s);
    }
}

impl<A: Recorder, B: Recorder> Recorder for (A, B) {
    #[inline]
    fn record(&mut self, s: &Sample<'_>) {
        self.0.record(s);
        self.1.record(s);
    }
}

impl<A: Recorder, B: Recorder, C: Recorder> Recorder for (A, B, C) {
    #[inline]
    fn record(&mut self, s: &Sample<'_>) {
        self.0.record(s);
        self.1.record(s);
        self.2.record(s);
    }
}

impl<R: Recorder> Recorder for Option<R> {
    #[inline]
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
            if src.len() == len {
                // What every solver's sample has: one copy.
                v.extend_from_slice(src);
            } else {
                v.extend((0..len).map(|j| src.get(j).copied().unwrap_or(f64::NAN)));
            }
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

/// Every `k`-th sample, every sample with a hand-over, and the last one seen, into a [`Trace`]
/// (for plots of long runs; the run's summary takes its hand-overs from it, so none may be
/// dropped).
#[derive(Debug, Clone)]
pub struct Decimated {
    /// The kept samples.
    pub trace: Trace,
    every: usize,
    seen: usize,
    /// The last sample seen (a one-sample scratch reused for every sample, so that recording
    /// allocates nothing), kept at [`Self::finish`] when `pending`.
    last: Trace,
    /// Whether `last` holds a sample that was not kept.
    pending: bool,
}

impl Decimated {
    /// Keeps every `every`-th sample (`every >= 1`; 1 keeps all) of a run of `n` states.
    pub fn new(n: usize, every: usize, expected: usize, plant_names: &[&'static str]) -> Self {
        let every = every.max(1);
        Self {
            trace: Trace::with_capacity(n, expected / every + 2, plant_names),
            every,
            seen: 0,
            last: Trace::with_capacity(n, 1, plant_names),
            pending: false,
        }
    }

    /// The kept samples, with the run's last sample appended if it was not kept.
    pub fn finish(mut self) -> Trace {
        if self.pending
            && let Some(s) = self.last.last()
        {
            self.trace.push(&s);
        }
        self.trace
    }
}

impl Recorder for Decimated {
    fn record(&mut self, s: &Sample<'_>) {
        if self.seen.is_multiple_of(self.every) || s.handover {
            self.trace.push(s);
            self.pending = false;
        } else {
            self.last.clear_samples();
            self.last.push(s);
            self.pending = true;
        }
        self.seen += 1;
    }
}

impl Trace {
    /// Removes every sample, keeping the columns' memory (and the plant's signal names).
    fn clear_samples(&mut self) {
        let Self {
            n: _,
            plant_names: _,
            t,
            r,
            region,
            ref_region,
            stage,
            handover,
            u,
            u_pid,
            u_mrac,
            blend,
            criterion,
            x,
            xm,
            e,
            f,
            k,
            has_params,
            xhat,
            has_xhat,
            ident_a,
            ident_b,
            ident_xn,
            has_ident,
            plant,
        } = self;
        for v in [t, r, u, u_pid, u_mrac, blend, x, xm, e, f, k, xhat] {
            v.clear();
        }
        for v in [ident_a, ident_b, ident_xn, plant] {
            v.clear();
        }
        for v in [region, ref_region] {
            v.clear();
        }
        for v in [handover, has_params, has_xhat, has_ident] {
            v.clear();
        }
        stage.clear();
        criterion.clear();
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
/// fields where a value does not exist (no adaptive parameters, test not evaluated).
///
/// Rows are formatted into a block of [`CsvWriter::BLOCK`] bytes that is written whole (few,
/// large writes); the first I/O error stops the writing and is returned by [`Self::finish`],
/// which also writes the last partial block and flushes. [`Self::spawn`] moves the formatting
/// and the writing to a second thread.
#[derive(Debug)]
pub struct CsvWriter<W: Write> {
    w: W,
    fmt: RowFormat,
    out: Vec<u8>,
    header: Option<String>,
    error: Option<std::io::Error>,
    rows: usize,
}

/// What a row of the CSV holds: the number of states, the optional columns and the time grid.
#[derive(Debug, Clone)]
struct RowFormat {
    n: usize,
    extra: Vec<Signal>,
    /// The number of the plant's own signals.
    plant: usize,
    time: Option<TimeGrid>,
}

/// The sample grid `t_k = k dt` of the time column: `dt` and the number of decimals that print
/// it exactly (2 for 0.01).
#[derive(Debug, Clone, Copy)]
struct TimeGrid {
    dt: f64,
    decimals: usize,
    /// `(10^decimals as f64, 10^decimals)` where the integer fast path of [`Self::push`]
    /// applies (`decimals <= 15`: both exact).
    scale: Option<(f64, u64)>,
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
        // 10^d < 2^53 for d <= 15: exact as an `f64`.
        let scale = u32::try_from(decimals)
            .ok()
            .filter(|&d| d <= 15)
            .map(|d| (10u64.pow(d) as f64, 10u64.pow(d)));
        Some(Self {
            dt,
            decimals,
            scale,
        })
    }

    /// Whether `t` is a grid time `k dt` (to a millionth of `dt`: `k as f64 * dt` for any
    /// `k` a run reaches is far closer).
    fn holds(&self, t: f64) -> bool {
        let k = (t / self.dt).round();
        (t - k * self.dt).abs() <= 1e-6 * self.dt
    }

    /// The integer `c` whose digits `format!("{t:.d$}")` prints (`d` the grid's decimals, the
    /// point `d` digits from the right), where that can be shown cheaply; `None` sends `t` to
    /// the formatting machinery.
    ///
    /// Why it is exact: with `p = 10^d` exact in `f64` (`d <= 15`), `y = fl(t p)` is within
    /// `y 2^-53 < 2^-3` of the real `t 10^d` when `c = round(y) < 2^50`, and `y - c` is exact
    /// (two floats within one half of each other). `|y - c| <= 1/4` then puts the real
    /// `t 10^d` within `3/8 < 1/2` of `c`: `c 10^-d` is the correctly rounded `d`-decimal value
    /// of `t`, which `{:.d$}` prints (exactly, never a tie). Negative times (and `-0.0`, which
    /// prints `-0.00`) take the slow path.
    #[inline]
    fn digits(&self, t: f64) -> Option<u64> {
        let (p, _) = self.scale?;
        if t.is_sign_negative() {
            return None;
        }
        let y = t * p;
        let c = y.round();
        if c < 1_125_899_906_842_624.0 && (y - c).abs() <= 0.25 {
            // `c` is a non-negative integer below 2^50: the cast is exact.
            Some(c as u64)
        } else {
            None
        }
    }

    /// Appends `t`: with the grid's decimals on the grid (`0.35`, not `0.35000000000000003`),
    /// in shortest round-trip form off it.
    fn push(&self, line: &mut Vec<u8>, buf: &mut zmij::Buffer, t: f64) {
        use std::io::Write as _;
        if !self.holds(t) {
            push_num(line, buf, t);
        } else if let (Some(c), Some((_, q))) = (self.digits(t), self.scale) {
            push_uint(line, c / q);
            if self.decimals > 0 {
                line.push(b'.');
                let frac = c % q;
                let mut digits = [b'0'; 15];
                let mut f = frac;
                for d in digits[..self.decimals].iter_mut().rev() {
                    *d = b'0' + (f % 10) as u8;
                    f /= 10;
                }
                line.extend_from_slice(&digits[..self.decimals]);
            }
        } else {
            let _ = write!(line, "{t:.*}", self.decimals);
        }
    }
}

/// Appends the decimal digits of `v` (what `{v}` prints).
#[inline]
fn push_uint(line: &mut Vec<u8>, v: u64) {
    if v < 10 {
        line.push(b'0' + v as u8);
        return;
    }
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    let mut v = v;
    while v > 0 {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
    }
    line.extend_from_slice(&digits[i..]);
}

/// Appends `v` to `line` as [`Num`] prints it (shortest round-trip digits, positional between
/// 1e-5 and 1e16, scientific outside; an exact tie between two shortest decimals may end in the
/// other digit, both reading back as `v`), through `zmij` instead of the formatting machinery:
/// the trace writer's hot path. What it writes is what `ryu` (this writer's formatter before)
/// wrote, byte for byte: `zmij` writes an integer as `20.0` where `Num` writes `20`, so a
/// trailing `.0` is dropped, and a positive exponent as `1e+16` where `ryu` and `Num` write
/// `1e16`, so the `+` is dropped; non-finite values are spelled as `Num` spells them.
#[inline]
fn push_num(line: &mut Vec<u8>, buf: &mut zmij::Buffer, v: f64) {
    if v.is_finite() {
        let s = buf.format_finite(v).as_bytes();
        if let Some(int) = s.strip_suffix(b".0") {
            line.extend_from_slice(int);
        } else if v.abs() >= 1e16
            && let Some(e) = s.iter().position(|&b| b == b'+')
        {
            // Scientific with a positive exponent (only `e+` has a `+`).
            line.extend_from_slice(&s[..e]);
            line.extend_from_slice(&s[e + 1..]);
        } else {
            line.extend_from_slice(s);
        }
    } else if v.is_nan() {
        line.extend_from_slice(b"NaN");
    } else if v > 0.0 {
        line.extend_from_slice(b"inf");
    } else {
        line.extend_from_slice(b"-inf");
    }
}

impl RowFormat {
    /// Appends the row of `s`, with its line feed.
    fn row(&self, line: &mut Vec<u8>, s: &Sample<'_>) {
        let n = self.n;
        let buf = &mut zmij::Buffer::new();
        match &self.time {
            Some(g) => g.push(line, buf, s.t),
            None => push_num(line, buf, s.t),
        }
        line.push(b',');
        push_num(line, buf, s.r);
        line.push(b',');
        push_uint(line, s.region as u64);
        line.push(b',');
        push_uint(line, s.ref_region as u64);
        line.push(b',');
        line.extend_from_slice(s.stage.as_str().as_bytes());
        line.push(b',');
        push_num(line, buf, s.u);
        let mut field = |line: &mut Vec<u8>, v: f64| {
            line.push(b',');
            push_num(line, buf, v);
        };
        for v in s.x.iter().chain(s.xm).chain(s.e) {
            field(line, *v);
        }
        let blanks = |line: &mut Vec<u8>, k: usize| {
            line.resize(line.len() + k, b',');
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
                    None => line.push(b','),
                },
                Signal::Handover => {
                    line.push(b',');
                    line.push(if s.handover { b'1' } else { b'0' });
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
        line.push(b'\n');
    }
}

impl<W: Write> CsvWriter<W> {
    /// The size of the blocks written (1 MiB: large writes cost the kernel less per byte).
    pub const BLOCK: usize = 1 << 20;

    /// A writer of a trace of `n` states with the optional columns `extra` and the plant's own
    /// signals `plant`.
    pub fn new(w: W, n: usize, extra: &[Signal], plant: &[&str]) -> Self {
        Self {
            w,
            fmt: RowFormat {
                n,
                extra: extra.to_vec(),
                plant: plant.len(),
                time: None,
            },
            out: Vec::new(),
            header: Some(csv_header(n, extra, plant)),
            error: None,
            rows: 0,
        }
    }

    /// Prints the time column on the sample grid `t_k = k dt`: every time with the decimals of
    /// `dt` (`0.35` for `k = 35`, `dt = 0.01`, where `35.0 * 0.01` is `0.35000000000000003`),
    /// one fixed-point format for the whole column. A time off the grid, or a `dt` that needs
    /// more than 30 decimals, is printed in shortest round-trip form as without this.
    pub fn with_time_step(mut self, dt: f64) -> Self {
        self.fmt.time = TimeGrid::new(dt);
        self
    }

    /// Formats the rows of `samples` into the block, writing every full block.
    fn write_rows<'a>(&mut self, samples: impl Iterator<Item = Sample<'a>>) {
        for s in samples {
            self.record(&s);
        }
    }

    /// Writes the first `BLOCK` bytes of the block once it holds that many.
    fn write_full_block(&mut self) {
        if self.out.len() < Self::BLOCK {
            return;
        }
        match self.w.write_all(&self.out[..Self::BLOCK]) {
            Ok(()) => {
                self.out.drain(..Self::BLOCK);
            }
            Err(e) => {
                self.error = Some(e);
                self.out = Vec::new();
            }
        }
    }

    /// Flushes and returns the number of rows written, or the first I/O error met.
    ///
    /// # Errors
    /// The first write or flush error.
    pub fn finish(mut self) -> std::io::Result<usize> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        if let Some(h) = self.header.take() {
            self.out.extend_from_slice(h.as_bytes());
            self.out.push(b'\n');
        }
        self.w.write_all(&self.out)?;
        self.w.flush()?;
        Ok(self.rows)
    }
}

impl<W: Write> Recorder for CsvWriter<W> {
    fn record(&mut self, s: &Sample<'_>) {
        if self.error.is_some() {
            return;
        }
        if self.out.capacity() == 0 {
            self.out.reserve_exact(Self::BLOCK + 4096);
        }
        if let Some(h) = self.header.take() {
            self.out.extend_from_slice(h.as_bytes());
            self.out.push(b'\n');
        }
        self.fmt.row(&mut self.out, s);
        self.rows += 1;
        self.write_full_block();
    }
}

/// Samples copied into a block before it is handed to the writing thread of
/// [`CsvWriter::spawn`].
const SAMPLES_PER_BLOCK: usize = 4096;

/// Blocks of samples waiting for the writing thread at most (the bound on the memory the
/// pipe holds: about `(QUEUE + 3) * SAMPLES_PER_BLOCK` samples).
const QUEUE: usize = 4;

impl<W: Write + Send> CsvWriter<W> {
    /// Moves the formatting and the writing to a new thread of `scope`: the returned recorder
    /// copies each sample into a block of `SAMPLES_PER_BLOCK` samples (into reused memory,
    /// no allocation per sample) and hands full blocks over a bounded queue, so the run and the
    /// formatting overlap on two cores and the memory stays bounded (the run waits when the
    /// writer is `QUEUE` blocks behind). The file is the same byte for byte as with
    /// [`CsvWriter`] on the run's thread. After a write error the thread stops and the
    /// recorder drops what it is given; [`CsvThread::finish`] returns the error.
    ///
    /// # Errors
    /// When the thread cannot be started.
    pub fn spawn<'scope>(
        self,
        scope: &'scope std::thread::Scope<'scope, '_>,
    ) -> std::io::Result<CsvThread<'scope>>
    where
        W: 'scope,
    {
        // The blocks have the writer's dimensions (the plant's signals only counted).
        let block = Trace::with_capacity(self.fmt.n, SAMPLES_PER_BLOCK, &vec![""; self.fmt.plant]);
        let (tx, rx) = std::sync::mpsc::sync_channel::<Trace>(QUEUE);
        let (free_tx, free) = std::sync::mpsc::channel::<Trace>();
        let mut w = self;
        let handle = std::thread::Builder::new()
            .name("trace.csv".into())
            .spawn_scoped(scope, move || {
                while let Ok(mut block) = rx.recv() {
                    w.write_rows(block.iter());
                    if w.error.is_some() {
                        break;
                    }
                    block.clear_samples();
                    // The recorder may be gone already (it is finishing): nothing to return.
                    let _ = free_tx.send(block);
                }
                // Closing the queue tells the recorder to stop sending after an error.
                drop(rx);
                w.finish()
            })?;
        Ok(CsvThread {
            tx: Some(tx),
            free,
            block,
            handle,
        })
    }
}

/// The recorder of [`CsvWriter::spawn`]: samples to the thread that writes `trace.csv`.
#[derive(Debug)]
pub struct CsvThread<'scope> {
    /// `None` once the writing thread has stopped (after a write error).
    tx: Option<std::sync::mpsc::SyncSender<Trace>>,
    free: std::sync::mpsc::Receiver<Trace>,
    block: Trace,
    handle: std::thread::ScopedJoinHandle<'scope, std::io::Result<usize>>,
}

impl CsvThread<'_> {
    /// Hands the current block to the writing thread and takes an empty one (one it has
    /// written, or a new one while fewer than `QUEUE + 3` exist).
    fn send(&mut self) {
        let Some(tx) = &self.tx else {
            self.block.clear_samples();
            return;
        };
        let next = self.free.try_recv().unwrap_or_else(|_| {
            Trace::with_capacity(self.block.n, SAMPLES_PER_BLOCK, &self.block.plant_names)
        });
        let full = std::mem::replace(&mut self.block, next);
        if tx.send(full).is_err() {
            self.tx = None;
        }
    }

    /// Hands over the last samples, waits for the thread and returns the number of rows
    /// written, or the first I/O error met.
    ///
    /// # Errors
    /// The first write or flush error; an error if the writing thread panicked.
    pub fn finish(mut self) -> std::io::Result<usize> {
        if !self.block.is_empty() {
            self.send();
        }
        drop(self.tx.take());
        self.handle
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("the trace.csv writer thread failed")))
    }
}

impl Recorder for CsvThread<'_> {
    fn record(&mut self, s: &Sample<'_>) {
        if self.tx.is_none() {
            return;
        }
        self.block.push(s);
        if self.block.len() >= SAMPLES_PER_BLOCK {
            self.send();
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

    /// A decimated copy keeps every hand-over, also one between the kept samples (the run's
    /// summary and report take their hand-overs from it).
    #[test]
    fn decimated_keeps_every_handover() {
        let mut d = Decimated::new(1, 10, 100, &[]);
        for k in 0..100 {
            let mut s = sample(f64::from(k) * 0.01, &[1.0], None);
            s.handover = k == 13 || k == 40;
            d.record(&s);
        }
        let dec = d.finish();
        // Samples 0, 10, ..., 90, the hand-over at 13 (40 is on the grid) and the last, 99.
        assert_eq!(dec.len(), 12);
        assert_eq!(dec.handovers(), vec![(0.13, 1), (0.4, 1)]);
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
        let mut buf = zmij::Buffer::new();
        let mut ties = 0;
        for v in vals {
            let mut line = Vec::new();
            push_num(&mut line, &mut buf, v);
            let line = String::from_utf8(line).unwrap();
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
        let mut buf = zmij::Buffer::new();
        let at = |g: TimeGrid, t: f64, buf: &mut zmij::Buffer| {
            let mut s = Vec::new();
            g.push(&mut s, buf, t);
            String::from_utf8(s).unwrap()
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
            let x = [k as f64];
            let mut s = sample(k as f64, &x, None);
            // No hand-over: a sample with one is always kept (the test below).
            s.handover = false;
            d.record(&s);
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

    /// The integer fast path of the time column prints what `format!("{t:.d$}")` prints (std's
    /// exact fixed-point formatting, an independent implementation): the grid times `k dt` of
    /// several steps, up to the 4e7 samples of a long run and beyond 2^50 (where the fast path
    /// gives way), times accumulated by repeated addition, times off the grid by less than its
    /// tolerance, and the slow path's cases (negative times, `-0.0`, more than 15 decimals).
    #[test]
    fn fast_grid_times_are_std_fixed_point() {
        let mut buf = zmij::Buffer::new();
        let (mut fast, mut slow) = (0usize, 0usize);
        for dt in [
            0.01, 0.001, 0.025, 1e-4, 0.5, 1.0, 0.1, 0.3, 1e-7, 0.002, 2.5e-5, 7.0, 1e-15, 1e-16,
            1e-20,
        ] {
            let g = TimeGrid::new(dt).unwrap();
            let d = g.decimals;
            let mut ts: Vec<f64> = (0..20_000u64)
                .chain(39_999_000..40_001_000)
                .chain([1 << 40, 1 << 49, (1 << 50) - 1, 1 << 50, 1 << 53])
                .map(|k| k as f64 * dt)
                .collect();
            let mut acc = 0.0;
            for _ in 0..20_000 {
                ts.push(acc);
                acc += dt;
            }
            ts.extend([
                -0.0,
                -dt,
                -3.0 * dt,
                dt * (1.0 + 1e-7),
                12_345.0 * dt * (1.0 - 5e-11),
            ]);
            for t in ts {
                if !g.holds(t) {
                    continue;
                }
                match g.digits(t) {
                    Some(_) => fast += 1,
                    None => slow += 1,
                }
                let mut line = Vec::new();
                g.push(&mut line, &mut buf, t);
                assert_eq!(
                    String::from_utf8(line).unwrap(),
                    format!("{t:.d$}"),
                    "t = {t:e}, dt = {dt:e}"
                );
            }
        }
        // Both paths were taken; a run's grid (0.01 s up to 4e7 samples) is all fast.
        assert!(fast > 100_000 && slow > 1_000, "{fast} fast, {slow} slow");
        let g = TimeGrid::new(0.01).unwrap();
        assert!(
            (0..=40_000_000u32)
                .step_by(997)
                .all(|k| g.digits(f64::from(k) * 0.01).is_some())
        );
    }

    /// Samples of every kind: absent and present parameters, estimates, test values and
    /// identifier estimates, a plant signal, NaN and infinite values, two stages; times on the
    /// 0.01 s grid.
    fn feed(rec: &mut dyn Recorder, count: usize) {
        for k in 0..count {
            let kf = k as f64;
            let x = [if k == 17 { f64::NAN } else { kf.sin() }, 1.0 / (kf + 1.0)];
            let xm = [kf * 1e-7, if k == 18 { f64::INFINITY } else { -kf * 3.3 }];
            let e = [xm[0] - x[0], xm[1] - x[1]];
            let f = [kf.cos(), 2.0];
            let a = [0.5, kf];
            let plant = [kf * 0.125];
            rec.record(&Sample {
                t: kf * 0.01,
                r: if k % 3 == 0 { 1.0 } else { -0.5 },
                region: 1 + k % 2,
                ref_region: 1 + (k / 7) % 2,
                stage: if k % 5 == 0 { Stage::Pid } else { Stage::Mrac },
                handover: k % 11 == 0,
                u: kf.sqrt(),
                u_pid: -kf,
                u_mrac: kf * 1e20,
                blend: 0.25,
                criterion: (k % 4 == 0).then_some(kf * 1e-3),
                x: &x,
                xm: &xm,
                e: &e,
                params: (k % 3 != 1).then_some((&f[..], kf * 2.0)),
                xhat: (k % 6 == 0).then_some(&x[..]),
                ident: (k > 9_000).then_some(Ident {
                    a: &a,
                    b: 0.25,
                    xn_hat: -kf,
                }),
                plant: &plant,
            });
        }
    }

    /// Records the size of every write.
    struct Chunks {
        bytes: Vec<u8>,
        writes: Vec<usize>,
    }

    impl Write for Chunks {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.bytes.extend_from_slice(b);
            self.writes.push(b.len());
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// The writer writes whole blocks of `BLOCK` bytes and the rest at `finish`; its bytes are
    /// the header and the rows formatted one at a time; the writing thread of `spawn` writes the
    /// same bytes for a run of several blocks of samples (30,000 samples, about 5 MB).
    #[test]
    fn blocks_and_the_writing_thread_give_the_same_bytes() {
        const ALL: [Signal; 6] = Signal::ALL;
        let count = 30_000;
        let mut w = CsvWriter::new(
            Chunks {
                bytes: Vec::new(),
                writes: Vec::new(),
            },
            2,
            &ALL,
            &["p"],
        )
        .with_time_step(0.01);
        feed(&mut w, count);
        assert_eq!(w.rows, count);
        let Chunks { bytes, writes } = {
            let mut w = w;
            let out = std::mem::take(&mut w.out);
            w.w.write_all(&out).unwrap();
            w.w
        };
        let (last, full) = writes.split_last().unwrap();
        assert!(full.len() >= 4, "{} blocks", full.len());
        assert!(full.iter().all(|&n| n == CsvWriter::<Chunks>::BLOCK));
        assert!(*last < CsvWriter::<Chunks>::BLOCK);
        // Row by row, without blocks.
        let fmt = RowFormat {
            n: 2,
            extra: ALL.to_vec(),
            plant: 1,
            time: TimeGrid::new(0.01),
        };
        let mut rows = (csv_header(2, &ALL, &["p"]) + "\n").into_bytes();
        let mut all = Trace::with_capacity(2, count, &["p"]);
        feed(&mut all, count);
        for s in all.iter() {
            fmt.row(&mut rows, &s);
        }
        assert_eq!(bytes, rows);
        // The same through the writing thread (the plant's column passes through the blocks).
        let mut threaded = Vec::new();
        let written = std::thread::scope(|scope| {
            let mut t = CsvWriter::new(&mut threaded, 2, &ALL, &["p"])
                .with_time_step(0.01)
                .spawn(scope)
                .unwrap();
            feed(&mut t, count);
            t.finish().unwrap()
        });
        assert_eq!(written, count);
        assert_eq!(threaded, rows);
        let text = String::from_utf8(rows).unwrap();
        assert!(text.contains("\n0.17,") && text.contains(",NaN,") && text.contains(",inf,"));
    }

    /// A writing thread that meets an error stops; the run is not held up (it goes on past
    /// the bounded queue) and `finish` returns the error. No sample at all still writes the
    /// header.
    #[test]
    fn the_writing_thread_reports_errors() {
        /// Fails once `left` bytes are written.
        struct Small {
            left: usize,
        }
        impl Write for Small {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                if self.left < b.len() {
                    return Err(std::io::Error::other("no space left"));
                }
                self.left -= b.len();
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let r = std::thread::scope(|scope| {
            let mut t = CsvWriter::new(Small { left: 3 << 20 }, 2, &[], &["p"])
                .spawn(scope)
                .unwrap();
            feed(&mut t, 200_000);
            t.finish()
        });
        let e = r.unwrap_err();
        assert_eq!(e.to_string(), "no space left");
        let mut empty = Vec::new();
        let rows = std::thread::scope(|scope| {
            let t = CsvWriter::new(&mut empty, 1, &[], &[])
                .spawn(scope)
                .unwrap();
            t.finish().unwrap()
        });
        assert_eq!(rows, 0);
        assert_eq!(
            empty,
            b"t,r,region,ref_region,stage,u,x1,xm1,e1,F1,K,xhat1\n"
        );
    }

    /// `push_num` (through `zmij`) writes what the writer wrote through `ryu` before, an
    /// independent implementation of the same shortest round-trip digits: special values,
    /// pseudo-random bit patterns and decimals, values beside the positional range's edges,
    /// and exact ties between two shortest decimals (`m + 0.25` and `m + 0.75` in
    /// `[2^50, 2^51)`, where the spacing of `f64` is 0.25: `...562.2` and `...562.3` are equally
    /// close), where a different rounding rule would show.
    #[test]
    fn numbers_are_written_as_ryu_wrote_them() {
        let ryu_num = |v: f64| -> String {
            if !v.is_finite() {
                return Num(v).to_string();
            }
            let mut b = ryu::Buffer::new();
            let s = b.format_finite(v);
            s.strip_suffix(".0").unwrap_or(s).to_string()
        };
        let mut vals = vec![
            0.0,
            -0.0,
            20.0,
            1e16,
            1e17,
            -1e22,
            9999999999999998.0,
            1e-5,
            9.999999999999999e-6,
            1e-7,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            // An exact tie (the spacing is 0.25 there): `...562.2` and `...562.3`.
            1_658_206_780_088_562_f64 + 0.25,
        ];
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        for k in 0..100_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            vals.push(f64::from_bits(x));
            vals.push((x % 2_000_001) as f64 / 1000.0 - 1000.0);
            vals.push(k as f64 * 0.01);
            let m = (1u64 << 50) + (x >> 14);
            vals.push(m as f64 + 0.25);
            vals.push(m as f64 + 0.75);
        }
        let mut buf = zmij::Buffer::new();
        for v in vals {
            let mut line = Vec::new();
            push_num(&mut line, &mut buf, v);
            assert_eq!(String::from_utf8(line).unwrap(), ryu_num(v), "{v:e}");
        }
    }
}
