//! The 75 functions of the FMI 3.0 C API (`fmi3Functions.h`), for co-simulation.
//!
//! Types: `fmi3Instance` = `*mut c_void`, `fmi3Status` = `c_int`, `fmi3Boolean` = C `bool`
//! (read as `u8`, any non-zero byte is true), `fmi3ValueReference` = `u32`.

use std::ffi::{c_char, c_int, c_void};

use pwlctl_fmu_export::model::{StepOutcome, Value};

use crate::{
    DISCARD, ERROR, Fmi3Log, Instance, Logger, OK, free, get_values, load_model, register,
    set_values, slice, slice_mut, string, with,
};

/// Pointer arguments of a `# Safety` section, shared by every function here.
macro_rules! safety {
    () => {
        "# Safety\nFMI 3.0 calling rules: `instance` comes from `fmi3InstantiateCoSimulation` \
         (anything else is refused, not dereferenced), array arguments hold the counts given, \
         strings are NUL-terminated."
    };
}

macro_rules! unsupported {
    ($name:ident ( $($arg:ident : $ty:ty),* ) $what:literal) => {
        #[doc = concat!("`", stringify!($name), "`: not provided by this FMU (", $what,
                        "); logs and returns `fmi3Error`.")]
        #[unsafe(no_mangle)]
        pub extern "C" fn $name(instance: *mut c_void $(, $arg: $ty)*) -> c_int {
            $( let _ = $arg; )*
            with(instance, stringify!($name), false, |i| {
                i.log(ERROR, concat!(stringify!($name), ": not provided (", $what, ")"));
                ERROR
            })
        }
    };
}

/// `fmi3GetVersion`: `"3.0"`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// `fmi3SetDebugLogging`: switches informational messages on or off (errors and warnings are
/// always reported); categories are accepted and not filtered.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3SetDebugLogging(
    instance: *mut c_void,
    logging_on: u8,
    n_categories: usize,
    categories: *const *const c_char,
) -> c_int {
    let _ = (n_categories, categories);
    with(instance, "fmi3SetDebugLogging", true, |i| {
        i.logging_on = logging_on != 0;
        OK
    })
}

/// `fmi3InstantiateModelExchange`: this FMU is co-simulation only; logs and returns null.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    visible: u8,
    logging_on: u8,
    env: *mut c_void,
    log: Option<Fmi3Log>,
) -> *mut c_void {
    let _ = (token, resource_path, visible);
    let _ = std::panic::catch_unwind(|| {
        // SAFETY: a NUL-terminated string or null.
        let name = unsafe { string(instance_name) }.unwrap_or_default();
        Logger::V3(log, env).log(
            &name,
            logging_on != 0,
            ERROR,
            "fmi3InstantiateModelExchange: this FMU supports co-simulation only",
        );
    });
    std::ptr::null_mut()
}

/// `fmi3InstantiateCoSimulation`: reads `resources/` from `resourcePath` (a native path, or a
/// `file:` URI), checks the
/// instantiation token against it and builds the controller; null (with the reason logged)
/// on any failure. Event mode and early return are not supported and ignored.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    visible: u8,
    logging_on: u8,
    event_mode_used: u8,
    early_return_allowed: u8,
    required_intermediate: *const u32,
    n_required_intermediate: usize,
    env: *mut c_void,
    log: Option<Fmi3Log>,
    intermediate_update: *mut c_void,
) -> *mut c_void {
    let _ = (
        visible,
        early_return_allowed,
        required_intermediate,
        intermediate_update,
    );
    std::panic::catch_unwind(|| {
        let logger = Logger::V3(log, env);
        // SAFETY: NUL-terminated strings or null (FMI 3.0).
        let (name, token, dir) =
            unsafe { (string(instance_name), string(token), string(resource_path)) };
        let name = name.unwrap_or_else(|| "pwlctl".into());
        let on = logging_on != 0;
        if event_mode_used != 0 || n_required_intermediate > 0 {
            logger.log(
                &name,
                on,
                ERROR,
                "fmi3InstantiateCoSimulation: event mode and intermediate variables are not supported",
            );
            return std::ptr::null_mut();
        }
        // FMI 3 passes a native path; a `file:` URI (as some FMI 3 betas did) is read too.
        let dir = dir.as_deref().map(crate::fmi2::uri_to_path);
        match load_model(dir.as_deref(), token.as_deref(), &logger, &name, on) {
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

/// `fmi3InstantiateScheduledExecution`: not supported; logs and returns null.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    visible: u8,
    logging_on: u8,
    env: *mut c_void,
    log: Option<Fmi3Log>,
    clock_update: *mut c_void,
    lock_preemption: *mut c_void,
    unlock_preemption: *mut c_void,
) -> *mut c_void {
    let _ = (
        token,
        resource_path,
        visible,
        clock_update,
        lock_preemption,
        unlock_preemption,
    );
    let _ = std::panic::catch_unwind(|| {
        // SAFETY: a NUL-terminated string or null.
        let name = unsafe { string(instance_name) }.unwrap_or_default();
        Logger::V3(log, env).log(
            &name,
            logging_on != 0,
            ERROR,
            "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only",
        );
    });
    std::ptr::null_mut()
}

/// `fmi3FreeInstance`; unknown and null pointers are ignored.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3FreeInstance(instance: *mut c_void) {
    free(instance);
}

/// `fmi3EnterInitializationMode`: records the start time (the controller samples at
/// `startTime + k dt`); tolerance and stop time are not used.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3EnterInitializationMode(
    instance: *mut c_void,
    tolerance_defined: u8,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: u8,
    stop_time: f64,
) -> c_int {
    let _ = (tolerance_defined, tolerance, stop_time_defined, stop_time);
    with(instance, "fmi3EnterInitializationMode", false, |i| {
        let r = i.model.enter_initialization(start_time);
        i.status("fmi3EnterInitializationMode", r)
    })
}

/// `fmi3ExitInitializationMode`: builds the controller with the parameters set, enters Step
/// Mode.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3ExitInitializationMode(instance: *mut c_void) -> c_int {
    with(instance, "fmi3ExitInitializationMode", false, |i| {
        let r = i.model.exit_initialization();
        i.status("fmi3ExitInitializationMode", r)
    })
}

unsupported!(fmi3EnterEventMode() "event mode: hasEventMode is false");

/// `fmi3Terminate`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3Terminate(instance: *mut c_void) -> c_int {
    with(instance, "fmi3Terminate", false, |i| {
        i.model.terminate();
        OK
    })
}

/// `fmi3Reset`: back to the state after instantiation (also clears a failed instance).
#[unsafe(no_mangle)]
pub extern "C" fn fmi3Reset(instance: *mut c_void) -> c_int {
    with(instance, "fmi3Reset", true, |i| {
        let r = i.model.reset();
        if r.is_ok() {
            i.broken = false;
        }
        i.status("fmi3Reset", r)
    })
}

/// `fmi3GetFloat64`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *mut f64,
    n_values: usize,
) -> c_int {
    with(instance, "fmi3GetFloat64", false, |i| {
        // SAFETY: arrays of the given lengths (FMI 3.0), null checked.
        let (v, o) = unsafe { (slice(vrs, n_vrs), slice_mut(values, n_values)) };
        get_values(i, "fmi3GetFloat64", v, o, |x| match x {
            Value::Float64(f) => Some(f),
            _ => None,
        })
    })
}

/// `fmi3SetFloat64`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *const f64,
    n_values: usize,
) -> c_int {
    with(instance, "fmi3SetFloat64", false, |i| {
        // SAFETY: arrays of the given lengths (FMI 3.0), null checked.
        let (v, x) = unsafe { (slice(vrs, n_vrs), slice(values, n_values)) };
        set_values(i, "fmi3SetFloat64", v, x, Value::Float64)
    })
}

/// `fmi3GetInt32`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetInt32(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *mut i32,
    n_values: usize,
) -> c_int {
    with(instance, "fmi3GetInt32", false, |i| {
        // SAFETY: arrays of the given lengths (FMI 3.0), null checked.
        let (v, o) = unsafe { (slice(vrs, n_vrs), slice_mut(values, n_values)) };
        get_values(i, "fmi3GetInt32", v, o, |x| match x {
            Value::Int32(k) => Some(k),
            _ => None,
        })
    })
}

/// `fmi3SetInt32`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetInt32(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *const i32,
    n_values: usize,
) -> c_int {
    with(instance, "fmi3SetInt32", false, |i| {
        // SAFETY: arrays of the given lengths (FMI 3.0), null checked.
        let (v, x) = unsafe { (slice(vrs, n_vrs), slice(values, n_values)) };
        set_values(i, "fmi3SetInt32", v, x, Value::Int32)
    })
}

/// `fmi3GetBoolean`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetBoolean(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *mut u8,
    n_values: usize,
) -> c_int {
    with(instance, "fmi3GetBoolean", false, |i| {
        // SAFETY: arrays of the given lengths (FMI 3.0), null checked.
        let (v, o) = unsafe { (slice(vrs, n_vrs), slice_mut(values, n_values)) };
        get_values(i, "fmi3GetBoolean", v, o, |x| match x {
            Value::Boolean(b) => Some(u8::from(b)),
            _ => None,
        })
    })
}

/// `fmi3SetBoolean`.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetBoolean(
    instance: *mut c_void,
    vrs: *const u32,
    n_vrs: usize,
    values: *const u8,
    n_values: usize,
) -> c_int {
    with(instance, "fmi3SetBoolean", false, |i| {
        // SAFETY: arrays of the given lengths (FMI 3.0), null checked.
        let (v, x) = unsafe { (slice(vrs, n_vrs), slice(values, n_values)) };
        set_values(i, "fmi3SetBoolean", v, x, |b| Value::Boolean(b != 0))
    })
}

/// Getters and setters of the types this FMU has no variables of: `OK` for an empty request,
/// else an error naming the value reference.
macro_rules! no_such_type {
    ($get:ident, $set:ident, $t:ty, $tn:literal) => {
        #[doc = concat!("`", stringify!($get), "`: this FMU has no ", $tn, " variables.")]
        #[unsafe(no_mangle)]
        pub extern "C" fn $get(
            instance: *mut c_void,
            vrs: *const u32,
            n_vrs: usize,
            values: *mut $t,
            n_values: usize,
        ) -> c_int {
            let _ = (vrs, values, n_values);
            no_variables(instance, stringify!($get), n_vrs)
        }
        #[doc = concat!("`", stringify!($set), "`: this FMU has no ", $tn, " variables.")]
        #[unsafe(no_mangle)]
        pub extern "C" fn $set(
            instance: *mut c_void,
            vrs: *const u32,
            n_vrs: usize,
            values: *const $t,
            n_values: usize,
        ) -> c_int {
            let _ = (vrs, values, n_values);
            no_variables(instance, stringify!($set), n_vrs)
        }
    };
}

fn no_variables(instance: *mut c_void, func: &str, n: usize) -> c_int {
    with(instance, func, false, |i| {
        if n == 0 {
            return OK;
        }
        i.log(
            ERROR,
            &format!("{func}: this FMU has no variables of this type"),
        );
        ERROR
    })
}

no_such_type!(fmi3GetFloat32, fmi3SetFloat32, f32, "Float32");
no_such_type!(fmi3GetInt8, fmi3SetInt8, i8, "Int8");
no_such_type!(fmi3GetUInt8, fmi3SetUInt8, u8, "UInt8");
no_such_type!(fmi3GetInt16, fmi3SetInt16, i16, "Int16");
no_such_type!(fmi3GetUInt16, fmi3SetUInt16, u16, "UInt16");
no_such_type!(fmi3GetUInt32, fmi3SetUInt32, u32, "UInt32");
no_such_type!(fmi3GetInt64, fmi3SetInt64, i64, "Int64");
no_such_type!(fmi3GetUInt64, fmi3SetUInt64, u64, "UInt64");
no_such_type!(fmi3GetString, fmi3SetString, *const c_char, "String");

unsupported!(fmi3GetBinary(vrs: *const u32, n_vrs: usize, sizes: *mut usize, values: *mut *const u8, n_values: usize) "no Binary variables");
unsupported!(fmi3SetBinary(vrs: *const u32, n_vrs: usize, sizes: *const usize, values: *const *const u8, n_values: usize) "no Binary variables");
unsupported!(fmi3GetClock(vrs: *const u32, n_vrs: usize, values: *mut u8) "no clocks");
unsupported!(fmi3SetClock(vrs: *const u32, n_vrs: usize, values: *const u8) "no clocks");
unsupported!(fmi3GetNumberOfVariableDependencies(vr: u32, n: *mut usize) "dependencies are in modelDescription.xml");
unsupported!(fmi3GetVariableDependencies(dependent: u32, elem_dep: *mut usize, independents: *mut u32, elem_ind: *mut usize, kinds: *mut c_int, n: usize) "dependencies are in modelDescription.xml");
unsupported!(fmi3GetFMUState(state: *mut *mut c_void) "canGetAndSetFMUState is false");
unsupported!(fmi3SetFMUState(state: *mut c_void) "canGetAndSetFMUState is false");
unsupported!(fmi3FreeFMUState(state: *mut *mut c_void) "canGetAndSetFMUState is false");
unsupported!(fmi3SerializedFMUStateSize(state: *mut c_void, size: *mut usize) "canSerializeFMUState is false");
unsupported!(fmi3SerializeFMUState(state: *mut c_void, bytes: *mut u8, size: usize) "canSerializeFMUState is false");
unsupported!(fmi3DeserializeFMUState(bytes: *const u8, size: usize, state: *mut *mut c_void) "canSerializeFMUState is false");
unsupported!(fmi3GetDirectionalDerivative(unknowns: *const u32, n_unknowns: usize, knowns: *const u32, n_knowns: usize, seed: *const f64, n_seed: usize, sens: *mut f64, n_sens: usize) "no derivatives");
unsupported!(fmi3GetAdjointDerivative(unknowns: *const u32, n_unknowns: usize, knowns: *const u32, n_knowns: usize, seed: *const f64, n_seed: usize, sens: *mut f64, n_sens: usize) "no derivatives");
unsupported!(fmi3EnterConfigurationMode() "no structural parameters");
unsupported!(fmi3ExitConfigurationMode() "no structural parameters");
unsupported!(fmi3GetIntervalDecimal(vrs: *const u32, n: usize, intervals: *mut f64, qualifiers: *mut c_int) "no clocks");
unsupported!(fmi3GetIntervalFraction(vrs: *const u32, n: usize, counters: *mut u64, resolutions: *mut u64, qualifiers: *mut c_int) "no clocks");
unsupported!(fmi3GetShiftDecimal(vrs: *const u32, n: usize, shifts: *mut f64) "no clocks");
unsupported!(fmi3GetShiftFraction(vrs: *const u32, n: usize, counters: *mut u64, resolutions: *mut u64) "no clocks");
unsupported!(fmi3SetIntervalDecimal(vrs: *const u32, n: usize, intervals: *const f64) "no clocks");
unsupported!(fmi3SetIntervalFraction(vrs: *const u32, n: usize, counters: *const u64, resolutions: *const u64) "no clocks");
unsupported!(fmi3SetShiftDecimal(vrs: *const u32, n: usize, shifts: *const f64) "no clocks");
unsupported!(fmi3SetShiftFraction(vrs: *const u32, n: usize, counters: *const u64, resolutions: *const u64) "no clocks");
unsupported!(fmi3EvaluateDiscreteStates() "hasEventMode is false");
unsupported!(fmi3UpdateDiscreteStates(a: *mut u8, b: *mut u8, c: *mut u8, d: *mut u8, e: *mut u8, t: *mut f64) "hasEventMode is false");
unsupported!(fmi3EnterContinuousTimeMode() "co-simulation only");
unsupported!(fmi3CompletedIntegratorStep(no_set: u8, enter_event: *mut u8, terminate: *mut u8) "co-simulation only");
unsupported!(fmi3SetTime(time: f64) "co-simulation only");
unsupported!(fmi3SetContinuousStates(x: *const f64, n: usize) "co-simulation only");
unsupported!(fmi3GetContinuousStateDerivatives(dx: *mut f64, n: usize) "co-simulation only");
unsupported!(fmi3GetEventIndicators(z: *mut f64, n: usize) "co-simulation only");
unsupported!(fmi3GetContinuousStates(x: *mut f64, n: usize) "co-simulation only");
unsupported!(fmi3GetNominalsOfContinuousStates(x: *mut f64, n: usize) "co-simulation only");
unsupported!(fmi3GetNumberOfEventIndicators(n: *mut usize) "co-simulation only");
unsupported!(fmi3GetNumberOfContinuousStates(n: *mut usize) "co-simulation only");
unsupported!(fmi3EnterStepMode() "hasEventMode is false: Step Mode follows initialization");
unsupported!(fmi3GetOutputDerivatives(vrs: *const u32, n_vrs: usize, orders: *const i32, values: *mut f64, n_values: usize) "no output derivatives");
unsupported!(fmi3ActivateModelPartition(clock: u32, time: f64) "co-simulation only");

/// `fmi3DoStep`: `communicationStepSize / fixedInternalStepSize` samples (a whole number, to a
/// relative 1e-6) with the inputs held. `fmi3Discard` when the controller refuses the inputs
/// (NaN, a state in no region): its state is then unchanged and `lastSuccessfulTime` says how
/// far it got.
///
#[doc = safety!()]
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DoStep(
    instance: *mut c_void,
    current: f64,
    h: f64,
    no_set_prior: u8,
    event_handling_needed: *mut u8,
    terminate_simulation: *mut u8,
    early_return: *mut u8,
    last_successful_time: *mut f64,
) -> c_int {
    let _ = no_set_prior;
    with(instance, "fmi3DoStep", false, |i: &mut Instance| {
        let r = i.model.do_step(current, h);
        let status = match r {
            Ok(StepOutcome::Done) => OK,
            Ok(StepOutcome::Refused { reason, .. }) => {
                i.log(DISCARD, &format!("fmi3DoStep: {reason}"));
                DISCARD
            }
            Err(e) => {
                i.log(ERROR, &format!("fmi3DoStep: {e}"));
                ERROR
            }
        };
        let t = i.model.time();
        // SAFETY: each output pointer is null or points to one writable value (FMI 3.0).
        unsafe {
            if let Some(p) = event_handling_needed.as_mut() {
                *p = 0;
            }
            if let Some(p) = terminate_simulation.as_mut() {
                *p = 0;
            }
            if let Some(p) = early_return.as_mut() {
                *p = 0;
            }
            if let Some(p) = last_successful_time.as_mut() {
                *p = t;
            }
        }
        status
    })
}
