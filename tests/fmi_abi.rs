//! Drives the exported `fmi2*` functions directly, as a C host would. Assertions are about
//! the FMI contract (statuses, state handling, logging), not about muscle numbers.

// The `unsafe` blocks here are calls of the entry points under test with arguments the
// tests own; the promises they rely on are the FMI contract the tests check.
#![allow(clippy::undocumented_unsafe_blocks)]

use std::ffi::{c_char, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

use myofem::fmi::exports::*;
use myofem::fmi::types::*;
use myofem::fmi::variables::{vr, GUID, VARIABLES};

const OK: i32 = Status::Ok as i32;
const DISCARD: i32 = Status::Discard as i32;
const ERROR: i32 = Status::Error as i32;

#[derive(Default)]
struct Log(Mutex<Vec<(i32, String, String)>>);

impl Log {
    fn take(&self) -> Vec<(i32, String, String)> {
        std::mem::take(&mut *self.0.lock().unwrap())
    }
    fn has(&self, needle: &str) -> bool {
        self.0
            .lock()
            .unwrap()
            .iter()
            .any(|(_, _, m)| m.contains(needle))
    }
    fn dump(&self) -> String {
        format!("{:#?}", self.0.lock().unwrap())
    }
}

/// The logger is variadic in C; this one reads no variadic arguments, so a fixed-argument
/// function is ABI compatible for calls without extra arguments (all calls from this FMU).
unsafe extern "C" fn collect(
    env: *mut c_void,
    _name: *const c_char,
    status: i32,
    category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: `env` is the `componentEnvironment` of `callbacks`, a `Log` that outlives
    // the instance.
    let log = unsafe { &*(env as *const Log) };
    // SAFETY: the FMU passes NUL-terminated strings that stay valid for the call.
    let (cat, raw) = unsafe { (CStr::from_ptr(category), CStr::from_ptr(message)) };
    let (cat, raw) = (
        cat.to_string_lossy().into_owned(),
        raw.to_string_lossy().into_owned(),
    );
    log.0.lock().unwrap().push((status, cat, raw));
}

fn callbacks(log: *const Log) -> Fmi2CallbackFunctions {
    type Fixed =
        unsafe extern "C" fn(*mut c_void, *const c_char, i32, *const c_char, *const c_char);
    // SAFETY: see `collect`.
    let logger: Fmi2CallbackLogger = unsafe { std::mem::transmute(collect as Fixed) };
    Fmi2CallbackFunctions {
        logger: Some(logger),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: log as *mut c_void,
    }
}

struct Fmu {
    c: Fmi2Component,
    log: Box<Log>,
}

impl Fmu {
    fn with(
        guid: &str,
        kind: Fmi2Type,
        resources: Option<&str>,
        logging: bool,
    ) -> (Option<Fmu>, Box<Log>) {
        let log = Box::<Log>::default();
        let cb = callbacks(&*log);
        let name = CString::new("muscle").unwrap();
        let guid = CString::new(guid).unwrap();
        let res = resources.map(|r| CString::new(r).unwrap());
        let c = unsafe {
            fmi2Instantiate(
                name.as_ptr(),
                kind,
                guid.as_ptr(),
                res.as_ref().map_or(null(), |r| r.as_ptr()),
                &cb,
                FMI2_FALSE,
                logging as i32,
            )
        };
        if c.is_null() {
            (None, log)
        } else {
            (Some(Fmu { c, log }), Box::default())
        }
    }

    fn new() -> Fmu {
        Fmu::with(GUID, FMI2_CO_SIMULATION, None, true)
            .0
            .expect("instantiate")
    }

    /// A ready instance after three steps of `run`, and its state at t = 0.03 s.
    fn state_after_three_steps() -> (Fmu, Fmi2FMUstate) {
        let f = Fmu::ready();
        f.run(0.0, 3);
        let s = f.get_state();
        (f, s)
    }

    /// Instantiated → initialised at t = 0 with stop time 10 s.
    fn ready() -> Fmu {
        let f = Self::configuring();
        let status = unsafe { fmi2ExitInitializationMode(f.c) };
        assert_eq!(status, OK, "{}", f.log.dump());
        f
    }

    /// Set-up, initialisation mode and its end (the passive equilibrium).
    fn init(&self) {
        self.enter_init();
        let status = unsafe { fmi2ExitInitializationMode(self.c) };
        assert_eq!(status, OK, "{}", self.log.dump());
    }

    fn set_real(&self, r: u32, v: f64) -> i32 {
        unsafe { fmi2SetReal(self.c, &r, 1, &v) }
    }
    fn set_int(&self, r: u32, v: i32) -> i32 {
        unsafe { fmi2SetInteger(self.c, &r, 1, &v) }
    }
    fn real(&self, r: u32) -> f64 {
        let mut v = f64::NAN;
        assert_eq!(
            unsafe { fmi2GetReal(self.c, &r, 1, &mut v) },
            OK,
            "{}",
            self.log.dump()
        );
        v
    }
    fn int(&self, r: u32) -> i32 {
        let mut v = -1;
        assert_eq!(unsafe { fmi2GetInteger(self.c, &r, 1, &mut v) }, OK);
        v
    }
    fn step(&self, t: f64, h: f64) -> i32 {
        unsafe { fmi2DoStep(self.c, t, h, FMI2_FALSE) }
    }

    /// All Real and Integer outputs as bit patterns.
    fn outputs(&self) -> Vec<u64> {
        VARIABLES
            .iter()
            .filter(|v| v.causality == myofem::fmi::variables::Causality::Output)
            .map(|v| match v.kind {
                myofem::fmi::variables::Kind::Real => self.real(v.vr).to_bits(),
                _ => self.int(v.vr) as u64,
            })
            .collect()
    }

    /// A short scenario with changing inputs; returns outputs after every step.
    fn run(&self, t0: f64, n: usize) -> Vec<Vec<u64>> {
        let h = 0.01;
        (0..n)
            .map(|i| {
                let t = t0 + i as f64 * h;
                let a = 0.5 + 0.5 * (7.0 * t).sin();
                assert_eq!(self.set_real(vr::ACTIVATION, a), OK);
                assert_eq!(
                    self.set_real(vr::MTU_LENGTH, 0.29 + 0.01 * (3.0 * t).sin()),
                    OK
                );
                assert_eq!(self.set_real(vr::MTU_VELOCITY, 0.03 * (3.0 * t).cos()), OK);
                assert_eq!(self.step(t, h), OK, "{}", self.log.dump());
                self.outputs()
            })
            .collect()
    }

    fn get_state(&self) -> Fmi2FMUstate {
        let mut s: Fmi2FMUstate = null_mut();
        assert_eq!(unsafe { fmi2GetFMUstate(self.c, &mut s) }, OK);
        assert!(!s.is_null());
        s
    }

    fn serialize(&self, s: Fmi2FMUstate) -> Vec<u8> {
        let mut n = 0usize;
        unsafe {
            assert_eq!(fmi2SerializedFMUstateSize(self.c, s, &mut n), OK);
            let mut b = vec![0u8; n];
            assert_eq!(
                fmi2SerializeFMUstate(self.c, s, b.as_mut_ptr() as *mut c_char, n),
                OK
            );
            b
        }
    }

    fn deserialize(&self, b: &[u8]) -> (i32, Fmi2FMUstate) {
        let mut s: Fmi2FMUstate = null_mut();
        let st = unsafe {
            fmi2DeSerializeFMUstate(self.c, b.as_ptr() as *const c_char, b.len(), &mut s)
        };
        (st, s)
    }

    fn free_state(&self, mut s: Fmi2FMUstate) {
        assert_eq!(unsafe { fmi2FreeFMUstate(self.c, &mut s) }, OK);
        assert!(s.is_null());
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        unsafe { fmi2FreeInstance(self.c) };
    }
}

fn finite(v: &[u64]) -> bool {
    v.iter().all(|&b| f64::from_bits(b).is_finite())
}

#[test]
fn version_and_platform() {
    unsafe {
        assert_eq!(CStr::from_ptr(fmi2GetVersion()).to_str().unwrap(), "2.0");
        assert_eq!(
            CStr::from_ptr(fmi2GetTypesPlatform()).to_str().unwrap(),
            "default"
        );
    }
}

#[test]
fn a_simulation_gives_finite_outputs() {
    let f = Fmu::ready();
    let y0 = f.outputs();
    let ys = f.run(0.0, 20);
    assert!(ys.iter().take(19).all(|y| y.len() == y0.len()));
    for v in VARIABLES
        .iter()
        .filter(|v| v.causality == myofem::fmi::variables::Causality::Output)
    {
        if v.kind == myofem::fmi::variables::Kind::Real {
            assert!(f.real(v.vr).is_finite(), "{}", v.name);
        } else {
            assert!(f.int(v.vr) >= 0, "{}", v.name);
        }
    }
    let mut t = 0.0;
    unsafe {
        assert_eq!(
            fmi2GetRealStatus(f.c, FMI2_LAST_SUCCESSFUL_TIME, &mut t),
            OK
        );
        assert!((t - 0.2).abs() < 1e-12);
        assert_eq!(fmi2Terminate(f.c), OK);
    }
    assert_eq!(f.real(vr::TENDON_FORCE).to_bits(), ys[19][0]);
}

#[test]
fn instantiate_rejects_wrong_guid_type_and_arguments() {
    let (f, log) = Fmu::with("{not-the-guid}", FMI2_CO_SIMULATION, None, false);
    assert!(f.is_none());
    assert!(log.has("GUID"), "{}", log.dump());
    let (f, log) = Fmu::with(GUID, FMI2_MODEL_EXCHANGE, None, false);
    assert!(f.is_none());
    assert!(log.has("fmi2ModelExchange"), "{}", log.dump());
    unsafe {
        let log = Log::default();
        let cb = callbacks(&log);
        let guid = CString::new(GUID).unwrap();
        let c = fmi2Instantiate(null(), FMI2_CO_SIMULATION, guid.as_ptr(), null(), &cb, 0, 0);
        assert!(c.is_null());
        assert!(log.has("instanceName"));
        let name = CString::new("x").unwrap();
        let c = fmi2Instantiate(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            guid.as_ptr(),
            null(),
            null(),
            0,
            0,
        );
        assert!(c.is_null());
        let c = fmi2Instantiate(name.as_ptr(), FMI2_CO_SIMULATION, null(), null(), &cb, 0, 0);
        assert!(c.is_null());
    }
    // Messages are printf formats: a literal % arrives as %%.
    let (_, log) = Fmu::with("50%", FMI2_CO_SIMULATION, None, false);
    assert!(log.has("\"50%%\""), "{}", log.dump());
}

#[test]
fn a_null_logger_is_fine() {
    unsafe {
        let cb = Fmi2CallbackFunctions {
            logger: None,
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: null_mut(),
        };
        let name = CString::new("quiet").unwrap();
        let guid = CString::new(GUID).unwrap();
        let c = fmi2Instantiate(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            guid.as_ptr(),
            null(),
            &cb,
            0,
            1,
        );
        assert!(!c.is_null());
        let bad = 2.0;
        let r = vr::ACTIVATION;
        assert_eq!(fmi2SetReal(c, &r, 1, &bad), ERROR);
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), ERROR);
        fmi2FreeInstance(c);
    }
}

#[test]
fn null_pointers_are_errors() {
    let f = Fmu::ready();
    unsafe {
        let mut v = 0.0;
        let r = vr::TENDON_FORCE;
        assert_eq!(fmi2GetReal(f.c, null(), 1, &mut v), ERROR);
        assert_eq!(fmi2GetReal(f.c, &r, 1, null_mut()), ERROR);
        assert_eq!(fmi2SetReal(f.c, &r, 1, null()), ERROR);
        assert_eq!(fmi2GetReal(f.c, null(), 0, null_mut()), OK);
        assert_eq!(fmi2GetFMUstate(f.c, null_mut()), ERROR);
        assert_eq!(fmi2SetFMUstate(f.c, null_mut()), ERROR);
        assert_eq!(fmi2FreeFMUstate(f.c, null_mut()), ERROR);
        assert_eq!(fmi2DeSerializeFMUstate(f.c, null(), 10, null_mut()), ERROR);
        assert_eq!(
            fmi2GetRealStatus(f.c, FMI2_LAST_SUCCESSFUL_TIME, null_mut()),
            ERROR
        );
        assert_eq!(fmi2DoStep(null_mut(), 0.0, 0.1, 0), ERROR);
        assert_eq!(fmi2GetReal(null_mut(), &r, 1, &mut v), ERROR);
        fmi2FreeInstance(null_mut());
    }
    assert_eq!(f.step(0.0, 0.01), OK);
}

#[test]
fn illegal_call_sequences_are_errors_that_change_nothing() {
    let f = Fmu::new();
    unsafe {
        assert_eq!(f.step(0.0, 0.01), ERROR);
        assert!(
            f.log.has("fmi2DoStep: illegal call sequence"),
            "{}",
            f.log.dump()
        );
        assert_eq!(fmi2ExitInitializationMode(f.c), ERROR);
        assert_eq!(fmi2Terminate(f.c), ERROR);
        let mut v = 0.0;
        let r = vr::TENDON_FORCE;
        assert_eq!(fmi2GetReal(f.c, &r, 1, &mut v), ERROR);
        f.init();
        assert_eq!(fmi2SetupExperiment(f.c, 0, 0.0, 0.0, 0, 0.0), ERROR);
        assert_eq!(fmi2EnterInitializationMode(f.c), ERROR);
        assert_eq!(fmi2CancelStep(f.c), ERROR);
        let mut s = 0;
        assert_eq!(fmi2GetStatus(f.c, FMI2_DO_STEP_STATUS, &mut s), ERROR);
        let mut p: Fmi2String = null();
        assert_eq!(fmi2GetStringStatus(f.c, FMI2_PENDING_STATUS, &mut p), ERROR);
        let mut b = FMI2_TRUE;
        assert_eq!(fmi2GetBooleanStatus(f.c, FMI2_TERMINATED, &mut b), OK);
        assert_eq!(b, FMI2_FALSE);
        let mut d = 0.0;
        assert_eq!(
            fmi2GetDirectionalDerivative(f.c, &r, 1, &r, 1, &d, &mut d),
            ERROR
        );
        assert!(f.log.has("providesDirectionalDerivative=false"));
    }
    // still fine
    f.run(0.0, 3);
    unsafe {
        assert_eq!(fmi2Terminate(f.c), OK);
        assert_eq!(f.step(0.03, 0.01), ERROR);
    }
}

#[test]
fn do_step_checks_time_step_size_and_stop_time() {
    let f = Fmu::ready();
    assert_eq!(f.step(0.0, 0.0), ERROR);
    assert_eq!(f.step(0.0, -0.1), ERROR);
    assert_eq!(f.step(0.0, f64::NAN), ERROR);
    assert_eq!(f.step(0.5, 0.01), ERROR);
    assert!(
        f.log.has("does not match the instance time"),
        "{}",
        f.log.dump()
    );
    assert_eq!(f.step(0.0, 10.5), ERROR);
    assert!(f.log.has("stop time"));
    // variable communication step sizes
    assert_eq!(f.step(0.0, 0.01), OK);
    assert_eq!(f.step(0.01, 0.033), OK);
    assert_eq!(f.step(0.043, 0.001), OK);
}

#[test]
fn bad_values_are_rejected_with_a_message_and_nothing_changes() {
    let f = Fmu::ready();
    f.run(0.0, 3);
    let before = f.outputs();
    let act = f.real(vr::ACTIVATION);
    let len = f.real(vr::MTU_LENGTH);
    for (r, v, needle) in [
        (vr::ACTIVATION, 1.5, "activation = 1.5"),
        (vr::ACTIVATION, f64::NAN, "activation = NaN"),
        (vr::MTU_LENGTH, f64::NAN, "mtu.length = NaN"),
        (vr::MTU_LENGTH, f64::INFINITY, "mtu.length = inf"),
        (vr::MTU_LENGTH, 1.0, "[0.28, 0.345] m"),
        (vr::COMPARTMENT_DEEP_DRIVE, -0.1, "compartment.deep.drive"),
        (vr::TENDON_FORCE, 1.0, "is an output"),
        (vr::MATERIAL_MU_MUSCLE, 0.02, "fixed parameter"),
        (9999, 1.0, "unknown Real value reference 9999"),
    ] {
        f.log.take();
        assert_eq!(f.set_real(r, v), ERROR, "{needle}");
        assert!(f.log.has(needle), "{needle}: {}", f.log.dump());
    }
    assert_eq!(f.set_int(vr::MESH_LEVEL, 1), ERROR);
    // A batch with one bad value stores none of them.
    unsafe {
        let rs = [vr::ACTIVATION, vr::MTU_LENGTH];
        let vs = [0.3, f64::NAN];
        assert_eq!(fmi2SetReal(f.c, rs.as_ptr(), 2, vs.as_ptr()), ERROR);
    }
    assert_eq!(f.real(vr::ACTIVATION).to_bits(), act.to_bits());
    assert_eq!(f.real(vr::MTU_LENGTH).to_bits(), len.to_bits());
    assert_eq!(f.outputs(), before);
    // and the simulation goes on
    let ys = f.run(0.03, 3);
    assert!(finite(&ys[2]));
}

#[test]
fn parameters_are_range_checked_and_fixed_after_initialization() {
    let f = Fmu::new();
    for (r, v, needle) in [
        (vr::MESH_LEVEL, 4, "mesh.level = 4"),
        (vr::MESH_LEVEL, -1, "[0, 3]"),
        (vr::SOLVER_METHOD, 3, "solver.method = 3"),
        (vr::INTEGRATOR, 0, "integrator = 0"),
        (vr::SOLVER_ITERATIONS, 1, "is an output"),
    ] {
        assert_eq!(f.set_int(r, v), ERROR);
        assert!(f.log.has(needle), "{needle}: {}", f.log.dump());
    }
    for (r, v, needle) in [
        (vr::MATERIAL_MU_MUSCLE, 0.0, "material.mu_muscle = 0"),
        (vr::MATERIAL_MU_MUSCLE, -1.0, "(0, inf) MPa"),
        (vr::MATERIAL_TENDON_ALPHA, 1.0, "[0, 1)"),
        (vr::TIME_MAX_STEP, f64::NAN, "time.max_step = NaN"),
    ] {
        assert_eq!(f.set_real(r, v), ERROR);
        assert!(f.log.has(needle), "{needle}: {}", f.log.dump());
    }
    assert_eq!(f.set_int(vr::MESH_LEVEL, 0), OK);
    assert_eq!(f.set_int(vr::SOLVER_METHOD, 2), OK);
    assert_eq!(f.set_int(vr::INTEGRATOR, 2), OK);
    assert_eq!(f.set_real(vr::MATERIAL_MU_MUSCLE, 0.02), OK);
    unsafe { assert_eq!(fmi2EnterInitializationMode(f.c), OK) };
    assert_eq!(f.set_real(vr::SOLVER_REL_TOL, 1e-9), OK);
    assert_eq!(f.int(vr::MESH_LEVEL), 0);
    assert_eq!(f.int(vr::SOLVER_METHOD), 2);
    assert_eq!(f.real(vr::MATERIAL_MU_MUSCLE), 0.02);
    assert!(f.real(vr::TENDON_FORCE).is_finite());
    unsafe { assert_eq!(fmi2ExitInitializationMode(f.c), OK) };
    assert_eq!(f.set_int(vr::MESH_LEVEL, 1), ERROR);
    assert!(f.log.has("mesh.level is a fixed parameter"));
    assert_eq!(f.int(vr::MESH_LEVEL), 0);
}

#[test]
fn fmu_state_round_trips_are_bit_exact() {
    let f = Fmu::ready();
    f.run(0.0, 5);
    let s = f.get_state();
    let reference = f.run(0.05, 5);
    unsafe { assert_eq!(fmi2SetFMUstate(f.c, s), OK) };
    assert_eq!(f.run(0.05, 5), reference);

    // serialise, deserialise in another instance, continue there
    let bytes = f.serialize(s);
    let g = Fmu::new();
    let (st, s2) = g.deserialize(&bytes);
    assert_eq!(st, OK, "{}", g.log.dump());
    assert_eq!(g.serialize(s2), bytes);
    unsafe { assert_eq!(fmi2SetFMUstate(g.c, s2), OK, "{}", g.log.dump()) };
    assert_eq!(g.run(0.05, 5), reference);

    // overwrite an existing state in place
    let mut s3 = s2;
    unsafe { assert_eq!(fmi2GetFMUstate(g.c, &mut s3), OK) };
    assert_eq!(s3, s2);
    assert_ne!(g.serialize(s3), bytes);

    f.free_state(s);
    g.free_state(s2);
}

#[test]
fn corrupted_or_truncated_states_are_errors_never_crashes() {
    let (f, s) = Fmu::state_after_three_steps();
    let bytes = f.serialize(s);
    let after = f.run(0.03, 2);
    for i in (0..bytes.len()).step_by(3) {
        let mut b = bytes.clone();
        b[i] ^= 0xA5;
        f.log.take();
        let (st, p) = f.deserialize(&b);
        assert_eq!(st, ERROR, "flip at {i}");
        assert!(p.is_null());
        assert!(f.log.has("fmi2DeSerializeFMUstate"), "{}", f.log.dump());
    }
    for n in [0, 1, 7, 20, 27, bytes.len() / 2, bytes.len() - 1] {
        let (st, p) = f.deserialize(&bytes[..n]);
        assert_eq!(st, ERROR, "truncated to {n}");
        assert!(p.is_null());
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert_eq!(f.deserialize(&longer).0, ERROR);
    assert!(f.log.has("truncated or padded") || f.log.has("checksum"));
    // a failed deserialisation into an existing state leaves that state alone
    let mut kept = s;
    let bad = &bytes[..bytes.len() - 3];
    unsafe {
        assert_eq!(
            fmi2DeSerializeFMUstate(f.c, bad.as_ptr() as *const c_char, bad.len(), &mut kept),
            ERROR
        );
        assert_eq!(kept, s);
        assert_eq!(fmi2SetFMUstate(f.c, s), OK);
    }
    assert_eq!(f.run(0.03, 2), after);
    f.free_state(s);
}

#[test]
fn after_an_error_an_earlier_state_continues_the_simulation() {
    let (f, s) = Fmu::state_after_three_steps();
    let reference = f.run(0.03, 3);
    unsafe { assert_eq!(fmi2SetFMUstate(f.c, s), OK) };
    assert_eq!(f.set_real(vr::ACTIVATION, 1.5), ERROR);
    assert_eq!(f.step(0.7, 0.01), ERROR);
    unsafe { assert_eq!(fmi2SetFMUstate(f.c, s), OK) };
    assert_eq!(f.run(0.03, 3), reference);
    f.free_state(s);
}

#[test]
fn reset_returns_to_defaults_and_the_instance_is_reused() {
    let fresh = Fmu::ready();
    let reference = fresh.run(0.0, 5);

    let f = Fmu::new();
    assert_eq!(f.set_real(vr::MATERIAL_MU_MUSCLE, 0.03), OK);
    assert_eq!(f.set_int(vr::MESH_LEVEL, 0), OK);
    f.init();
    f.run(0.0, 5);
    for _ in 0..3 {
        unsafe { assert_eq!(fmi2Reset(f.c), OK) };
        unsafe { assert_eq!(fmi2EnterInitializationMode(f.c), OK) };
        assert_eq!(f.real(vr::MATERIAL_MU_MUSCLE), 0.015);
        assert_eq!(f.int(vr::MESH_LEVEL), 1);
        assert_eq!(f.real(vr::ACTIVATION), 0.0);
        unsafe {
            fmi2Reset(f.c);
        }
        f.init();
        assert_eq!(f.run(0.0, 5), reference);
    }
}

#[test]
fn parallel_instances_give_identical_results() {
    let results: Vec<Vec<Vec<u64>>> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..4)
            .map(|_| {
                s.spawn(|| {
                    let f = Fmu::ready();
                    let ys = f.run(0.0, 50);
                    let st = f.get_state();
                    let b = f.serialize(st);
                    f.free_state(st);
                    let mut all = ys;
                    all.push(b.iter().map(|&x| x as u64).collect());
                    all
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in &results[1..] {
        assert_eq!(r, &results[0]);
    }
}

#[test]
fn many_instantiate_free_cycles() {
    for i in 0..2000 {
        let f = Fmu::new();
        if i % 100 == 0 {
            f.init();
            assert_eq!(f.step(0.0, 0.01), OK);
            let s = f.get_state();
            f.free_state(s);
        }
    }
}

#[test]
fn logging_honours_categories() {
    let (f, _) = Fmu::with(GUID, FMI2_CO_SIMULATION, None, false);
    let f = f.unwrap();
    f.init();
    assert_eq!(f.step(0.0, 0.01), OK);
    assert!(f.log.take().is_empty(), "logging off: nothing but errors");
    assert_eq!(f.set_real(vr::ACTIVATION, 7.0), ERROR);
    let l = f.log.take();
    assert_eq!(l.len(), 1);
    assert_eq!((l[0].0, l[0].1.as_str()), (ERROR, "logStatusError"));

    let cats = [CString::new("logSolver").unwrap()];
    let ptrs: Vec<*const c_char> = cats.iter().map(|c| c.as_ptr()).collect();
    unsafe { assert_eq!(fmi2SetDebugLogging(f.c, 1, 1, ptrs.as_ptr()), OK) };
    assert_eq!(f.step(0.01, 0.01), OK);
    let l = f.log.take();
    assert!(
        !l.is_empty() && l.iter().all(|(_, c, _)| c == "logSolver"),
        "{l:?}"
    );
    let unknown = [CString::new("logNope").unwrap()];
    let ptrs: Vec<*const c_char> = unknown.iter().map(|c| c.as_ptr()).collect();
    unsafe { assert_eq!(fmi2SetDebugLogging(f.c, 1, 1, ptrs.as_ptr()), ERROR) };
    assert!(f.log.has("logNope"));
    unsafe { assert_eq!(fmi2SetDebugLogging(f.c, 1, 0, null()), OK) };
    let s = f.get_state();
    assert!(f.log.has("FMU state taken"));
    f.free_state(s);
    assert_eq!(f.step(0.02, 0.01), OK);
    assert!(f.log.has("step to t ="));
    assert_eq!(DISCARD, 2);
}

#[test]
fn resource_location_is_parsed_and_percent_decoded() {
    let dir = std::env::temp_dir().join(format!("myofem abi {}", std::process::id()));
    let res = dir.join("resources");
    std::fs::create_dir_all(&res).unwrap();
    let uri = format!("file://{}", res.display().to_string().replace(' ', "%20"));
    for u in [
        uri.clone(),
        uri.replacen("file://", "file:", 1),
        uri.replacen("file://", "file://localhost", 1),
    ] {
        let (f, log) = Fmu::with(GUID, FMI2_CO_SIMULATION, Some(&u), true);
        let f = f.unwrap_or_else(|| panic!("{u}: {}", log.dump()));
        assert!(
            f.log.has(&format!("resource location: {}", res.display())),
            "{u}: {}",
            f.log.dump()
        );
    }
    let (f, _) = Fmu::with(GUID, FMI2_CO_SIMULATION, Some("http://example.org/x"), true);
    let f = f.unwrap();
    assert!(f.log.has("ignoring fmuResourceLocation"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Section names of a little-endian ELF64 file.
fn elf_section_names(b: &[u8]) -> Vec<String> {
    assert_eq!(&b[..5], b"\x7fELF\x02");
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as usize;
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap()) as usize;
    let (shoff, shentsize, shnum, shstrndx) =
        (u64_at(0x28), u16_at(0x3a), u16_at(0x3c), u16_at(0x3e));
    let strtab = u64_at(shoff + shstrndx * shentsize + 0x18);
    (0..shnum)
        .map(|i| {
            let name = strtab + u32_at(shoff + i * shentsize);
            let end = name + b[name..].iter().position(|&c| c == 0).unwrap();
            String::from_utf8_lossy(&b[name..end]).into_owned()
        })
        .collect()
}

#[test]
fn write_fmu_packs_the_library_and_description() {
    let dir = std::env::temp_dir().join(format!("myofem-fmu-{}", std::process::id()));
    let path = myofem::fmi::package::write_fmu(&dir).expect("write_fmu");
    let bytes = std::fs::read(&path).unwrap();
    for name in [
        "modelDescription.xml",
        "binaries/linux64/MyoFEM.so",
        "resources/README.txt",
        "resources/default_config.json",
    ] {
        assert!(
            bytes.windows(name.len()).any(|w| w == name.as_bytes()),
            "{name}"
        );
    }
    assert!(myofem::fmi::MODEL_DESCRIPTION_XML.contains(GUID));
    // Shipped stripped: at most 10 MB, no DWARF in the archive; the debug info is kept
    // next to the .fmu.
    let mut zip = zip::ZipArchive::new(std::fs::File::open(&path).unwrap()).unwrap();
    let mut so = Vec::new();
    std::io::Read::read_to_end(
        &mut zip.by_name("binaries/linux64/MyoFEM.so").unwrap(),
        &mut so,
    )
    .unwrap();
    assert!(so.len() <= 10_000_000, "{} bytes", so.len());
    let sections = elf_section_names(&so);
    assert!(sections.iter().any(|n| n == ".text"), "{sections:?}");
    assert!(
        !sections.iter().any(|n| n.starts_with(".debug")),
        "{sections:?}"
    );
    assert!(dir.join("MyoFEM.so.debug").is_file());
    // The documentation lists every variable of the table with its unit.
    let mut html = String::new();
    std::io::Read::read_to_string(
        &mut zip.by_name("documentation/index.html").unwrap(),
        &mut html,
    )
    .unwrap();
    for v in VARIABLES {
        let row = format!("<tr><td><code>{}</code></td><td>{}</td>", v.name, v.vr);
        assert!(html.contains(&row), "{}", v.name);
        assert!(html.contains(v.unit), "{}", v.unit);
    }
    assert!(html.contains("fast") && html.contains("reference"));
    // The ankle table is the one the model uses.
    let mut text = String::new();
    std::io::Read::read_to_string(
        &mut zip.by_name("resources/ankle_mtu_length.json").unwrap(),
        &mut text,
    )
    .unwrap();
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    let col = |k: &str| -> Vec<f64> {
        j[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    assert_eq!(col("theta_deg"), myofem::ta::ankle::THETA_DEG);
    assert_eq!(col("l_mt_mm"), myofem::ta::ankle::L_MT_MM);
    assert_eq!(col("moment_arm_mm"), myofem::ta::ankle::MOMENT_ARM_MM);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The shipped library holds the model and the FMI layer only: its debug info (kept next
/// to the `.fmu`) names the library's modules, and none of the command-line tools (they
/// live in the binary, `src/cli/`).
#[test]
fn the_shipped_library_holds_no_command_line_tools() {
    let dir = std::env::temp_dir().join(format!("myofem-fmu-tools-{}", std::process::id()));
    myofem::fmi::package::write_fmu(&dir).expect("write_fmu");
    let debug = std::fs::read(dir.join("MyoFEM.so.debug")).unwrap();
    let has = |needle: &str| debug.windows(needle.len()).any(|w| w == needle.as_bytes());
    // A module path as it appears in the debug info: in a mangled (legacy) name,
    // `_ZN6myofem3fmi…`, or inside the name of a generic instance, `myofem::fmi::…`.
    let names = |path: &str| {
        let mangled: String = path
            .split("::")
            .map(|s| format!("{}{s}", s.len()))
            .collect();
        [format!("_ZN{mangled}"), format!("{path}::")]
    };
    // The names are there to be found (without debug info the check below would pass
    // whatever the library holds).
    for module in [
        "myofem::fmi::exports",
        "myofem::model",
        "myofem::simulation",
    ] {
        assert!(
            names(module).iter().any(|n| has(n)),
            "no {module} in the library's debug info"
        );
    }
    for tool in [
        "cli",
        "stress",
        "envelope",
        "io",
        "bench",
        "experiments::write_vtu_series",
    ] {
        for n in names(&format!("myofem::{tool}")) {
            assert!(!has(&n), "the library contains {n}");
        }
    }
    for function in ["write_vtu", "vtu_frame", "kernel_costs", "render_table"] {
        assert!(!has(function), "the library contains {function}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn states_carry_phase_and_configuration() {
    // A state taken before initialisation brings an initialised instance back there.
    let f = Fmu::new();
    assert_eq!(f.set_int(vr::MESH_LEVEL, 0), OK);
    let early = f.get_state();
    f.init();
    f.run(0.0, 2);
    unsafe { assert_eq!(fmi2SetFMUstate(f.c, early), OK) };
    assert_eq!(f.step(0.02, 0.01), ERROR);
    assert!(f.log.has("illegal call sequence"));
    f.init();
    assert_eq!(f.int(vr::MESH_LEVEL), 0);
    let ys = f.run(0.0, 2);

    // A state of an instance with another configuration takes that configuration along.
    let s = f.get_state();
    let blob = f.serialize(s);
    let g = Fmu::ready();
    assert_eq!(g.int(vr::MESH_LEVEL), 1);
    let (st, s2) = g.deserialize(&blob);
    assert_eq!(st, OK);
    unsafe { assert_eq!(fmi2SetFMUstate(g.c, s2), OK, "{}", g.log.dump()) };
    assert_eq!(g.int(vr::MESH_LEVEL), 0);
    assert_eq!(g.outputs(), *ys.last().unwrap());
    assert_eq!(g.run(0.02, 3), f.run(0.02, 3));
    f.free_state(early);
    f.free_state(s);
    g.free_state(s2);
}

// ---- the fidelity preset ----

use myofem::params::{Fidelity, IntegratorKind, SolverKind};

/// Enumeration value of a preset in the model description (1 fast, 2 default, 3 reference).
fn fid(f: Fidelity) -> i32 {
    Fidelity::ALL.iter().position(|&g| g == f).unwrap() as i32 + 1
}

/// The parameters a preset sets, read back through the FMI getters.
#[derive(Debug, PartialEq)]
struct PresetFields {
    fidelity: i32,
    mesh_level: i32,
    solver: i32,
    integrator: i32,
    max_step: f64,
    abs_tol: f64,
}

impl Fmu {
    /// A new instance in initialisation mode, where parameters can be set and read.
    fn configuring() -> Fmu {
        let f = Fmu::new();
        f.enter_init();
        f
    }

    fn enter_init(&self) {
        unsafe {
            assert_eq!(fmi2SetupExperiment(self.c, 0, 0.0, 0.0, 1, 10.0), OK);
            assert_eq!(fmi2EnterInitializationMode(self.c), OK);
        }
    }

    fn preset_fields(&self) -> PresetFields {
        PresetFields {
            fidelity: self.int(vr::FIDELITY),
            mesh_level: self.int(vr::MESH_LEVEL),
            solver: self.int(vr::SOLVER_METHOD),
            integrator: self.int(vr::INTEGRATOR),
            max_step: self.real(vr::TIME_MAX_STEP),
            abs_tol: self.real(vr::SOLVER_ABS_TOL),
        }
    }
}

/// What the getters must return for preset `f` with nothing else set.
fn expected(f: Fidelity) -> PresetFields {
    let p = f.preset();
    PresetFields {
        fidelity: fid(f),
        mesh_level: p.mesh_level as i32,
        solver: match p.solver {
            SolverKind::Newton => 1,
            SolverKind::Broyden => 2,
        },
        integrator: match p.integrator {
            IntegratorKind::Houbolt => 1,
            IntegratorKind::QuasiStatic => 2,
        },
        max_step: p.max_step,
        abs_tol: p.abs_tol,
    }
}

#[test]
fn fidelity_alone_sets_its_preset() {
    let f = Fmu::configuring();
    assert_eq!(f.preset_fields(), expected(Fidelity::Default));
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    let fast = f.preset_fields();
    assert_eq!(fast, expected(Fidelity::Fast));
    assert_eq!(fast.mesh_level, 0);
    assert_eq!(fast.integrator, 2, "quasistatic");
    assert!(
        f.log.has("fidelity = fast: mesh.level 0"),
        "{}",
        f.log.dump()
    );
    // Parameters outside the preset keep their values.
    assert_eq!(f.real(vr::SOLVER_REL_TOL), 1e-9);
    assert_eq!(f.real(vr::MATERIAL_MU_MUSCLE), 0.015);
    // A second preset replaces the first one entirely.
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Reference)), OK);
    assert_eq!(f.preset_fields(), expected(Fidelity::Reference));
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Default)), OK);
    assert_eq!(f.preset_fields(), expected(Fidelity::Default));
}

#[test]
fn explicit_parameters_override_the_preset_in_any_order() {
    // fidelity first, then mesh.level; and the reverse
    let a = Fmu::configuring();
    assert_eq!(a.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    assert_eq!(a.set_int(vr::MESH_LEVEL, 2), OK);
    let b = Fmu::configuring();
    assert_eq!(b.set_int(vr::MESH_LEVEL, 2), OK);
    assert_eq!(b.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    // both in one call, in either order
    let c = Fmu::configuring();
    let d = Fmu::configuring();
    unsafe {
        let rs = [vr::FIDELITY, vr::MESH_LEVEL];
        let vs = [fid(Fidelity::Fast), 2];
        assert_eq!(fmi2SetInteger(c.c, rs.as_ptr(), 2, vs.as_ptr()), OK);
        let rs = [vr::MESH_LEVEL, vr::FIDELITY];
        let vs = [2, fid(Fidelity::Fast)];
        assert_eq!(fmi2SetInteger(d.c, rs.as_ptr(), 2, vs.as_ptr()), OK);
    }
    let want = PresetFields {
        mesh_level: 2,
        ..expected(Fidelity::Fast)
    };
    for (name, f) in [("a", &a), ("b", &b), ("c", &c), ("d", &d)] {
        assert_eq!(f.preset_fields(), want, "{name}");
    }

    // A Real override survives a later change of preset; the last value set wins.
    let e = Fmu::configuring();
    assert_eq!(e.set_real(vr::SOLVER_ABS_TOL, 1e-4), OK);
    assert_eq!(e.set_int(vr::FIDELITY, fid(Fidelity::Reference)), OK);
    assert_eq!(e.set_real(vr::TIME_MAX_STEP, 0.02), OK);
    assert_eq!(e.set_real(vr::TIME_MAX_STEP, 0.004), OK);
    assert_eq!(e.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    assert_eq!(
        e.preset_fields(),
        PresetFields {
            abs_tol: 1e-4,
            max_step: 0.004,
            ..expected(Fidelity::Fast)
        }
    );
    // Setting a parameter to the value it already has still makes it explicit.
    let g = Fmu::configuring();
    assert_eq!(g.set_int(vr::MESH_LEVEL, 1), OK);
    assert_eq!(g.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    assert_eq!(g.int(vr::MESH_LEVEL), 1);
}

#[test]
fn bad_fidelity_values_are_errors_that_change_nothing() {
    let f = Fmu::configuring();
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    assert_eq!(f.set_real(vr::SOLVER_ABS_TOL, 1e-4), OK);
    let before = f.preset_fields();
    for bad in [0, 4, -1, i32::MAX] {
        f.log.take();
        assert_eq!(f.set_int(vr::FIDELITY, bad), ERROR, "{bad}");
        let needle = format!("fidelity = {bad} rejected");
        assert!(f.log.has(&needle), "{needle}: {}", f.log.dump());
        assert!(
            f.log.has("allowed 1 (fast), 2 (default), 3 (reference)"),
            "{}",
            f.log.dump()
        );
        assert_eq!(f.preset_fields(), before, "{bad}");
    }
    // A batch with a bad fidelity stores none of its values.
    unsafe {
        let rs = [vr::MESH_LEVEL, vr::FIDELITY];
        let vs = [3, 4];
        assert_eq!(fmi2SetInteger(f.c, rs.as_ptr(), 2, vs.as_ptr()), ERROR);
    }
    assert_eq!(f.preset_fields(), before);
    // ... and the earlier explicit values still apply under a new preset.
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Reference)), OK);
    assert_eq!(f.real(vr::SOLVER_ABS_TOL), 1e-4);
    assert_eq!(
        f.int(vr::MESH_LEVEL),
        expected(Fidelity::Reference).mesh_level
    );
    // fixed after initialisation like every parameter
    unsafe { assert_eq!(fmi2ExitInitializationMode(f.c), OK, "{}", f.log.dump()) };
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Fast)), ERROR);
    assert!(f.log.has("fidelity is a fixed parameter"));
    assert_eq!(f.int(vr::FIDELITY), fid(Fidelity::Reference));
}

#[test]
fn reset_forgets_the_preset_and_the_explicit_parameters() {
    let f = Fmu::configuring();
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    assert_eq!(f.set_real(vr::SOLVER_ABS_TOL, 1e-4), OK);
    assert_eq!(f.set_int(vr::SOLVER_METHOD, 2), OK);
    assert_eq!(f.int(vr::MESH_LEVEL), 0);
    unsafe { assert_eq!(fmi2Reset(f.c), OK) };
    f.enter_init();
    assert_eq!(f.preset_fields(), expected(Fidelity::Default));
    assert_eq!(f.int(vr::MESH_LEVEL), 1);
    // the overrides made before the reset are gone too
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Reference)), OK);
    assert_eq!(f.preset_fields(), expected(Fidelity::Reference));
}

#[test]
fn states_carry_the_preset_and_the_explicit_parameters() {
    let f = Fmu::configuring();
    assert_eq!(f.set_int(vr::MESH_LEVEL, 0), OK);
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    let s = f.get_state();
    let blob = f.serialize(s);
    // A change after the state was taken is undone by restoring it.
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Reference)), OK);
    unsafe { assert_eq!(fmi2SetFMUstate(f.c, s), OK) };
    assert_eq!(f.preset_fields(), expected(Fidelity::Fast));
    // In another instance: mesh.level stays explicit under a new preset.
    let g = Fmu::configuring();
    let (st, s2) = g.deserialize(&blob);
    assert_eq!(st, OK, "{}", g.log.dump());
    unsafe { assert_eq!(fmi2SetFMUstate(g.c, s2), OK, "{}", g.log.dump()) };
    assert_eq!(g.preset_fields(), expected(Fidelity::Fast));
    assert_eq!(g.set_int(vr::FIDELITY, fid(Fidelity::Reference)), OK);
    assert_eq!(
        g.preset_fields(),
        PresetFields {
            mesh_level: 0,
            ..expected(Fidelity::Reference)
        }
    );
    f.free_state(s);
    g.free_state(s2);
}

#[test]
fn the_fast_preset_runs() {
    let f = Fmu::new();
    assert_eq!(f.set_int(vr::FIDELITY, fid(Fidelity::Fast)), OK);
    f.init();
    assert!(
        f.log.has(&format!(
            "muscle built: full model: mesh level {}",
            Fidelity::Fast.preset().mesh_level
        )),
        "{}",
        f.log.dump()
    );
    assert_eq!(f.set_real(vr::ACTIVATION, 0.5), OK);
    for i in 0..5 {
        assert_eq!(f.step(i as f64 * 0.01, 0.01), OK, "{}", f.log.dump());
    }
    let force = f.real(vr::TENDON_FORCE);
    assert!(force.is_finite() && force > 0.0, "tendon force {force} N");
    assert_eq!(f.preset_fields(), expected(Fidelity::Fast));
}

#[test]
fn cancel_step_is_not_supported_in_any_state() {
    let f = Fmu::new();
    unsafe {
        assert_eq!(fmi2CancelStep(f.c), ERROR);
        f.init();
        assert_eq!(fmi2CancelStep(f.c), ERROR);
    }
    assert!(
        f.log.has("fmi2CancelStep: not supported"),
        "{}",
        f.log.dump()
    );
    assert!(!f.log.has("illegal call sequence"), "{}", f.log.dump());
}

fn setup_with_tolerance(tol: f64) -> (Fmu, i32) {
    let f = Fmu::new();
    let s = unsafe { fmi2SetupExperiment(f.c, FMI2_TRUE, tol, 0.0, FMI2_TRUE, 10.0) };
    (f, s)
}

#[test]
fn setup_experiment_tolerance_scales_the_solver_tolerances() {
    use myofem::fmi::variables::DEFAULT_TOLERANCE;
    let d = myofem::model::ModelConfig::default().solver;
    // The DefaultExperiment tolerance keeps the configured tolerances exactly.
    let (f, s) = setup_with_tolerance(DEFAULT_TOLERANCE);
    assert_eq!(s, OK, "{}", f.log.dump());
    unsafe { assert_eq!(fmi2EnterInitializationMode(f.c), OK) };
    assert_eq!(f.real(vr::SOLVER_ABS_TOL), d.abs_tol);
    assert_eq!(
        f.real(vr::TIME_TOLERANCE),
        myofem::model::ModelConfig::default().time.tolerance
    );
    assert_eq!(f.real(vr::SOLVER_REL_TOL), d.rel_tol);
    assert_eq!(f.real(vr::SOLVER_REDUCED_ABS_TOL), d.reduced_abs_tol);
    // Ten times tighter: all ten times smaller.
    let (f, s) = setup_with_tolerance(DEFAULT_TOLERANCE / 10.0);
    assert_eq!(s, OK);
    unsafe { assert_eq!(fmi2EnterInitializationMode(f.c), OK) };
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    assert!(rel(f.real(vr::SOLVER_ABS_TOL), d.abs_tol / 10.0) < 1e-12);
    assert!(rel(f.real(vr::SOLVER_REL_TOL), d.rel_tol / 10.0) < 1e-12);
    assert!(rel(f.real(vr::SOLVER_REDUCED_ABS_TOL), d.reduced_abs_tol / 10.0) < 1e-12);
    assert!(
        f.log.has("solver.reduced_abs_tol = 2e-3 N"),
        "{}",
        f.log.dump()
    );
    // The internal steps' local error tolerance is scaled too: the preset's 0 (fixed
    // steps) stays 0, whatever the experiment's tolerance.
    assert_eq!(myofem::model::ModelConfig::default().time.tolerance, 0.0);
    assert_eq!(f.real(vr::TIME_TOLERANCE), 0.0);
    assert!(f.log.has("solver.abs_tol = 1e-4 N"), "{}", f.log.dump());
    assert!(f.log.has("time.tolerance = 0e0 mm"), "{}", f.log.dump());
    // An explicit parameter wins over the tolerance, whatever the order.
    assert_eq!(f.set_real(vr::SOLVER_ABS_TOL, 0.5), OK);
    assert_eq!(f.real(vr::SOLVER_ABS_TOL), 0.5);
    // ... and the instance initialises and steps with the mapped tolerance.
    unsafe { assert_eq!(fmi2ExitInitializationMode(f.c), OK) };
    f.run(0.0, 2);
    // Bad tolerances are errors that change nothing.
    for bad in [f64::NAN, f64::INFINITY, 0.0, -1e-4, 2.0] {
        let (f, s) = setup_with_tolerance(bad);
        assert_eq!(s, ERROR, "{bad}");
        assert!(f.log.has("tolerance"), "{}", f.log.dump());
        unsafe { assert_eq!(fmi2EnterInitializationMode(f.c), OK) };
        assert_eq!(f.real(vr::SOLVER_ABS_TOL), d.abs_tol);
    }
}

#[test]
fn a_state_serialised_right_after_a_step_restores_in_a_fresh_instance() {
    let f = Fmu::ready();
    f.run(0.0, 3);
    assert_eq!(f.set_real(vr::ACTIVATION, 0.8), OK);
    assert_eq!(f.step(0.03, 0.01), OK);
    // No output read since the step: the derived ones were never evaluated.
    let s = f.get_state();
    let bytes = f.serialize(s);
    f.free_state(s);
    let reference = f.run(0.04, 4);
    let g = Fmu::new();
    let (st, s) = g.deserialize(&bytes);
    assert_eq!(st, OK, "{}", g.log.dump());
    assert_eq!(unsafe { fmi2SetFMUstate(g.c, s) }, OK, "{}", g.log.dump());
    assert_eq!(g.serialize(s), bytes);
    g.free_state(s);
    let again = g.run(0.04, 4);
    assert_eq!(again, reference);
    assert!(again.iter().all(|y| finite(y)));
}

/// Sets the first derivatives `(vr, value)` for the next step.
fn derivatives(f: &Fmu, d: &[(u32, f64)]) -> i32 {
    let vrs: Vec<u32> = d.iter().map(|x| x.0).collect();
    let vals: Vec<f64> = d.iter().map(|x| x.1).collect();
    let orders = vec![1; d.len()];
    unsafe {
        fmi2SetRealInputDerivatives(f.c, vrs.as_ptr(), d.len(), orders.as_ptr(), vals.as_ptr())
    }
}

#[test]
fn the_derivative_of_mtu_length_is_the_velocity_input() {
    let (a, b) = (Fmu::ready(), Fmu::ready());
    let (mut ya, mut yb) = (Vec::new(), Vec::new());
    for k in 0..5 {
        let t = k as f64 * 0.01;
        let (l, v) = (0.2926 + 0.002 * k as f64, 0.2);
        for f in [&a, &b] {
            assert_eq!(f.set_real(vr::MTU_LENGTH, l), OK);
            assert_eq!(f.set_real(vr::ACTIVATION, 0.3), OK);
        }
        assert_eq!(a.set_real(vr::MTU_VELOCITY, v), OK);
        assert_eq!(
            derivatives(&b, &[(vr::MTU_LENGTH, v)]),
            OK,
            "{}",
            b.log.dump()
        );
        assert_eq!(a.step(t, 0.01), OK);
        assert_eq!(b.step(t, 0.01), OK);
        ya.push(a.outputs());
        yb.push(b.outputs());
    }
    assert_eq!(ya, yb);
    // The tendon end really moved: without velocity the force differs.
    let c = Fmu::ready();
    for k in 0..5 {
        assert_eq!(c.set_real(vr::MTU_LENGTH, 0.2926 + 0.002 * k as f64), OK);
        assert_eq!(c.set_real(vr::ACTIVATION, 0.3), OK);
        assert_eq!(c.step(k as f64 * 0.01, 0.01), OK);
    }
    assert_ne!(c.real(vr::TENDON_FORCE), f64::from_bits(ya[4][0]));
    // A speed out of the range of mtu.velocity is refused.
    assert_eq!(derivatives(&b, &[(vr::MTU_LENGTH, 50.0)]), ERROR);
    assert!(b.log.has("derivative of mtu.length = 50 m/s rejected"));
}

#[test]
fn an_activation_derivative_is_a_linear_ramp_inside_the_step() {
    // One 20 ms step ramping 0 → 1 against six steps of the internal step (1/300 s, the
    // default preset's) at the ramp's value at their ends: the same sub-steps, so the
    // same state.
    let h = myofem::params::Fidelity::Default.preset().max_step;
    let n = (0.02 / h).round() as usize;
    assert_eq!(n, 6);
    let ramp = Fmu::ready();
    assert_eq!(derivatives(&ramp, &[(vr::ACTIVATION, 50.0)]), OK);
    assert_eq!(ramp.step(0.0, 0.02), OK, "{}", ramp.log.dump());
    let steps = Fmu::ready();
    for k in 0..n {
        assert_eq!(
            steps.set_real(vr::ACTIVATION, (k + 1) as f64 / n as f64),
            OK
        );
        assert_eq!(steps.step(k as f64 * h, h), OK);
    }
    let (fr, fs) = (ramp.real(vr::TENDON_FORCE), steps.real(vr::TENDON_FORCE));
    assert!((fr - fs).abs() <= 1e-6 * fs.abs(), "{fr} vs {fs}");
    // Held at 0 instead, the force is the passive one: the ramp acted.
    let passive = Fmu::ready();
    assert_eq!(passive.step(0.0, 0.02), OK);
    assert!(fr > passive.real(vr::TENDON_FORCE) + 1.0);
    // The derivative served its step: the next one holds the input again.
    assert_eq!(ramp.real(vr::ACTIVATION), 0.0);
    // Orders above 1 and the derivative of mtu.velocity are ignored with a warning;
    // non-inputs, order 0 and non-finite values are errors.
    let (r, o, v) = (vr::ACTIVATION, 2, 1.0);
    assert_eq!(
        unsafe { fmi2SetRealInputDerivatives(ramp.c, &r, 1, &o, &v) },
        Status::Warning as i32
    );
    assert_eq!(
        derivatives(&ramp, &[(vr::MTU_VELOCITY, 1.0)]),
        Status::Warning as i32
    );
    assert_eq!(derivatives(&ramp, &[(vr::TENDON_FORCE, 1.0)]), ERROR);
    assert_eq!(derivatives(&ramp, &[(vr::ACTIVATION, f64::NAN)]), ERROR);
    let o = 0;
    assert_eq!(
        unsafe { fmi2SetRealInputDerivatives(ramp.c, &r, 1, &o, &v) },
        ERROR
    );
}

#[test]
fn the_tendon_force_derivative_is_its_change_over_the_last_step() {
    let f = Fmu::ready();
    let (r, one) = (vr::TENDON_FORCE, 1);
    let mut d = f64::NAN;
    assert_eq!(
        unsafe { fmi2GetRealOutputDerivatives(f.c, &r, 1, &one, &mut d) },
        OK
    );
    assert_eq!(d, 0.0);
    let f0 = f.real(vr::TENDON_FORCE);
    assert_eq!(f.set_real(vr::ACTIVATION, 0.5), OK);
    assert_eq!(f.step(0.0, 0.01), OK);
    let f1 = f.real(vr::TENDON_FORCE);
    assert_eq!(
        unsafe { fmi2GetRealOutputDerivatives(f.c, &r, 1, &one, &mut d) },
        OK
    );
    assert_eq!(d, (f1 - f0) / 0.01);
    assert!(d > 0.0);
    let (other, two) = (vr::FASCICLE_DEEP_LENGTH, 2);
    assert_eq!(
        unsafe { fmi2GetRealOutputDerivatives(f.c, &other, 1, &one, &mut d) },
        ERROR
    );
    assert_eq!(
        unsafe { fmi2GetRealOutputDerivatives(f.c, &r, 1, &two, &mut d) },
        ERROR
    );
}

#[test]
fn a_step_needing_too_many_internal_steps_is_refused() {
    let f = Fmu::new();
    unsafe {
        assert_eq!(fmi2SetupExperiment(f.c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(fmi2EnterInitializationMode(f.c), OK);
        assert_eq!(fmi2ExitInitializationMode(f.c), OK);
    }
    assert_eq!(f.step(0.0, 1e6), ERROR);
    assert!(f.log.has("internal steps"), "{}", f.log.dump());
    assert_eq!(f.step(0.0, 0.01), OK);
}

#[test]
fn the_description_declares_no_feedthrough_interpolation_and_metadata() {
    let xml = myofem::fmi::MODEL_DESCRIPTION_XML;
    let outputs = VARIABLES
        .iter()
        .filter(|v| v.causality == myofem::fmi::variables::Causality::Output)
        .count();
    assert_eq!(xml.matches("dependencies=\"\"").count(), outputs);
    for attr in [
        "canInterpolateInputs=\"true\"",
        "maxOutputDerivativeOrder=\"1\"",
        "author=\"",
        "license=\"MIT\"",
        "copyright=\"",
        "generationDateAndTime=\"",
        "tolerance=\"0.0001\"",
    ] {
        assert!(xml.contains(attr), "{attr}");
    }
}

/// The packager ships the trained reduced models of `rom/` in `resources/rom/`, and
/// refuses a folder with a file trained for no preset's model (with its training
/// command) or a corrupted one.
#[test]
fn write_fmu_ships_the_reduced_models_and_refuses_a_stale_or_corrupted_one() {
    use myofem::fmi::package::{write_fmu_with, Options, SHIPPED_ROM_DIR};
    use myofem::rom::TrainedRom;
    let dir = std::env::temp_dir().join(format!("myofem-fmu-rom-{}", std::process::id()));
    let path = write_fmu_with(&dir, &Options::default()).expect("write_fmu");
    let mut zip = zip::ZipArchive::new(std::fs::File::open(&path).unwrap()).unwrap();
    for name in [
        "resources/rom/fast.rom",
        "resources/rom/default.rom",
        "resources/rom/default-3.3ms.rom",
    ] {
        assert!(zip.by_name(name).is_ok(), "{name} not packed");
    }
    let roms = dir.join("roms");
    std::fs::create_dir_all(&roms).unwrap();
    let shipped = std::path::Path::new(SHIPPED_ROM_DIR).join("fast.rom");
    let mut stale = TrainedRom::read(&shipped).unwrap();
    stale.hash ^= 1;
    stale.write(&roms.join("old.rom")).unwrap();
    let opts = Options {
        rom_dir: Some(roms.clone()),
        ..Options::default()
    };
    let e = write_fmu_with(&dir, &opts).expect_err("a stale basis is refused");
    let text = e.to_string();
    assert!(
        text.contains("old.rom") && text.contains("no preset's model"),
        "{text}"
    );
    assert!(text.contains("train-rom --fidelity fast"), "{text}");
    let mut bytes = std::fs::read(&shipped).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(roms.join("old.rom"), &bytes).unwrap();
    let e = write_fmu_with(&dir, &opts).expect_err("a corrupted basis is refused");
    assert!(e.to_string().contains("old.rom"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
