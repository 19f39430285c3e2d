//! The 34 functions of the FMI 2.0 common and co-simulation C API (`fmi2Functions.h`).
//!
//! Types: `fmi2Component` = `*mut c_void`, `fmi2Status` = `c_int`, `fmi2Boolean` = `c_int`,
//! `fmi2Real` = `f64`, `fmi2Integer` = `c_int`, `fmi2ValueReference` = `u32`.

use std::ffi::{c_char, c_int, c_void};

use pwlctl_fmu_export::model::{StepOutcome, Value};

use crate::{
    DISCARD, ERROR, Fmi2Log, Instance, Logger, OK, free, get_values, load_model, register,
    set_values, slice, slice_mut, string, with,
};

macro_rules! safety {
    () => {
        "# Safety\nFMI 2.0 calling rules: `c` comes from `fmi2Instantiate` (anything else is \
         refused, not dereferenced), array arguments hold the counts given, strings are \
         NUL-terminated."
    };
}

macro_rules! unsupported {
    ($name:ident ( $($arg:ident : $ty:ty),* ) $what:literal) => {
        #[doc = concat!("`", stringify!($name), "`: not provided by this FMU (", $what,
                        "); logs and returns `fmi2Error`.")]
        #[unsafe(no_mangle)]
        pub extern "C" fn $name(c: *mut c_void $(, $arg: $ty)*) -> c_int {
            $( let _ = $arg; )*
            with(c, stringify!($name), false, |i| {
                i.log(ERROR, concat!(stringify!($name), ": not provided (", $what, ")"));
                ERROR
            })
        }
    };
}

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct CallbackFunctions {
    /// The logger.
    pub logger: Option<Fmi2Log>,
    /// `allocateMemory` (not used).
    pub allocate_memory: *mut c_void,
    /// `freeMemory` (not used).
    pub free_memory: *mut c_void,
    /// `stepFinished` (not used: steps are synchronous).
    pub step_finished: *mut c_void,
    /// Passed back to the logger.
    pub component_environment: *mut c_void,
}

/// `fmi2GetTypesPlatform`: `"default"`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// `fmi2GetVersion`: `"2.0"`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// `fmi2SetDebugLogging`: informational messages on or off (errors and warnings always go out).
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    logging_on: c_int,
    n_categories: usize,
    categories: *const *const c_char,
) -> c_int {
    let _ = (n_categories, categories);
    with(c, "fmi2SetDebugLogging", true, |i| {
        i.logging_on = logging_on != 0;
        OK
    })
}

/// The local path of a `file:` URI (`file:///a/b`, `file:/a/b`, `file://localhost/a/b`),
/// percent-decoded; a plain path is returned as it is.
pub fn uri_to_path(uri: &str) -> String {
    let rest = if let Some(r) = uri.strip_prefix("file://localhost/") {
        format!("/{r}")
    } else if let Some(r) = uri.strip_prefix("file://") {
        r.to_string()
    } else if let Some(r) = uri.strip_prefix("file:") {
        r.to_string()
    } else {
        return uri.to_string();
    };
    // `/C:/x` is a Windows drive path.
    let b = rest.as_bytes();
    let rest = if b.len() > 2 && b[0] == b'/' && b[2] == b':' && b[1].is_ascii_alphabetic() {
        rest[1..].to_string()
    } else {
        rest
    };
    let mut out = Vec::with_capacity(rest.len());
    let bytes = rest.as_bytes();
    let mut k = 0;
    while k < bytes.len() {
        if bytes[k] == b'%'
            && let Some(hex) = bytes.get(k + 1..k + 3)
            && let Some(v) = std::str::from_utf8(hex)
                .ok()
                .and_then(|h| u8::from_str_radix(h, 16).ok())
        {
            out.push(v);
            k += 3;
        } else {
            out.push(bytes[k]);
            k += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// `fmi2Instantiate` (co-simulation only): reads `resources/` from `fmuResourceLocation` (a
/// `file:` URI), checks the GUID against it and builds the controller; null (with the reason
/// logged) on any failure.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    let _ = visible;
    std::panic::catch_unwind(|| {
        // SAFETY: null or a pointer to the importer's callback struct (FMI 2.0); copied here.
        let cb = unsafe { functions.as_ref() }.copied();
        let logger = Logger::V2(
            cb.and_then(|c| c.logger),
            cb.map_or(std::ptr::null_mut(), |c| c.component_environment),
        );
        // SAFETY: NUL-terminated strings or null (FMI 2.0).
        let (name, guid, loc) =
            unsafe { (string(instance_name), string(guid), string(resource_location)) };
        let name = name.unwrap_or_else(|| "pwlctl".into());
        let on = logging_on != 0;
        if fmu_type != 1 {
            logger.log(
                &name,
                on,
                ERROR,
                "fmi2Instantiate: this FMU supports co-simulation only (fmuType must be fmi2CoSimulation)",
            );
            return std::ptr::null_mut();
        }
        let dir = loc.as_deref().map(uri_to_path);
        match load_model(dir.as_deref(), guid.as_deref(), &logger, &name, on) {
            Some(model) => register(Instance {
                name,
                model,
                logger,
                logging_on: on,
                broken: false,
                start_time: 0.0,
            }),
            None => std::ptr::null_mut(),
        }
    })
    .unwrap_or(std::ptr::null_mut())
}

/// `fmi2FreeInstance`; unknown and null pointers are ignored.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    free(c);
}

/// `fmi2SetupExperiment`: records the start time; tolerance and stop time are not used.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    tolerance_defined: c_int,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: c_int,
    stop_time: f64,
) -> c_int {
    let _ = (tolerance_defined, tolerance, stop_time_defined, stop_time);
    with(c, "fmi2SetupExperiment", false, |i| {
        i.start_time = start_time;
        OK
    })
}

/// `fmi2EnterInitializationMode`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> c_int {
    with(c, "fmi2EnterInitializationMode", false, |i| {
        let r = i.model.enter_initialization(i.start_time);
        i.status("fmi2EnterInitializationMode", r)
    })
}

/// `fmi2ExitInitializationMode`: builds the controller with the parameters set.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> c_int {
    with(c, "fmi2ExitInitializationMode", false, |i| {
        let r = i.model.exit_initialization();
        i.status("fmi2ExitInitializationMode", r)
    })
}

/// `fmi2Terminate`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2Terminate(c: *mut c_void) -> c_int {
    with(c, "fmi2Terminate", false, |i| {
        i.model.terminate();
        OK
    })
}

/// `fmi2Reset`: back to the state after instantiation (also clears a failed instance).
#[unsafe(no_mangle)]
pub extern "C" fn fmi2Reset(c: *mut c_void) -> c_int {
    with(c, "fmi2Reset", true, |i| {
        let r = i.model.reset();
        if r.is_ok() {
            i.broken = false;
            i.start_time = 0.0;
        }
        i.status("fmi2Reset", r)
    })
}

/// `fmi2GetReal`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *mut f64,
) -> c_int {
    with(c, "fmi2GetReal", false, |i| {
        // SAFETY: arrays of `n` elements (FMI 2.0), null checked.
        let (v, o) = unsafe { (slice(vrs, n), slice_mut(values, n)) };
        get_values(i, "fmi2GetReal", v, o, |x| match x {
            Value::Float64(f) => Some(f),
            _ => None,
        })
    })
}

/// `fmi2GetInteger`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *mut c_int,
) -> c_int {
    with(c, "fmi2GetInteger", false, |i| {
        // SAFETY: arrays of `n` elements (FMI 2.0), null checked.
        let (v, o) = unsafe { (slice(vrs, n), slice_mut(values, n)) };
        get_values(i, "fmi2GetInteger", v, o, |x| match x {
            Value::Int32(k) => Some(k),
            _ => None,
        })
    })
}

/// `fmi2GetBoolean`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *mut c_int,
) -> c_int {
    with(c, "fmi2GetBoolean", false, |i| {
        // SAFETY: arrays of `n` elements (FMI 2.0), null checked.
        let (v, o) = unsafe { (slice(vrs, n), slice_mut(values, n)) };
        get_values(i, "fmi2GetBoolean", v, o, |x| match x {
            Value::Boolean(b) => Some(c_int::from(b)),
            _ => None,
        })
    })
}

/// `fmi2GetString`: this FMU has no String variables.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetString(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *mut *const c_char,
) -> c_int {
    let _ = (vrs, values);
    no_strings(c, "fmi2GetString", n)
}

/// `fmi2SetReal`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *const f64,
) -> c_int {
    with(c, "fmi2SetReal", false, |i| {
        // SAFETY: arrays of `n` elements (FMI 2.0), null checked.
        let (v, x) = unsafe { (slice(vrs, n), slice(values, n)) };
        set_values(i, "fmi2SetReal", v, x, Value::Float64)
    })
}

/// `fmi2SetInteger`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *const c_int,
) -> c_int {
    with(c, "fmi2SetInteger", false, |i| {
        // SAFETY: arrays of `n` elements (FMI 2.0), null checked.
        let (v, x) = unsafe { (slice(vrs, n), slice(values, n)) };
        set_values(i, "fmi2SetInteger", v, x, Value::Int32)
    })
}

/// `fmi2SetBoolean`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *const c_int,
) -> c_int {
    with(c, "fmi2SetBoolean", false, |i| {
        // SAFETY: arrays of `n` elements (FMI 2.0), null checked.
        let (v, x) = unsafe { (slice(vrs, n), slice(values, n)) };
        set_values(i, "fmi2SetBoolean", v, x, |b| Value::Boolean(b != 0))
    })
}

/// `fmi2SetString`: this FMU has no String variables.
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetString(
    c: *mut c_void,
    vrs: *const u32,
    n: usize,
    values: *const *const c_char,
) -> c_int {
    let _ = (vrs, values);
    no_strings(c, "fmi2SetString", n)
}

fn no_strings(c: *mut c_void, func: &str, n: usize) -> c_int {
    with(c, func, false, |i| {
        if n == 0 {
            return OK;
        }
        i.log(ERROR, &format!("{func}: this FMU has no String variables"));
        ERROR
    })
}

unsupported!(fmi2GetFMUstate(state: *mut *mut c_void) "canGetAndSetFMUstate is false");
unsupported!(fmi2SetFMUstate(state: *mut c_void) "canGetAndSetFMUstate is false");
unsupported!(fmi2FreeFMUstate(state: *mut *mut c_void) "canGetAndSetFMUstate is false");
unsupported!(fmi2SerializedFMUstateSize(state: *mut c_void, size: *mut usize) "canSerializeFMUstate is false");
unsupported!(fmi2SerializeFMUstate(state: *mut c_void, bytes: *mut c_char, size: usize) "canSerializeFMUstate is false");
unsupported!(fmi2DeSerializeFMUstate(bytes: *const c_char, size: usize, state: *mut *mut c_void) "canSerializeFMUstate is false");
unsupported!(fmi2GetDirectionalDerivative(unknowns: *const u32, n_unknowns: usize, knowns: *const u32, n_knowns: usize, dv_known: *const f64, dv_unknown: *mut f64) "providesDirectionalDerivative is false");
unsupported!(fmi2SetRealInputDerivatives(vrs: *const u32, n: usize, orders: *const c_int, values: *const f64) "canInterpolateInputs is false");
unsupported!(fmi2GetRealOutputDerivatives(vrs: *const u32, n: usize, orders: *const c_int, values: *mut f64) "maxOutputDerivativeOrder is 0");
unsupported!(fmi2CancelStep() "steps are synchronous");
unsupported!(fmi2GetStatus(kind: c_int, value: *mut c_int) "use fmi2GetRealStatus");
unsupported!(fmi2GetIntegerStatus(kind: c_int, value: *mut c_int) "no integer status");
unsupported!(fmi2GetStringStatus(kind: c_int, value: *mut *const c_char) "no string status");

/// `fmi2GetBooleanStatus`: `fmi2Terminated` (kind 3) is always false; other kinds are refused.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut c_int,
) -> c_int {
    with(c, "fmi2GetBooleanStatus", false, |i| {
        // SAFETY: null or one writable value (FMI 2.0).
        match (kind, unsafe { value.as_mut() }) {
            (3, Some(v)) => {
                *v = 0;
                OK
            }
            _ => {
                i.log(
                    ERROR,
                    "fmi2GetBooleanStatus: only fmi2Terminated is provided",
                );
                ERROR
            }
        }
    })
}

/// `fmi2GetRealStatus`: `fmi2LastSuccessfulTime` (kind 2), the time the controller reached;
/// other kinds are refused.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, kind: c_int, value: *mut f64) -> c_int {
    with(c, "fmi2GetRealStatus", false, |i| {
        // SAFETY: null or one writable value (FMI 2.0).
        match (kind, unsafe { value.as_mut() }) {
            (2, Some(v)) => {
                *v = i.model.time();
                OK
            }
            _ => {
                i.log(
                    ERROR,
                    "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided",
                );
                ERROR
            }
        }
    })
}

/// `fmi2DoStep`: `communicationStepSize / dt` samples (a whole number, to a relative 1e-6) with
/// the inputs held; `fmi2Discard` when the controller refuses the inputs (its state is then
/// unchanged; `fmi2GetRealStatus(fmi2LastSuccessfulTime)` says how far it got).
#[unsafe(no_mangle)]
pub extern "C" fn fmi2DoStep(c: *mut c_void, current: f64, h: f64, no_set_prior: c_int) -> c_int {
    let _ = no_set_prior;
    with(c, "fmi2DoStep", false, |i: &mut Instance| {
        match i.model.do_step(current, h) {
            Ok(StepOutcome::Done) => OK,
            Ok(StepOutcome::Refused { reason, .. }) => {
                i.log(DISCARD, &format!("fmi2DoStep: {reason}"));
                DISCARD
            }
            Err(e) => {
                i.log(ERROR, &format!("fmi2DoStep: {e}"));
                ERROR
            }
        }
    })
}
