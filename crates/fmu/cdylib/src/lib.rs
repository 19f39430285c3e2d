//! The FMI 3.0 and FMI 2.0 co-simulation C API around a pwlctl controller: the binary inside a
//! `.fmu` written by `pwlctl export-fmu` (`docs/fmu.md`).
//!
//! Everything a value means lives in [`pwlctl_fmu_export::model::Model`] (safe Rust, the same
//! variable table as `modelDescription.xml`); this crate converts pointers and statuses. Every
//! entry point
//!
//! * catches panics (a panic unwinding into the host would abort Simulink or Python): the
//!   instance is then marked broken, the error goes to the logger, and only `Reset` and
//!   `FreeInstance` are accepted afterwards;
//! * checks its instance pointer against the set of live instances this library created (null,
//!   freed or foreign pointers are refused, not dereferenced) and every array pointer;
//! * reports every error through the importer's logger.
//!
//! Each instance owns its model behind a mutex and the library has no other mutable global
//! than the set of live instances, so instances in different threads are independent.
//!
//! The binary exports exactly the 75 functions of FMI 3.0 and the 34 of the FMI 2.0 common and
//! co-simulation interfaces; those a co-simulation FMU without events, clocks, states or
//! derivatives does not provide return an error with a message (FMPy refuses a binary that
//! lacks any of them).

pub mod fmi2;
pub mod fmi3;

use std::collections::BTreeSet;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Mutex, PoisonError};

use pwlctl_fmu_export::model::Model;

/// `fmi3OK` / `fmi2OK`.
pub const OK: c_int = 0;
/// `fmi3Warning` / `fmi2Warning`.
pub const WARNING: c_int = 1;
/// `fmi3Discard` / `fmi2Discard`.
pub const DISCARD: c_int = 2;
/// `fmi3Error` / `fmi2Error`.
pub const ERROR: c_int = 3;

/// The FMI 3 logger.
pub type Fmi3Log = unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char);
/// The FMI 2 logger (a printf-like function: messages are passed with `%` doubled).
pub type Fmi2Log =
    unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

/// Where an instance's messages go.
#[derive(Clone, Copy)]
pub(crate) enum Logger {
    V3(Option<Fmi3Log>, *mut c_void),
    V2(Option<Fmi2Log>, *mut c_void),
}

fn category(status: c_int) -> &'static CStr {
    match status {
        OK => c"logEvents",
        WARNING => c"logStatusWarning",
        _ => c"logStatusError",
    }
}

impl Logger {
    /// Sends `message`; errors and warnings always, the rest only with logging on.
    pub(crate) fn log(&self, name: &str, logging_on: bool, status: c_int, message: &str) {
        if status == OK && !logging_on {
            return;
        }
        let clean = |s: &str| CString::new(s.replace('\0', " ")).unwrap_or_default();
        match *self {
            Logger::V3(Some(cb), env) => {
                let msg = clean(message);
                // SAFETY: the importer gave `cb` for this instance; the strings live across the
                // call and are NUL-terminated.
                unsafe { cb(env, status, category(status).as_ptr(), msg.as_ptr()) }
            }
            Logger::V2(Some(cb), env) => {
                let msg = clean(&message.replace('%', "%%"));
                let n = clean(name);
                // SAFETY: as above; `%` is doubled so the printf-like logger reads no argument.
                unsafe {
                    cb(
                        env,
                        n.as_ptr(),
                        status,
                        category(status).as_ptr(),
                        msg.as_ptr(),
                    )
                }
            }
            _ => {}
        }
    }
}

/// One FMU instance.
pub(crate) struct Instance {
    pub(crate) name: String,
    pub(crate) model: Model,
    pub(crate) logger: Logger,
    pub(crate) logging_on: bool,
    pub(crate) broken: bool,
    /// FMI 2's `fmi2SetupExperiment` start time.
    pub(crate) start_time: f64,
}

impl Instance {
    pub(crate) fn log(&self, status: c_int, message: &str) {
        self.logger
            .log(&self.name, self.logging_on, status, message);
    }

    /// Logs a model error and returns `fmi*Error`; passes `Ok` on as `fmi*OK` or, with a
    /// pending warning, `fmi*Warning`.
    pub(crate) fn status<T>(&mut self, func: &str, r: Result<T, String>) -> c_int {
        match r {
            Ok(_) => match self.model.take_warning() {
                Some(w) => {
                    self.log(WARNING, &format!("{func}: {w}"));
                    WARNING
                }
                None => OK,
            },
            Err(e) => {
                self.log(ERROR, &format!("{func}: {e}"));
                ERROR
            }
        }
    }
}

static LIVE: Mutex<BTreeSet<usize>> = Mutex::new(BTreeSet::new());

fn live() -> std::sync::MutexGuard<'static, BTreeSet<usize>> {
    LIVE.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Boxes an instance and returns the pointer the importer holds.
pub(crate) fn register(inst: Instance) -> *mut c_void {
    let p = Box::into_raw(Box::new(Mutex::new(inst)));
    live().insert(p as usize);
    p.cast()
}

/// Frees an instance created by [`register`]; unknown pointers are ignored.
pub(crate) fn free(ptr: *mut c_void) {
    let _ = catch_unwind(|| {
        if ptr.is_null() || !live().remove(&(ptr as usize)) {
            return;
        }
        // SAFETY: `ptr` was in the live set, so it came from `Box::into_raw` in `register` and
        // has not been freed (it is removed from the set first, so only once).
        drop(unsafe { Box::from_raw(ptr.cast::<Mutex<Instance>>()) });
    });
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Runs `f` on the instance behind `ptr`: refuses null and unknown pointers and broken
/// instances (unless `allow_broken`), catches panics.
pub(crate) fn with(
    ptr: *mut c_void,
    func: &str,
    allow_broken: bool,
    f: impl FnOnce(&mut Instance) -> c_int,
) -> c_int {
    let r = catch_unwind(AssertUnwindSafe(|| {
        if ptr.is_null() || !live().contains(&(ptr as usize)) {
            return ERROR;
        }
        // SAFETY: `ptr` is in the live set: a `Box<Mutex<Instance>>` from `register`, not freed.
        // Only shared access is taken; the mutex serialises the calls.
        let cell = unsafe { &*ptr.cast::<Mutex<Instance>>() };
        let mut g = cell.lock().unwrap_or_else(PoisonError::into_inner);
        if g.broken && !allow_broken {
            g.log(
                ERROR,
                &format!("{func}: the instance failed earlier; only reset or free it"),
            );
            return ERROR;
        }
        match catch_unwind(AssertUnwindSafe(|| f(&mut g))) {
            Ok(s) => s,
            Err(p) => {
                g.broken = true;
                let m = format!("{func}: internal error (panic: {})", panic_text(p.as_ref()));
                g.log(ERROR, &m);
                ERROR
            }
        }
    }));
    r.unwrap_or(ERROR)
}

/// A string argument, or `None` for null / non-UTF-8.
///
/// # Safety
/// `s` is null or a NUL-terminated string.
pub(crate) unsafe fn string(s: *const c_char) -> Option<String> {
    if s.is_null() {
        return None;
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(s) }
        .to_str()
        .ok()
        .map(str::to_string)
}

/// A slice of `n` elements at `p` (empty for `n = 0`); `None` for null with `n > 0`.
///
/// # Safety
/// `p` is null or points to `n` valid elements.
pub(crate) unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        return Some(&[]);
    }
    if p.is_null() {
        return None;
    }
    // SAFETY: non-null, `n` elements by the caller's contract.
    Some(unsafe { std::slice::from_raw_parts(p, n) })
}

/// A mutable slice of `n` elements at `p`; `None` for null with `n > 0`.
///
/// # Safety
/// `p` is null or points to `n` writable elements.
pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        return Some(&mut []);
    }
    if p.is_null() {
        return None;
    }
    // SAFETY: non-null, `n` writable elements by the caller's contract.
    Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// Reads values of variables into `out`, converting each with `conv` (`None`: wrong type).
pub(crate) fn get_values<T>(
    inst: &mut Instance,
    func: &str,
    vrs: Option<&[u32]>,
    out: Option<&mut [T]>,
    conv: impl Fn(pwlctl_fmu_export::model::Value) -> Option<T>,
) -> c_int {
    let (Some(vrs), Some(out)) = (vrs, out) else {
        return inst.status::<()>(func, Err("null array".into()));
    };
    if vrs.len() != out.len() {
        return inst.status::<()>(
            func,
            Err(format!(
                "{} value references but {} values (every variable is a scalar)",
                vrs.len(),
                out.len()
            )),
        );
    }
    let mut r = Ok(());
    for (vr, slot) in vrs.iter().zip(out.iter_mut()) {
        match inst.model.get(*vr).and_then(|v| {
            conv(v).ok_or_else(|| format!("value reference {vr} is not of this type"))
        }) {
            Ok(v) => *slot = v,
            Err(e) => {
                r = Err(e);
                break;
            }
        }
    }
    inst.status(func, r)
}

/// Sets variables from `vals`, converting each with `conv`.
pub(crate) fn set_values<T: Copy>(
    inst: &mut Instance,
    func: &str,
    vrs: Option<&[u32]>,
    vals: Option<&[T]>,
    conv: impl Fn(T) -> pwlctl_fmu_export::model::Value,
) -> c_int {
    let (Some(vrs), Some(vals)) = (vrs, vals) else {
        return inst.status::<()>(func, Err("null array".into()));
    };
    if vrs.len() != vals.len() {
        return inst.status::<()>(
            func,
            Err(format!(
                "{} value references but {} values (every variable is a scalar)",
                vrs.len(),
                vals.len()
            )),
        );
    }
    let mut r = Ok(());
    for (vr, v) in vrs.iter().zip(vals) {
        if let Err(e) = inst.model.set(*vr, conv(*v)) {
            r = Err(e);
            break;
        }
    }
    inst.status(func, r)
}

/// The model of the FMU whose resources are in `dir`, or the logged reason.
pub(crate) fn load_model(
    dir: Option<&str>,
    token: Option<&str>,
    logger: &Logger,
    name: &str,
    logging_on: bool,
) -> Option<Model> {
    let fail = |m: String| {
        logger.log(name, logging_on, ERROR, &format!("instantiate: {m}"));
        None
    };
    let Some(dir) = dir else {
        return fail("no resource location given: the FMU needs its resources/ folder".into());
    };
    match Model::from_resources(std::path::Path::new(dir), token) {
        Ok(m) => {
            logger.log(
                name,
                logging_on,
                OK,
                &format!("instantiated from {dir}, period {} s", m.dt()),
            );
            Some(m)
        }
        Err(e) => fail(e),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use pwlctl_fmu_export::model::FmuConfig;
    use pwlctl_sim::scenario::ControllerKind;

    type Messages = Mutex<Vec<(c_int, String)>>;

    unsafe extern "C" fn collect(env: *mut c_void, s: c_int, _c: *const c_char, m: *const c_char) {
        // SAFETY: `env` is the test's `Messages`; `m` a string from `Logger::log`.
        unsafe {
            let msgs = &*(env as *const Messages);
            let text = CStr::from_ptr(m).to_string_lossy().into_owned();
            msgs.lock().unwrap().push((s, text));
        }
    }

    #[test]
    fn a_panic_is_caught_logged_and_only_reset_recovers() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../examples/paper/eq43-case1.toml");
        let (_, _, sc, cfg) =
            pwlctl_fmu_export::resources(&path, Some(ControllerKind::Pid)).unwrap();
        let cfg: FmuConfig = toml::from_str(&cfg).unwrap();
        let msgs = Messages::default();
        let p = register(Instance {
            name: "t".into(),
            model: Model::new(&sc, &cfg).unwrap(),
            logger: Logger::V3(Some(collect), &msgs as *const Messages as *mut c_void),
            logging_on: false,
            broken: false,
            start_time: 0.0,
        });
        assert_eq!(with(p, "f", false, |_| panic!("boom")), ERROR);
        let last = msgs.lock().unwrap().last().cloned().unwrap();
        assert_eq!(last.0, ERROR);
        assert!(last.1.contains("panic: boom"), "{}", last.1);
        // Broken: refused until reset.
        assert_eq!(with(p, "g", false, |_| OK), ERROR);
        assert!(
            msgs.lock()
                .unwrap()
                .last()
                .unwrap()
                .1
                .contains("failed earlier")
        );
        assert_eq!(fmi3::fmi3Reset(p), OK);
        assert_eq!(with(p, "g", false, |_| OK), OK);
        free(p);
        // Freed: refused, not dereferenced.
        assert_eq!(with(p, "g", false, |_| OK), ERROR);
    }

    #[test]
    fn file_uris_become_paths() {
        assert_eq!(fmi2::uri_to_path("file:///tmp/a%20b/res"), "/tmp/a b/res");
        assert_eq!(fmi2::uri_to_path("file:/tmp/x"), "/tmp/x");
        assert_eq!(fmi2::uri_to_path("file://localhost/tmp/x"), "/tmp/x");
        assert_eq!(fmi2::uri_to_path("file:///C:/fmu/res"), "C:/fmu/res");
        assert_eq!(fmi2::uri_to_path("/plain/path"), "/plain/path");
        // A stray `%` is kept.
        assert_eq!(fmi2::uri_to_path("file:///a%zz"), "/a%zz");
    }
}
