//! The built library, loaded with `dlopen` and driven only through its FMI 3.0 and 2.0 C API,
//! against the core's `Sampled::step` over the paper's Case 1 (`eq43`), bit for bit; plus the
//! exported symbol set, the step-size rule, NaN inputs, fixed parameters, bad pointers, bad
//! tokens and two instances in two threads.
//!
//! Reference values: the core's `Sampled::step` in a closed loop with the `eq43` plant gives the
//! inputs `r_k`, `x_k` and the expected outputs; the FMU is fed the same inputs. (The comparison
//! with `pwlctl run`'s own trace is the CI step's, through FMPy.)
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use libloading::Library;
use pwlctl_core::block::{Block, Method, Sampled};
use pwlctl_fmu_export::model::{FmuConfig, Model};
use pwlctl_sim::build::{self, Controller};
use pwlctl_sim::scenario::{ControllerKind, Edit, Scenario};

const OK: c_int = 0;
const WARNING: c_int = 1;
const DISCARD: c_int = 2;
const ERROR: c_int = 3;

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../examples/paper/eq43-case1.toml")
}

/// The cdylib `cargo test` built: next to the test in target/<profile>/deps (where the test
/// build leaves it), else in target/<profile> (where `cargo build` puts it).
fn library_path() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    let name = pwlctl_fmu_export::library_file_name();
    [deps, deps.parent().unwrap()]
        .iter()
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .unwrap_or_else(|| panic!("{name} not built next to {}", exe.display()))
}

fn library() -> Library {
    // SAFETY: our own library; its initialisers are Rust's.
    unsafe { Library::new(library_path()) }.unwrap()
}

/// A folder holding the FMU's resources for `kind`, and the instantiation token.
fn resources(kind: ControllerKind, tag: &str) -> (PathBuf, String, Model) {
    let (_, _, sc_text, cfg_text) =
        pwlctl_fmu_export::resources(&scenario_path(), Some(kind)).unwrap();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("fmu-{tag}"));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("scenario.toml"), &sc_text).unwrap();
    std::fs::write(dir.join("pwlctl.toml"), &cfg_text).unwrap();
    let cfg: FmuConfig = toml::from_str(&cfg_text).unwrap();
    let model = Model::new(&sc_text, &cfg).unwrap();
    (
        dir,
        pwlctl_fmu_export::model::token(&sc_text, &cfg_text),
        model,
    )
}

fn vr(m: &Model, name: &str) -> u32 {
    m.variables().iter().find(|v| v.name == name).unwrap().vr
}

/// `(r, x)` of one sample.
type Input = (f64, [f64; 2]);
/// `(u, region, stage)` of one sample.
type Out = (f64, i32, i32);

struct Reference {
    inputs: Vec<Input>,
    u: Vec<f64>,
    region: Vec<i32>,
    stage: Vec<i32>,
}

/// The paper's closed loop (plant RK4 over each sample with `u` held, the sampled-data
/// controller at each `t_k`), returning the inputs the controller saw and its outputs.
fn closed_loop<B: Block<f64, 2>>(b: B, sc: &Scenario) -> (Vec<Input>, Vec<Out>) {
    let dt = sc.simulation.dt;
    let mut s = Sampled::new(b, Method::Rk4);
    let mut x = nalgebra::Vector2::new(sc.simulation.x0[0], sc.simulation.x0[1]);
    let (mut inputs, mut outs) = (Vec::new(), Vec::new());
    for k in 0..=sc.simulation.steps {
        let r = sc.signal.value(k as f64 * dt);
        let o = s.step(r, &x, dt).unwrap();
        let stage = match o.stage {
            pwlctl_core::Stage::Pid => 0,
            pwlctl_core::Stage::Mrac => 1,
        };
        inputs.push((r, [x[0], x[1]]));
        outs.push((o.u, o.region as i32 + 1, stage));
        // The plant of the region the controller classified x into.
        let (a, bb) = (
            &sc.pwl("test").unwrap().a[o.region],
            &sc.pwl("test").unwrap().b[o.region],
        );
        let f = |x: &nalgebra::Vector2<f64>| {
            nalgebra::Vector2::new(
                a[(0, 0)] * x[0] + a[(0, 1)] * x[1] + bb[0] * o.u,
                a[(1, 0)] * x[0] + a[(1, 1)] * x[1] + bb[1] * o.u,
            )
        };
        let k1 = f(&x);
        let k2 = f(&(x + k1 * (dt / 2.0)));
        let k3 = f(&(x + k2 * (dt / 2.0)));
        let k4 = f(&(x + k3 * dt));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
    (inputs, outs)
}

/// The closed loop of Case 1 with the core's `Sampled::step` (the firmware's form).
fn reference(kind: ControllerKind, edits: &[Edit]) -> Reference {
    let sc = Scenario::load(&scenario_path())
        .unwrap()
        .edited(edits)
        .unwrap();
    let (inputs, out) = match build::controller::<f64, 2>(&sc, kind).unwrap() {
        Controller::Pid(c) => closed_loop(c, &sc),
        Controller::Mrac(c) => closed_loop(c, &sc),
        Controller::Switch(c) => closed_loop(c, &sc),
    };
    assert_eq!(inputs.len(), 4001, "Case 1 has 4001 samples");
    Reference {
        inputs,
        u: out.iter().map(|o| o.0).collect(),
        region: out.iter().map(|o| o.1).collect(),
        stage: out.iter().map(|o| o.2).collect(),
    }
}

// ---- FMI 3 through the C API ----------------------------------------------------------------

type Log3 = unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);
type Inst3 = unsafe extern "C" fn(
    *const c_char,
    *const c_char,
    *const c_char,
    u8,
    u8,
    u8,
    u8,
    *const u32,
    usize,
    *mut c_void,
    Option<Log3>,
    *mut c_void,
) -> *mut c_void;
type Init3 = unsafe extern "C" fn(*mut c_void, u8, f64, f64, u8, f64) -> c_int;
type Unary = unsafe extern "C" fn(*mut c_void) -> c_int;
type Free = unsafe extern "C" fn(*mut c_void);
type SetF64 = unsafe extern "C" fn(*mut c_void, *const u32, usize, *const f64, usize) -> c_int;
type GetF64 = unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut f64, usize) -> c_int;
type GetI32 = unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut i32, usize) -> c_int;
type DoStep3 =
    unsafe extern "C" fn(*mut c_void, f64, f64, u8, *mut u8, *mut u8, *mut u8, *mut f64) -> c_int;

/// Messages the logger received: (status, category, message).
type Messages = Mutex<Vec<(c_int, String, String)>>;

unsafe extern "C" fn log3(env: *mut c_void, status: c_int, cat: *const c_char, msg: *const c_char) {
    // SAFETY: `env` is the `Messages` the test passed; strings from the library.
    unsafe {
        let m = &*(env as *const Messages);
        m.lock().unwrap().push((
            status,
            CStr::from_ptr(cat).to_string_lossy().into_owned(),
            CStr::from_ptr(msg).to_string_lossy().into_owned(),
        ));
    }
}

struct F3<'a> {
    lib: &'a Library,
    inst: *mut c_void,
}

impl<'a> F3<'a> {
    fn sym<T: Copy>(&self, name: &str) -> T {
        let n = CString::new(name).unwrap();
        // SAFETY: the type matches fmi3FunctionTypes.h for `name`.
        unsafe { *self.lib.get::<T>(n.as_bytes_with_nul()).unwrap() }
    }

    fn new(lib: &'a Library, dir: &Path, token: &str, log: &Messages) -> Self {
        let f: Inst3 = {
            // SAFETY: as in `sym`.
            unsafe { *lib.get::<Inst3>(b"fmi3InstantiateCoSimulation\0").unwrap() }
        };
        let name = CString::new("ctl").unwrap();
        let tok = CString::new(token).unwrap();
        let res = CString::new(format!("{}/", dir.display())).unwrap();
        // SAFETY: FMI 3 arguments: strings, no intermediate variables, our logger and env.
        let inst = unsafe {
            f(
                name.as_ptr(),
                tok.as_ptr(),
                res.as_ptr(),
                0,
                0,
                0,
                0,
                std::ptr::null(),
                0,
                log as *const Messages as *mut c_void,
                Some(log3),
                std::ptr::null_mut(),
            )
        };
        Self { lib, inst }
    }

    fn init(&self, start: f64) -> (c_int, c_int) {
        let e: Init3 = self.sym("fmi3EnterInitializationMode");
        let x: Unary = self.sym("fmi3ExitInitializationMode");
        // SAFETY: a live instance.
        unsafe { (e(self.inst, 0, 0.0, start, 0, 0.0), x(self.inst)) }
    }

    fn set(&self, vrs: &[u32], v: &[f64]) -> c_int {
        let f: SetF64 = self.sym("fmi3SetFloat64");
        // SAFETY: arrays of the given lengths.
        unsafe { f(self.inst, vrs.as_ptr(), vrs.len(), v.as_ptr(), v.len()) }
    }

    fn get(&self, vrs: &[u32]) -> (c_int, Vec<f64>) {
        let f: GetF64 = self.sym("fmi3GetFloat64");
        let mut v = vec![0.0; vrs.len()];
        // SAFETY: arrays of the given lengths.
        let s = unsafe { f(self.inst, vrs.as_ptr(), vrs.len(), v.as_mut_ptr(), v.len()) };
        (s, v)
    }

    fn get_i32(&self, vrs: &[u32]) -> (c_int, Vec<i32>) {
        let f: GetI32 = self.sym("fmi3GetInt32");
        let mut v = vec![0; vrs.len()];
        // SAFETY: arrays of the given lengths.
        let s = unsafe { f(self.inst, vrs.as_ptr(), vrs.len(), v.as_mut_ptr(), v.len()) };
        (s, v)
    }

    fn step(&self, t: f64, h: f64) -> (c_int, f64) {
        let f: DoStep3 = self.sym("fmi3DoStep");
        let (mut a, mut b, mut c, mut last) = (9u8, 9u8, 9u8, f64::NAN);
        // SAFETY: a live instance and four writable outputs.
        let s = unsafe { f(self.inst, t, h, 0, &mut a, &mut b, &mut c, &mut last) };
        assert_eq!(
            (a, b, c),
            (0, 0, 0),
            "no events, no termination, no early return"
        );
        (s, last)
    }
}

impl Drop for F3<'_> {
    fn drop(&mut self) {
        let f: Free = self.sym("fmi3FreeInstance");
        // SAFETY: freeing our instance (null is ignored by the library).
        unsafe { f(self.inst) }
    }
}

/// Runs the FMU on the reference's inputs; returns (u, region, stage) per sample.
fn run3(lib: &Library, kind: ControllerKind, tag: &str, refr: &Reference) -> Vec<(f64, i32, i32)> {
    let (dir, token, m) = resources(kind, tag);
    let log = Messages::default();
    let f = F3::new(lib, &dir, &token, &log);
    assert!(!f.inst.is_null(), "{:?}", log.lock().unwrap());
    assert_eq!(f.init(0.0), (OK, OK));
    let inputs = [vr(&m, "r"), vr(&m, "x1"), vr(&m, "x2")];
    let (u, region, stage) = (vr(&m, "u"), vr(&m, "region"), vr(&m, "stage"));
    let dt = 0.01;
    let mut out = Vec::new();
    for (k, (r, x)) in refr.inputs.iter().enumerate() {
        assert_eq!(f.set(&inputs, &[*r, x[0], x[1]]), OK);
        let (s, v) = f.get(&[u]);
        assert_eq!(s, OK);
        let (s, rs) = f.get_i32(&[region, stage]);
        assert_eq!(s, OK);
        out.push((v[0], rs[0], rs[1]));
        // The step size as importers compute it: (k+1) dt - k dt, not exactly dt.
        let t = k as f64 * dt;
        let (s, last) = f.step(t, (k + 1) as f64 * dt - t);
        assert_eq!(s, OK, "{:?}", log.lock().unwrap());
        assert_eq!(last.to_bits(), ((k + 1) as f64 * dt).to_bits());
    }
    out
}

fn assert_same(got: &[(f64, i32, i32)], want: &Reference) {
    assert_eq!(got.len(), want.u.len());
    for (k, g) in got.iter().enumerate() {
        assert_eq!(
            g.0.to_bits(),
            want.u[k].to_bits(),
            "u at sample {k}: {} vs {}",
            g.0,
            want.u[k]
        );
        assert_eq!((g.1, g.2), (want.region[k], want.stage[k]), "sample {k}");
    }
}

#[test]
fn fmi3_reproduces_sampled_step_bit_exactly_over_case_1() {
    let lib = library();
    let refr = reference(ControllerKind::Switch, &[]);
    // The switch controller hands over (stage 1) somewhere in the run: the test sees both laws.
    assert!(refr.stage.contains(&1));
    let got = run3(&lib, ControllerKind::Switch, "fmi3-switch", &refr);
    assert_same(&got, &refr);
}

#[test]
fn two_instances_in_two_threads_are_independent() {
    let lib = library();
    let (rs, rp) = (
        reference(ControllerKind::Switch, &[]),
        reference(ControllerKind::Pid, &[]),
    );
    std::thread::scope(|s| {
        let a = s.spawn(|| run3(&lib, ControllerKind::Switch, "thread-switch", &rs));
        let b = s.spawn(|| run3(&lib, ControllerKind::Pid, "thread-pid", &rp));
        assert_same(&a.join().unwrap(), &rs);
        assert_same(&b.join().unwrap(), &rp);
    });
}

#[test]
fn fmi3_refuses_steps_that_are_not_whole_periods_and_logs_why() {
    let lib = library();
    let (dir, token, _) = resources(ControllerKind::Switch, "fmi3-steps");
    let log = Messages::default();
    let f = F3::new(&lib, &dir, &token, &log);
    assert_eq!(f.init(0.0), (OK, OK));
    assert_eq!(f.step(0.0, 0.015).0, ERROR);
    let msgs = log.lock().unwrap().clone();
    let last = msgs.last().unwrap();
    assert_eq!((last.0, last.1.as_str()), (ERROR, "logStatusError"));
    assert!(last.2.contains("not a whole number"), "{}", last.2);
    // Nothing was done: the FMU is still at t = 0; three periods at once are fine.
    assert_eq!(f.step(0.0, 0.03), (OK, 0.03));
    // A communication point that is not the FMU's time is refused.
    assert_eq!(f.step(0.05, 0.01).0, ERROR);
}

#[test]
fn nan_inputs_follow_the_cores_fault_behaviour() {
    let lib = library();
    let refr = reference(ControllerKind::Switch, &[]);
    let (dir, token, m) = resources(ControllerKind::Switch, "fmi3-nan");
    let log = Messages::default();
    let f = F3::new(&lib, &dir, &token, &log);
    assert_eq!(f.init(0.0), (OK, OK));
    let inputs = [vr(&m, "r"), vr(&m, "x1"), vr(&m, "x2")];
    let u = vr(&m, "u");
    let dt = 0.01;
    for (k, (r, x)) in refr.inputs.iter().take(300).enumerate() {
        let t = k as f64 * dt;
        if k == 150 {
            // A NaN measurement: the controller refuses the sample (the core's StepError),
            // the outputs keep their last values with a warning, doStep is discarded and
            // the state and time are unchanged.
            assert_eq!(f.set(&inputs, &[*r, f64::NAN, x[1]]), OK);
            let (s, v) = f.get(&[u]);
            assert_eq!(s, WARNING);
            assert_eq!(v[0].to_bits(), refr.u[k - 1].to_bits());
            assert_eq!(f.step(t, dt), (DISCARD, t));
            let msgs = log.lock().unwrap().clone();
            assert!(
                msgs.iter()
                    .any(|m| m.0 == DISCARD && m.2.contains("refused"))
            );
        }
        assert_eq!(f.set(&inputs, &[*r, x[0], x[1]]), OK);
        let (s, v) = f.get(&[u]);
        assert_eq!(s, OK);
        assert_eq!(v[0].to_bits(), refr.u[k].to_bits(), "sample {k}");
        assert_eq!(f.step(t, dt).0, OK);
    }
}

#[test]
fn parameters_are_set_before_initialization_ends_and_fixed_after() {
    let lib = library();
    // Reference: the scenario with kp of region 1 changed in the file.
    let kp = toml::Value::Array(vec![toml::Value::Float(25.0), toml::Value::Float(1.0)]);
    let refr = reference(
        ControllerKind::Pid,
        &[Edit::Set("controller.pid.region[0].kp".into(), kp)],
    );
    // The change matters: the commands differ from the unchanged scenario's.
    let plain = reference(ControllerKind::Pid, &[]);
    assert!(
        plain
            .u
            .iter()
            .zip(&refr.u)
            .any(|(a, b)| a.to_bits() != b.to_bits())
    );
    let (dir, token, m) = resources(ControllerKind::Pid, "fmi3-param");
    let log = Messages::default();
    let f = F3::new(&lib, &dir, &token, &log);
    let p = vr(&m, "controller.pid.region[0].kp[0]");
    assert_eq!(f.get(&[p]), (OK, vec![20.0]));
    assert_eq!(f.set(&[p], &[25.0]), OK);
    assert_eq!(f.init(0.0), (OK, OK));
    // Other parameters than the PID gains are fixed after initialization.
    assert_eq!(f.set(&[vr(&m, "controller.pid.u_max")], &[30.0]), ERROR);
    assert!(log.lock().unwrap().last().unwrap().2.contains("fixed"));
    let inputs = [vr(&m, "r"), vr(&m, "x1"), vr(&m, "x2")];
    let u = vr(&m, "u");
    for (k, (r, x)) in refr.inputs.iter().enumerate() {
        assert_eq!(f.set(&inputs, &[*r, x[0], x[1]]), OK);
        assert_eq!(
            f.get(&[u]).1[0].to_bits(),
            refr.u[k].to_bits(),
            "sample {k}"
        );
        assert_eq!(f.step(k as f64 * 0.01, 0.01).0, OK);
    }
}

#[test]
fn a_parameter_the_controller_refuses_is_an_error_naming_its_key() {
    let lib = library();
    let (dir, token, m) = resources(ControllerKind::Switch, "fmi3-badparam");
    let log = Messages::default();
    let f = F3::new(&lib, &dir, &token, &log);
    // A P matrix that is not positive definite.
    assert_eq!(
        f.set(&[vr(&m, "controller.mrac.region[0].p[0][0]")], &[-3.0]),
        OK
    );
    let (enter, exit) = f.init(0.0);
    assert_eq!((enter, exit), (OK, ERROR));
    let msg = log.lock().unwrap().last().unwrap().2.clone();
    assert!(msg.contains("controller.mrac.region[0].p"), "{msg}");
}

#[test]
fn bad_tokens_pointers_and_types_are_refused_without_crashing() {
    let lib = library();
    let (dir, _, m) = resources(ControllerKind::Switch, "fmi3-bad");
    let log = Messages::default();
    let f = F3::new(&lib, &dir, "{not-this-fmu}", &log);
    assert!(f.inst.is_null());
    assert!(log.lock().unwrap().last().unwrap().2.contains("token"));
    // A null or foreign instance pointer: an error, never a dereference.
    let x: Unary = f.sym("fmi3ExitInitializationMode");
    let mut junk = [0u64; 8];
    // SAFETY: the library must not dereference pointers it did not create.
    unsafe {
        assert_eq!(x(std::ptr::null_mut()), ERROR);
        assert_eq!(x(junk.as_mut_ptr().cast()), ERROR);
    }
    // A freed instance.
    let (dir, token, _) = resources(ControllerKind::Switch, "fmi3-freed");
    let g = F3::new(&lib, &dir, &token, &log);
    let free: Free = g.sym("fmi3FreeInstance");
    let p = g.inst;
    // SAFETY: freeing it once; the later calls must be refused.
    unsafe { free(p) };
    // SAFETY: as above.
    unsafe { assert_eq!(x(p), ERROR) };
    std::mem::forget(g);
    // Setting an output, or a Float64 as an Int32, is an error.
    let (dir, token, _) = resources(ControllerKind::Switch, "fmi3-types");
    let h = F3::new(&lib, &dir, &token, &log);
    assert_eq!(h.set(&[vr(&m, "u")], &[1.0]), ERROR);
    assert_eq!(h.get_i32(&[vr(&m, "u")]).0, ERROR);
    assert_eq!(h.get(&[9999]).0, ERROR);
    // Array lengths that disagree.
    let set: SetF64 = h.sym("fmi3SetFloat64");
    // SAFETY: one value reference, two values: the library must refuse, reading neither past.
    unsafe {
        assert_eq!(
            set(h.inst, [1u32].as_ptr(), 1, [0.0, 0.0].as_ptr(), 2),
            ERROR
        );
        assert_eq!(set(h.inst, std::ptr::null(), 1, std::ptr::null(), 1), ERROR);
    }
    // Model Exchange is not offered.
    let me: unsafe extern "C" fn(
        *const c_char,
        *const c_char,
        *const c_char,
        u8,
        u8,
        *mut c_void,
        Option<Log3>,
    ) -> *mut c_void = h.sym("fmi3InstantiateModelExchange");
    // SAFETY: FMI 3 arguments.
    let p = unsafe {
        me(
            c"x".as_ptr(),
            c"t".as_ptr(),
            c"/".as_ptr(),
            0,
            0,
            &log as *const Messages as *mut c_void,
            Some(log3),
        )
    };
    assert!(p.is_null());
}

// ---- FMI 2 through the C API ----------------------------------------------------------------

/// FMI 2's logger is variadic; with every argument fixed (the library passes none after the
/// message) a non-variadic function has the same calling convention on the platforms FMI 2
/// supports here (x86-64 and aarch64 System V).
unsafe extern "C" fn log2(
    env: *mut c_void,
    _name: *const c_char,
    status: c_int,
    cat: *const c_char,
    msg: *const c_char,
) {
    // SAFETY: as `log3`.
    unsafe { log3(env, status, cat, msg) }
}

#[repr(C)]
struct Callbacks {
    logger: *const c_void,
    allocate: *const c_void,
    free: *const c_void,
    step_finished: *const c_void,
    env: *mut c_void,
}

type Inst2 = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const Callbacks,
    c_int,
    c_int,
) -> *mut c_void;

fn sym2<T: Copy>(lib: &Library, name: &str) -> T {
    let n = CString::new(name).unwrap();
    // SAFETY: the type matches fmi2FunctionTypes.h for `name`.
    unsafe { *lib.get::<T>(n.as_bytes_with_nul()).unwrap() }
}

#[test]
fn fmi2_reproduces_sampled_step_bit_exactly_over_case_1() {
    let lib = library();
    let refr = reference(ControllerKind::Switch, &[]);
    let (dir, token, m) = resources(ControllerKind::Switch, "fmi2-switch");
    let log = Messages::default();
    let cb = Callbacks {
        logger: log2 as *const c_void,
        allocate: std::ptr::null(),
        free: std::ptr::null(),
        step_finished: std::ptr::null(),
        env: &log as *const Messages as *mut c_void,
    };
    let inst: Inst2 = sym2(&lib, "fmi2Instantiate");
    let uri = CString::new(format!("file://{}", dir.display()).replace(' ', "%20")).unwrap();
    let tok = CString::new(token).unwrap();
    // SAFETY: FMI 2 arguments; `cb` outlives the instance.
    let c = unsafe { inst(c"ctl".as_ptr(), 1, tok.as_ptr(), uri.as_ptr(), &cb, 0, 0) };
    assert!(!c.is_null(), "{:?}", log.lock().unwrap());
    let setup: unsafe extern "C" fn(*mut c_void, c_int, f64, f64, c_int, f64) -> c_int =
        sym2(&lib, "fmi2SetupExperiment");
    let enter: Unary = sym2(&lib, "fmi2EnterInitializationMode");
    let exit: Unary = sym2(&lib, "fmi2ExitInitializationMode");
    let set: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const f64) -> c_int =
        sym2(&lib, "fmi2SetReal");
    let get: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut f64) -> c_int =
        sym2(&lib, "fmi2GetReal");
    let get_int: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut c_int) -> c_int =
        sym2(&lib, "fmi2GetInteger");
    let step: unsafe extern "C" fn(*mut c_void, f64, f64, c_int) -> c_int =
        sym2(&lib, "fmi2DoStep");
    let status: unsafe extern "C" fn(*mut c_void, c_int, *mut f64) -> c_int =
        sym2(&lib, "fmi2GetRealStatus");
    let free: Free = sym2(&lib, "fmi2FreeInstance");
    let inputs = [vr(&m, "r"), vr(&m, "x1"), vr(&m, "x2")];
    let outs = [vr(&m, "u")];
    let ints = [vr(&m, "region"), vr(&m, "stage")];
    let dt = 0.01;
    let mut got = Vec::new();
    // SAFETY: a live instance, arrays of the lengths given.
    unsafe {
        assert_eq!(setup(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(enter(c), OK);
        assert_eq!(exit(c), OK);
        for (k, (r, x)) in refr.inputs.iter().enumerate() {
            assert_eq!(set(c, inputs.as_ptr(), 3, [*r, x[0], x[1]].as_ptr()), OK);
            let mut u = [0.0];
            let mut rs = [0; 2];
            assert_eq!(get(c, outs.as_ptr(), 1, u.as_mut_ptr()), OK);
            assert_eq!(get_int(c, ints.as_ptr(), 2, rs.as_mut_ptr()), OK);
            got.push((u[0], rs[0], rs[1]));
            let t = k as f64 * dt;
            assert_eq!(step(c, t, (k + 1) as f64 * dt - t, 1), OK);
        }
        // A step that is not a whole number of periods: an error through the logger.
        let t = refr.inputs.len() as f64 * dt;
        assert_eq!(step(c, t, 0.5 * dt, 1), ERROR);
        let msg = log.lock().unwrap().last().unwrap().clone();
        assert_eq!(msg.0, ERROR);
        assert!(msg.2.contains("not a whole number"), "{}", msg.2);
        let mut last = 0.0;
        assert_eq!(status(c, 2, &mut last), OK);
        assert_eq!(last.to_bits(), t.to_bits());
        free(c);
        // Model exchange is refused.
        assert!(inst(c"me".as_ptr(), 0, tok.as_ptr(), uri.as_ptr(), &cb, 0, 0).is_null());
    }
    assert_same(&got, &refr);
}

// ---- The exported symbols -------------------------------------------------------------------

/// The 75 functions of FMI 3.0 (`fmi3Functions.h` of the standard, in its order).
const FMI3: [&str; 75] = [
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateModelExchange",
    "fmi3InstantiateCoSimulation",
    "fmi3InstantiateScheduledExecution",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3EnterEventMode",
    "fmi3Terminate",
    "fmi3Reset",
    "fmi3GetFloat32",
    "fmi3GetFloat64",
    "fmi3GetInt8",
    "fmi3GetUInt8",
    "fmi3GetInt16",
    "fmi3GetUInt16",
    "fmi3GetInt32",
    "fmi3GetUInt32",
    "fmi3GetInt64",
    "fmi3GetUInt64",
    "fmi3GetBoolean",
    "fmi3GetString",
    "fmi3GetBinary",
    "fmi3GetClock",
    "fmi3SetFloat32",
    "fmi3SetFloat64",
    "fmi3SetInt8",
    "fmi3SetUInt8",
    "fmi3SetInt16",
    "fmi3SetUInt16",
    "fmi3SetInt32",
    "fmi3SetUInt32",
    "fmi3SetInt64",
    "fmi3SetUInt64",
    "fmi3SetBoolean",
    "fmi3SetString",
    "fmi3SetBinary",
    "fmi3SetClock",
    "fmi3GetNumberOfVariableDependencies",
    "fmi3GetVariableDependencies",
    "fmi3GetFMUState",
    "fmi3SetFMUState",
    "fmi3FreeFMUState",
    "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState",
    "fmi3DeserializeFMUState",
    "fmi3GetDirectionalDerivative",
    "fmi3GetAdjointDerivative",
    "fmi3EnterConfigurationMode",
    "fmi3ExitConfigurationMode",
    "fmi3GetIntervalDecimal",
    "fmi3GetIntervalFraction",
    "fmi3GetShiftDecimal",
    "fmi3GetShiftFraction",
    "fmi3SetIntervalDecimal",
    "fmi3SetIntervalFraction",
    "fmi3SetShiftDecimal",
    "fmi3SetShiftFraction",
    "fmi3EvaluateDiscreteStates",
    "fmi3UpdateDiscreteStates",
    "fmi3EnterContinuousTimeMode",
    "fmi3CompletedIntegratorStep",
    "fmi3SetTime",
    "fmi3SetContinuousStates",
    "fmi3GetContinuousStateDerivatives",
    "fmi3GetEventIndicators",
    "fmi3GetContinuousStates",
    "fmi3GetNominalsOfContinuousStates",
    "fmi3GetNumberOfEventIndicators",
    "fmi3GetNumberOfContinuousStates",
    "fmi3EnterStepMode",
    "fmi3GetOutputDerivatives",
    "fmi3DoStep",
    "fmi3ActivateModelPartition",
];

/// The 34 functions of FMI 2.0's common and co-simulation interfaces (`fmi2Functions.h`).
const FMI2: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

#[cfg(target_os = "linux")]
#[test]
fn exactly_the_standards_functions_are_exported() {
    let so = library_path();
    let out = std::process::Command::new("nm")
        .args(["-D", "--defined-only", "--format=posix"])
        .arg(&so)
        .output()
        .expect("`nm` (binutils) lists the dynamic symbols");
    assert!(out.status.success());
    let mut got: Vec<String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect();
    got.sort();
    let mut want: Vec<String> = FMI3.iter().chain(&FMI2).map(|s| s.to_string()).collect();
    want.sort();
    want.dedup();
    assert_eq!(want.len(), 109);
    assert_eq!(got, want);
}

#[test]
fn pid_gains_are_tunable_between_steps_with_the_cores_bumpless_retune() {
    let lib = library();
    let sc = Scenario::load(&scenario_path()).unwrap();
    let kp = toml::Value::Array(vec![toml::Value::Float(25.0), toml::Value::Float(1.0)]);
    let tuned = sc
        .edited(&[Edit::Set("controller.pid.region[0].kp".into(), kp)])
        .unwrap();
    let gains =
        build::pid_spec::<f64, 2, { build::L }>(tuned.controller.pid.as_ref().unwrap()).gains;
    // Reference: the core's Sampled<Pid> in the closed loop, retuned before sample 2000.
    let Controller::Pid(c) = build::controller::<f64, 2>(&sc, ControllerKind::Pid).unwrap() else {
        panic!("a PID controller")
    };
    let plain = closed_loop(c, &sc).1;
    let mut s = Sampled::new(c, Method::Rk4);
    let dt = sc.simulation.dt;
    let mut x = nalgebra::Vector2::new(0.0, 0.0);
    let mut want = Vec::new();
    let mut inputs = Vec::new();
    for k in 0..=sc.simulation.steps {
        if k == 2000 {
            s.retune(gains).unwrap();
        }
        let r = sc.signal.value(k as f64 * dt);
        let o = s.step(r, &x, dt).unwrap();
        inputs.push((r, [x[0], x[1]]));
        want.push(o.u);
        let (a, b) = (
            &sc.pwl("test").unwrap().a[o.region],
            &sc.pwl("test").unwrap().b[o.region],
        );
        let f = |x: &nalgebra::Vector2<f64>| {
            nalgebra::Vector2::new(
                a[(0, 0)] * x[0] + a[(0, 1)] * x[1] + b[0] * o.u,
                a[(1, 0)] * x[0] + a[(1, 1)] * x[1] + b[1] * o.u,
            )
        };
        let k1 = f(&x);
        let k2 = f(&(x + k1 * (dt / 2.0)));
        let k3 = f(&(x + k2 * (dt / 2.0)));
        let k4 = f(&(x + k3 * dt));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
    }
    // The retune matters: the commands after it differ from the untuned run's.
    assert!((2001..4001).any(|k| want[k].to_bits() != plain[k].0.to_bits()));
    let (dir, token, m) = resources(ControllerKind::Pid, "fmi3-tunable");
    let log = Messages::default();
    let f = F3::new(&lib, &dir, &token, &log);
    assert_eq!(f.init(0.0), (OK, OK));
    let (ins, u) = ([vr(&m, "r"), vr(&m, "x1"), vr(&m, "x2")], vr(&m, "u"));
    let p = vr(&m, "controller.pid.region[0].kp[0]");
    for (k, (r, x)) in inputs.iter().enumerate() {
        if k == 2000 {
            assert_eq!(f.set(&[p], &[25.0]), OK, "{:?}", log.lock().unwrap());
            // A fixed parameter stays fixed.
            assert_eq!(f.set(&[vr(&m, "controller.pid.u_max")], &[1.0]), ERROR);
        }
        assert_eq!(f.set(&ins, &[*r, x[0], x[1]]), OK);
        assert_eq!(f.get(&[u]).1[0].to_bits(), want[k].to_bits(), "sample {k}");
        assert_eq!(f.step(k as f64 * dt, dt).0, OK);
    }
}
