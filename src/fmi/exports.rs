//! The 34 FMI 2.0 functions (common + co-simulation) exported from the cdylib.
//!
//! Each entry point: null checks, the allowed-state mask ("illegal call sequence"), then the
//! body inside `catch_unwind`, so that no panic crosses the C ABI.
//!
//! Every use of an importer's pointer is its own `unsafe` block with a `// SAFETY:` comment
//! that names the promise it relies on, also inside the `unsafe extern "C"` functions (the
//! crate denies `unsafe_op_in_unsafe_fn` and `clippy::undocumented_unsafe_blocks`).

#![allow(non_snake_case, clippy::missing_safety_doc)]

use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use super::error::InstanceError;
use super::instance::{emit, Instance};
use super::resource::parse_resource_location;
use super::snapshot::Snapshot;
use super::state::{check_tolerance, mask};
use super::types::*;
use super::variables::GUID;

const STATE_MAGIC: u64 = 0x4d79_6f46_454d_5331; // "MyoFEMS1"

/// What an `fmi2FMUstate` points to.
struct StateBox {
    magic: u64,
    snapshot: Snapshot,
    /// Serialised form, computed once on demand.
    bytes: Option<Vec<u8>>,
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

// ---- the audited raw-pointer access ----
//
// The entry points below touch the importer's pointers only through these functions.
// Each one checks for NULL (and, for our own boxes, a magic number) and states the
// caller's promise it relies on.

/// The instance behind `c`, if `c` is one this library returned.
///
/// # Safety
/// `c` is NULL or a value returned by `fmi2Instantiate` and not yet freed (FMI 2.0,
/// 2.1.5), and no other call on the same instance runs at the same time.
unsafe fn instance<'a>(c: Fmi2Component) -> Option<&'a mut Instance> {
    if c.is_null() {
        return None;
    }
    // SAFETY: by the caller's promise `c` came from `Box::into_raw` in `fmi2Instantiate`
    // and is still alive; the magic guards against a stale or foreign pointer.
    let inst = unsafe { &mut *(c as *mut Instance) };
    inst.is_live_instance().then_some(inst)
}

/// The state box behind `s`, if it is one this library allocated.
///
/// # Safety
/// `s` is NULL or a value written by `fmi2GetFMUstate`/`fmi2DeSerializeFMUstate` and not
/// yet freed.
unsafe fn state_box<'a>(s: Fmi2FMUstate) -> Option<&'a mut StateBox> {
    if s.is_null() {
        return None;
    }
    // SAFETY: by the caller's promise `s` came from `Box::into_raw` in `put_state`.
    let b = unsafe { &mut *(s as *mut StateBox) };
    (b.magic == STATE_MAGIC).then_some(b)
}

/// Frees a state box and clears the importer's handle.
///
/// # Safety
/// `slot` is non-NULL and writable, `*slot` a box for which `state_box` returned `Some`.
unsafe fn free_state_box(slot: *mut Fmi2FMUstate) {
    // SAFETY: `*slot` is a live box from `Box::into_raw` (checked by `state_box`); the
    // magic is cleared first so a second free of the same pointer is refused.
    unsafe {
        if let Some(b) = state_box(*slot) {
            b.magic = 0;
            drop(Box::from_raw(*slot as *mut StateBox));
        }
        *slot = std::ptr::null_mut();
    }
}

/// `n` values at `p` (an empty slice for `n == 0`, whatever `p` is).
///
/// # Safety
/// If `n > 0` and `p` is not NULL, `p` points to `n` initialised values that stay valid
/// for the call (the FMI 2.0 array arguments).
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: non-NULL and `n` values long by the caller's promise.
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// `n` writable values at `p`.
///
/// # Safety
/// As `slice`, and the memory is writable and not aliased during the call.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: non-NULL, `n` values long and writable by the caller's promise.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// Writes one value through an out-pointer; `false` if it is NULL.
///
/// # Safety
/// `p` is NULL or points to writable memory for one `T`.
unsafe fn write_out<T>(p: *mut T, v: T) -> bool {
    if p.is_null() {
        return false;
    }
    // SAFETY: non-NULL and writable by the caller's promise.
    unsafe { p.write(v) };
    true
}

/// A NUL-terminated UTF-8 string argument.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string that stays valid for the call.
unsafe fn c_str<'a>(p: *const c_char) -> Option<&'a str> {
    if p.is_null() {
        None
    } else {
        // SAFETY: non-NULL and NUL terminated by the caller's promise.
        unsafe { CStr::from_ptr(p) }.to_str().ok()
    }
}

/// Runs `f` on the instance (from [`instance`]; `None`: Error) if its state allows
/// `func`; catches panics, which poison the instance.
fn with_instance(
    inst: Option<&mut Instance>,
    func: &'static str,
    mask: u32,
    f: impl FnOnce(&mut Instance) -> Status,
) -> Fmi2Status {
    let Some(inst) = inst else {
        return Status::Error as Fmi2Status;
    };
    let r = catch_unwind(AssertUnwindSafe(|| {
        if inst.phase().bit() & mask == 0 {
            return inst.error(&format!(
                "{func}: illegal call sequence (instance is in state {:?})",
                inst.phase()
            ));
        }
        f(inst)
    }));
    match r {
        Ok(s) => s as Fmi2Status,
        Err(p) => {
            let what = panic_text(p.as_ref());
            let _ = catch_unwind(AssertUnwindSafe(|| inst.poison(func, &what)));
            Status::Error as Fmi2Status
        }
    }
}

/// Stores `snapshot` in the importer's handle: into the box it already points to, or a
/// new one if it is NULL (FMI 2.0, 2.1.8).
///
/// # Safety
/// `slot` is non-NULL and writable; `*slot` is NULL or a state of this library.
unsafe fn put_state(
    inst: &Instance,
    func: &str,
    slot: *mut Fmi2FMUstate,
    snapshot: Snapshot,
) -> Status {
    // SAFETY: the caller's promise on `slot` and `*slot`.
    unsafe {
        if let Some(b) = state_box(*slot) {
            b.snapshot = snapshot;
            b.bytes = None;
        } else if (*slot).is_null() {
            let b = Box::new(StateBox {
                magic: STATE_MAGIC,
                snapshot,
                bytes: None,
            });
            *slot = Box::into_raw(b) as Fmi2FMUstate;
        } else {
            return inst.error(&format!(
                "{func}: *FMUstate is neither NULL nor a MyoFEM state"
            ));
        }
    }
    Status::Ok
}

fn result(inst: &Instance, func: &str, r: Result<(), InstanceError>) -> Status {
    match r {
        Ok(()) => Status::Ok,
        Err(e) => inst.error(&format!("{func}: {e}")),
    }
}

/// `fmi2{Get,Set}{Boolean,String}`: the FMU has no such variables, so any value
/// reference is unknown (an empty request succeeds).
fn no_variables_of(
    inst: &Instance,
    func: &str,
    kind: &str,
    vr: Option<&[u32]>,
    value_ok: bool,
) -> Status {
    let Some(vr) = vr.filter(|_| value_ok) else {
        return inst.error(&format!("{func}: vr or value is NULL"));
    };
    match vr.first() {
        None => Status::Ok,
        Some(v) => inst.error(&format!("{func}: unknown {kind} value reference {v}")),
    }
}

// ---- common functions ----

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    logging_on: Fmi2Boolean,
    n_categories: usize,
    categories: *const Fmi2String,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: `categories` is NULL or holds `nCategories` strings for the call (FMI 2.0,
    // 2.1.5).
    let categories = unsafe { slice(categories, n_categories) };
    with_instance(c, "fmi2SetDebugLogging", mask::SET_DEBUG_LOGGING, |inst| {
        let Some(ptrs) = categories else {
            return inst.error("fmi2SetDebugLogging: categories is NULL");
        };
        let mut names = Vec::with_capacity(ptrs.len());
        for &p in ptrs {
            // SAFETY: each category is NULL or a NUL-terminated string (FMI 2.0, 2.1.5).
            match unsafe { c_str(p) } {
                Some(s) => names.push(s.to_string()),
                None => return inst.error("fmi2SetDebugLogging: NULL or non-UTF-8 category"),
            }
        }
        inst.set_debug_logging(logging_on != FMI2_FALSE, &names)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: Fmi2String,
    fmu_type: Fmi2Type,
    fmu_guid: Fmi2String,
    fmu_resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: `functions` is NULL or points to the importer's callback struct, which
        // stays valid for the call (FMI 2.0, 2.1.5); it is copied here.
        let Some(&cb) = unsafe { slice(functions, 1) }.and_then(|f| f.first()) else {
            return std::ptr::null_mut();
        };
        let name = if instance_name.is_null() {
            CString::default()
        } else {
            // SAFETY: non-NULL, and a NUL-terminated string by the FMI 2.0 contract.
            unsafe { CStr::from_ptr(instance_name) }.to_owned()
        };
        let fail = |msg: &str| {
            emit(&cb, &name, Status::Error, "logStatusError", msg);
            std::ptr::null_mut()
        };
        if name.as_bytes().is_empty() {
            return fail("fmi2Instantiate: instanceName must be a non-empty string");
        }
        if fmu_type != FMI2_CO_SIMULATION {
            let kind = if fmu_type == FMI2_MODEL_EXCHANGE {
                "fmi2ModelExchange".to_string()
            } else {
                format!("fmuType {fmu_type}")
            };
            return fail(&format!(
                "fmi2Instantiate: {kind} is not supported, MyoFEM is a co-simulation FMU"
            ));
        }
        // SAFETY: `fmuGUID` is NULL or a NUL-terminated string (FMI 2.0, 2.1.5).
        match unsafe { c_str(fmu_guid) } {
            Some(g) if g == GUID => {}
            g => {
                return fail(&format!(
                    "fmi2Instantiate: GUID {:?} does not match this FMU's {GUID}",
                    g.unwrap_or("(NULL)")
                ))
            }
        }
        let mut inst = Box::new(Instance::new(name, cb, logging_on != FMI2_FALSE));
        // SAFETY: `fmuResourceLocation` is NULL or a NUL-terminated string (FMI 2.0, 2.1.5).
        match unsafe { c_str(fmu_resource_location) }.filter(|s| !s.is_empty()) {
            None => inst.event("fmi2Instantiate: no fmuResourceLocation given"),
            Some(uri) => match parse_resource_location(uri) {
                Ok(dir) => {
                    if dir.is_dir() {
                        inst.event(&format!("resource location: {}", dir.display()));
                    } else {
                        inst.log(
                            Status::Warning,
                            "logStatusWarning",
                            &format!("resource location {} is not a directory", dir.display()),
                        );
                    }
                    inst.set_resource_dir(dir);
                }
                Err(e) => inst.log(
                    Status::Warning,
                    "logStatusWarning",
                    &format!("fmi2Instantiate: ignoring fmuResourceLocation: {e}"),
                ),
            },
        }
        inst.event("instantiated");
        Box::into_raw(inst) as Fmi2Component
    }));
    r.unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: `c` is NULL or a live instance of this library (`instance`).
        if let Some(inst) = unsafe { instance(c) } {
            inst.event("fmi2FreeInstance");
            inst.retire();
            // SAFETY: `c` is a live instance from `Box::into_raw` (checked by `instance`);
            // `retire` cleared its magic, so a second free of `c` is refused.
            drop(unsafe { Box::from_raw(c as *mut Instance) });
        }
    }));
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    tolerance_defined: Fmi2Boolean,
    tolerance: Fmi2Real,
    start_time: Fmi2Real,
    stop_time_defined: Fmi2Boolean,
    stop_time: Fmi2Real,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2SetupExperiment", mask::SETUP_EXPERIMENT, |inst| {
        if !start_time.is_finite() {
            return inst.error(&format!(
                "fmi2SetupExperiment: startTime = {start_time} must be finite"
            ));
        }
        if stop_time_defined != FMI2_FALSE && !(stop_time.is_finite() && stop_time >= start_time) {
            return inst.error(&format!(
                "fmi2SetupExperiment: stopTime = {stop_time} must be finite and >= startTime = {start_time}"
            ));
        }
        let tolerance = (tolerance_defined != FMI2_FALSE).then_some(tolerance);
        if let Some(tol) = tolerance {
            if let Err(e) = check_tolerance(tol) {
                return inst.error(&format!("fmi2SetupExperiment: {e}"));
            }
        }
        inst.setup_experiment(
            start_time,
            (stop_time_defined != FMI2_FALSE).then_some(stop_time),
            tolerance,
        );
        Status::Ok
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(
        c,
        "fmi2EnterInitializationMode",
        mask::ENTER_INITIALIZATION_MODE,
        |inst| {
            inst.enter_initialization_mode();
            Status::Ok
        },
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(
        c,
        "fmi2ExitInitializationMode",
        mask::EXIT_INITIALIZATION_MODE,
        |inst| match inst.exit_initialization_mode() {
            Ok(()) => Status::Ok,
            Err(e) => inst.error(&format!("fmi2ExitInitializationMode: {e}")),
        },
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2Terminate", mask::TERMINATE, |inst| {
        inst.terminate();
        Status::Ok
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2Reset", mask::RESET, |inst| {
        inst.reset();
        inst.event("reset to the instantiated state with default parameters");
        Status::Ok
    })
}

// ---- getting and setting values ----

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value) = unsafe { (slice(vr, nvr), slice_mut(value, nvr)) };
    with_instance(c, "fmi2GetReal", mask::GET, |inst| {
        let (Some(vr), Some(value)) = (vr, value) else {
            return inst.error("fmi2GetReal: vr or value is NULL");
        };
        let r = inst.get_real(vr, value);
        result(inst, "fmi2GetReal", r)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Integer,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value) = unsafe { (slice(vr, nvr), slice_mut(value, nvr)) };
    with_instance(c, "fmi2GetInteger", mask::GET, |inst| {
        let (Some(vr), Some(value)) = (vr, value) else {
            return inst.error("fmi2GetInteger: vr or value is NULL");
        };
        let r = inst.get_integer(vr, value);
        result(inst, "fmi2GetInteger", r)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value_ok) = unsafe { (slice(vr, nvr), slice_mut(value, nvr).is_some()) };
    with_instance(c, "fmi2GetBoolean", mask::GET, |inst| {
        no_variables_of(inst, "fmi2GetBoolean", "Boolean", vr, value_ok)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2String,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value_ok) = unsafe { (slice(vr, nvr), slice_mut(value, nvr).is_some()) };
    with_instance(c, "fmi2GetString", mask::GET, |inst| {
        no_variables_of(inst, "fmi2GetString", "String", vr, value_ok)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Real,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value) = unsafe { (slice(vr, nvr), slice(value, nvr)) };
    with_instance(c, "fmi2SetReal", mask::SET, |inst| {
        let (Some(vr), Some(value)) = (vr, value) else {
            return inst.error("fmi2SetReal: vr or value is NULL");
        };
        let r = inst.set_real(vr, value);
        result(inst, "fmi2SetReal", r)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Integer,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value) = unsafe { (slice(vr, nvr), slice(value, nvr)) };
    with_instance(c, "fmi2SetInteger", mask::SET, |inst| {
        let (Some(vr), Some(value)) = (vr, value) else {
            return inst.error("fmi2SetInteger: vr or value is NULL");
        };
        let r = inst.set_integer(vr, value);
        result(inst, "fmi2SetInteger", r)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Boolean,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value_ok) = unsafe { (slice(vr, nvr), slice(value, nvr).is_some()) };
    with_instance(c, "fmi2SetBoolean", mask::SET, |inst| {
        no_variables_of(inst, "fmi2SetBoolean", "Boolean", vr, value_ok)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2String,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let (vr, value_ok) = unsafe { (slice(vr, nvr), slice(value, nvr).is_some()) };
    with_instance(c, "fmi2SetString", mask::SET, |inst| {
        no_variables_of(inst, "fmi2SetString", "String", vr, value_ok)
    })
}

// ---- FMU state ----

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Fmi2Component, state: *mut Fmi2FMUstate) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2GetFMUstate", mask::FMU_STATE, |inst| {
        if state.is_null() {
            return inst.error("fmi2GetFMUstate: FMUstate is NULL");
        }
        let snapshot = match inst.snapshot() {
            Ok(s) => s,
            Err(e) => return inst.error(&format!("fmi2GetFMUstate: {e}")),
        };
        // SAFETY: `state` is non-NULL (checked above) and writable, `*state` NULL or a
        // state of this library (FMI 2.0, 2.1.8).
        let status = unsafe { put_state(inst, "fmi2GetFMUstate", state, snapshot) };
        if status == Status::Ok {
            inst.event(&format!("FMU state taken at t = {} s", inst.time()));
        }
        status
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Fmi2Component, state: Fmi2FMUstate) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2SetFMUstate", mask::FMU_STATE, |inst| {
        // SAFETY: `FMUstate` is NULL or a state of this library not yet freed (FMI 2.0,
        // 2.1.8).
        let Some(b) = (unsafe { state_box(state) }) else {
            return inst.error("fmi2SetFMUstate: FMUstate is NULL or not a MyoFEM state");
        };
        let r = inst.restore(&b.snapshot);
        if r.is_ok() {
            inst.event(&format!("FMU state set: t = {} s", inst.time()));
        }
        result(inst, "fmi2SetFMUstate", r)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: Fmi2Component,
    state: *mut Fmi2FMUstate,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2FreeFMUstate", mask::FMU_STATE, |inst| {
        // SAFETY: `FMUstate` is NULL or points to the importer's handle (FMI 2.0, 2.1.8).
        let Some(handle) = (unsafe { slice(state, 1) }).map(|h| h[0]) else {
            return inst.error("fmi2FreeFMUstate: FMUstate is NULL");
        };
        if handle.is_null() {
            return Status::Ok;
        }
        // SAFETY: the handle is a state of this library not yet freed, or refused by the
        // magic check (FMI 2.0, 2.1.8).
        if unsafe { state_box(handle) }.is_none() {
            return inst.error("fmi2FreeFMUstate: not a MyoFEM state");
        }
        // SAFETY: `state` is non-NULL and writable, `*state` a live state (checked above).
        unsafe { free_state_box(state) };
        Status::Ok
    })
}

fn serialized<'a>(inst: &Instance, b: &'a mut StateBox) -> Result<&'a [u8], Status> {
    if b.bytes.is_none() {
        match b.snapshot.serialize() {
            Ok(v) => b.bytes = Some(v),
            Err(e) => return Err(inst.error(&format!("cannot serialise the FMU state: {e}"))),
        }
    }
    Ok(b.bytes.as_deref().unwrap_or(&[]))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Fmi2Component,
    state: Fmi2FMUstate,
    size: *mut usize,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2SerializedFMUstateSize", mask::FMU_STATE, |inst| {
        // SAFETY: `FMUstate` is NULL or a state of this library not yet freed (FMI 2.0,
        // 2.1.8).
        let Some(b) = (unsafe { state_box(state) }) else {
            return inst
                .error("fmi2SerializedFMUstateSize: FMUstate is NULL or not a MyoFEM state");
        };
        if size.is_null() {
            return inst.error("fmi2SerializedFMUstateSize: size is NULL");
        }
        match serialized(inst, b) {
            Ok(bytes) => {
                // SAFETY: `size` is non-NULL (checked above) and writable (FMI 2.0, 2.1.8).
                unsafe { write_out(size, bytes.len()) };
                Status::Ok
            }
            Err(s) => s,
        }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Fmi2Component,
    state: Fmi2FMUstate,
    serialized_state: *mut Fmi2Byte,
    size: usize,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2SerializeFMUstate", mask::FMU_STATE, |inst| {
        // SAFETY: `FMUstate` is NULL or a state of this library not yet freed (FMI 2.0,
        // 2.1.8).
        let Some(b) = (unsafe { state_box(state) }) else {
            return inst.error("fmi2SerializeFMUstate: FMUstate is NULL or not a MyoFEM state");
        };
        let bytes = match serialized(inst, b) {
            Ok(bytes) => bytes,
            Err(s) => return s,
        };
        if size < bytes.len() {
            return inst.error(&format!(
                "fmi2SerializeFMUstate: buffer of {size} bytes, {} needed",
                bytes.len()
            ));
        }
        // SAFETY: `serializedState` is NULL or a writable buffer of `size` ≥ `bytes.len()`
        // bytes (checked above) for the call (FMI 2.0, 2.1.8).
        let Some(out) = (unsafe { slice_mut(serialized_state as *mut u8, bytes.len()) }) else {
            return inst.error("fmi2SerializeFMUstate: serializedState is NULL");
        };
        out.copy_from_slice(bytes);
        Status::Ok
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Fmi2Component,
    serialized_state: *const Fmi2Byte,
    size: usize,
    state: *mut Fmi2FMUstate,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2DeSerializeFMUstate", mask::FMU_STATE, |inst| {
        if state.is_null() {
            return inst.error("fmi2DeSerializeFMUstate: FMUstate is NULL");
        }
        // SAFETY: `serializedState` is NULL or holds `size` bytes for the call (FMI 2.0,
        // 2.1.8).
        let Some(bytes) = (unsafe { slice(serialized_state as *const u8, size) }) else {
            return inst.error("fmi2DeSerializeFMUstate: serializedState is NULL");
        };
        let snapshot = match Snapshot::deserialize(bytes, GUID) {
            Ok(s) => s,
            Err(e) => return inst.error(&format!("fmi2DeSerializeFMUstate: {e}")),
        };
        // SAFETY: `state` is non-NULL (checked above) and writable, `*state` NULL or a
        // state of this library (FMI 2.0, 2.1.8).
        unsafe { put_state(inst, "fmi2DeSerializeFMUstate", state, snapshot) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Fmi2Component,
    _v_unknown_ref: *const Fmi2ValueReference,
    _n_unknown: usize,
    _v_known_ref: *const Fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const Fmi2Real,
    _dv_unknown: *mut Fmi2Real,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(
        c,
        "fmi2GetDirectionalDerivative",
        mask::DIRECTIONAL_DERIVATIVE,
        |inst| {
            inst.error(
                "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)",
            )
        },
    )
}

// ---- co-simulation ----

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    order: *const Fmi2Integer,
    value: *const Fmi2Real,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let args = unsafe { (slice(vr, nvr), slice(order, nvr), slice(value, nvr)) };
    with_instance(
        c,
        "fmi2SetRealInputDerivatives",
        mask::SET_INPUT_DERIVATIVES,
        |inst| {
            let (Some(vr), Some(order), Some(value)) = args else {
                return inst.error("fmi2SetRealInputDerivatives: vr, order or value is NULL");
            };
            match inst.set_input_derivatives(vr, order, value) {
                Ok(s) => s,
                Err(e) => inst.error(&format!("fmi2SetRealInputDerivatives: {e}")),
            }
        },
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    order: *const Fmi2Integer,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    // SAFETY: the array arguments are NULL or hold `nvr` values for the call (FMI 2.0, 2.1.7).
    let args = unsafe { (slice(vr, nvr), slice(order, nvr), slice_mut(value, nvr)) };
    with_instance(
        c,
        "fmi2GetRealOutputDerivatives",
        mask::GET_OUTPUT_DERIVATIVES,
        |inst| {
            let (Some(vr), Some(order), Some(value)) = args else {
                return inst.error("fmi2GetRealOutputDerivatives: vr, order or value is NULL");
            };
            let r = inst.output_derivatives(vr, order, value);
            result(inst, "fmi2GetRealOutputDerivatives", r)
        },
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current_communication_point: Fmi2Real,
    communication_step_size: Fmi2Real,
    _no_set_fmu_state_prior_to_current_point: Fmi2Boolean,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2DoStep", mask::DO_STEP, |inst| {
        inst.do_step(current_communication_point, communication_step_size)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2CancelStep", mask::CANCEL_STEP, |inst| {
        inst.error(
            "fmi2CancelStep: not supported (canRunAsynchronuously=false: fmi2DoStep always \
             finishes before it returns, so there is never a step to cancel)",
        )
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: Fmi2Component,
    kind: Fmi2StatusKind,
    value: *mut Fmi2Status,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2GetStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return inst.error("fmi2GetStatus: value is NULL");
        }
        let what = match kind {
            FMI2_DO_STEP_STATUS => "fmi2DoStepStatus",
            FMI2_PENDING_STATUS => "fmi2PendingStatus",
            _ => "this status kind",
        };
        inst.error(&format!(
            "fmi2GetStatus: {what} is not available, fmi2DoStep never returns fmi2Pending"
        ))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: Fmi2Component,
    kind: Fmi2StatusKind,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2GetRealStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return inst.error("fmi2GetRealStatus: value is NULL");
        }
        if kind == FMI2_LAST_SUCCESSFUL_TIME {
            // SAFETY: `value` is non-NULL (checked above) and writable (the status
            // functions of FMI 2.0 co-simulation).
            unsafe { write_out(value, inst.time()) };
            Status::Ok
        } else {
            inst.error(&format!(
                "fmi2GetRealStatus: status kind {kind} is not a Real status (use fmi2LastSuccessfulTime)"
            ))
        }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: Fmi2Component,
    kind: Fmi2StatusKind,
    value: *mut Fmi2Integer,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2GetIntegerStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return inst.error("fmi2GetIntegerStatus: value is NULL");
        }
        inst.error(&format!(
            "fmi2GetIntegerStatus: status kind {kind} has no Integer value"
        ))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Fmi2Component,
    kind: Fmi2StatusKind,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2GetBooleanStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return inst.error("fmi2GetBooleanStatus: value is NULL");
        }
        if kind == FMI2_TERMINATED {
            let terminated = if inst.terminated() {
                FMI2_TRUE
            } else {
                FMI2_FALSE
            };
            // SAFETY: `value` is non-NULL (checked above) and writable (the status
            // functions of FMI 2.0 co-simulation).
            unsafe { write_out(value, terminated) };
            Status::Ok
        } else {
            inst.error(&format!(
                "fmi2GetBooleanStatus: status kind {kind} is not a Boolean status (use fmi2Terminated)"
            ))
        }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Fmi2Component,
    kind: Fmi2StatusKind,
    value: *mut Fmi2String,
) -> Fmi2Status {
    // SAFETY: `c` is NULL or a live instance of this library (`instance`).
    let c = unsafe { instance(c) };
    with_instance(c, "fmi2GetStringStatus", mask::GET_STATUS, |inst| {
        if value.is_null() {
            return inst.error("fmi2GetStringStatus: value is NULL");
        }
        inst.error(&format!(
            "fmi2GetStringStatus: status kind {kind} is not available, fmi2DoStep never returns fmi2Pending"
        ))
    })
}
