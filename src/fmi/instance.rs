//! One FMU instance: configuration, inputs, the muscle, the life-cycle phase and logging.
//! Everything here is per instance; nothing is global. The muscle is only touched on the
//! instance's own compute threads (`worker`), so that the library can be unloaded.

use std::ffi::CString;
use std::path::PathBuf;

use super::body::Body;
use super::error::{InstanceError, SnapshotProblem};
use super::snapshot::Snapshot;
use super::state::{
    check_tolerance, effective_config, ExplicitParams, InputDerivatives, ParamValue, Phase,
};
use super::types::{escalate, Fmi2CallbackFunctions, Status};
use super::variables::{self, vr, Causality, Kind, Variable, GUID, LOG_CATEGORIES, VARIABLES};
use super::worker::{threads_for, Pool};
use crate::model::{InputRates, Inputs, ModelConfig, ModelError, OutputSet, Outputs};

/// The most internal steps one `fmi2DoStep` may take: a longer step is refused rather
/// than left to run for hours.
pub const MAX_INTERNAL_STEPS: f64 = 1e5;

const INSTANCE_MAGIC: u64 = 0x4d79_6f46_454d_4931; // "MyoFEMI1"

/// Sends one message to the host's logger (if any); `%` is escaped, the logger is printf-like.
pub fn emit(cb: &Fmi2CallbackFunctions, name: &CString, status: Status, category: &str, msg: &str) {
    let Some(logger) = cb.logger else { return };
    let text = msg.replace('%', "%%").replace('\0', " ");
    let (Ok(msg), Ok(cat)) = (CString::new(text), CString::new(category)) else {
        return;
    };
    // SAFETY: the host promised a valid logger; all strings are NUL terminated and outlive the call.
    unsafe {
        logger(
            cb.component_environment,
            name.as_ptr(),
            status as i32,
            cat.as_ptr(),
            msg.as_ptr(),
        )
    };
}

/// The fields are private: the entry points (`exports`) change an instance only through
/// its methods, which keep `config` equal to `effective_config(explicit, tolerance)` and
/// `live` true only while the muscle holds this instance's state.
pub struct Instance {
    magic: u64,
    name: CString,
    callbacks: Fmi2CallbackFunctions,
    logging_on: bool,
    /// Bit i set: `LOG_CATEGORIES[i]` enabled.
    categories: u64,
    /// The unzipped `resources/` folder, if the importer gave a usable one.
    resource_dir: Option<PathBuf>,
    phase: Phase,
    time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    /// `fmi2SetupExperiment`'s tolerance, if given (it scales the solver tolerances).
    tolerance: Option<f64>,
    /// `fmi2Terminated` status: true after a discarded step.
    terminated: bool,
    /// Always `effective_config(&explicit, tolerance)`.
    config: ModelConfig,
    /// The parameters the importer has set since instantiation or the last reset.
    explicit: ExplicitParams,
    inputs: Inputs,
    /// Input derivatives for the next step (cleared when a step completes).
    derivatives: InputDerivatives,
    /// d(tendon.force)/dt at the end of the last completed step (N/s): the change of the
    /// force over that step divided by its length; `None` if not finite.
    force_rate: Option<f64>,
    /// Kept across `fmi2Reset` so a sweep with an unchanged config skips the mesh set-up.
    muscle: Option<Body>,
    /// The muscle holds this instance's current state (initialised with `config`/`inputs`).
    live: bool,
    /// The threads the muscle computes on, started at first use, joined on drop.
    pool: Option<Pool>,
}

fn all_categories() -> u64 {
    (1u64 << LOG_CATEGORIES.len()) - 1
}

fn category_bit(name: &str) -> Option<u64> {
    LOG_CATEGORIES
        .iter()
        .position(|c| *c == name)
        .map(|i| 1u64 << i)
}

/// Index of a compartment drive input (`inputs.drives[i]`).
fn drive_index(field: &str) -> Option<usize> {
    field
        .strip_prefix("inputs.drives[")?
        .strip_suffix(']')?
        .parse()
        .ok()
}

impl Instance {
    pub fn new(name: CString, callbacks: Fmi2CallbackFunctions, logging_on: bool) -> Instance {
        Instance {
            magic: INSTANCE_MAGIC,
            name,
            callbacks,
            logging_on,
            categories: all_categories(),
            resource_dir: None,
            phase: Phase::Instantiated,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            tolerance: None,
            terminated: false,
            config: ModelConfig::default(),
            explicit: ExplicitParams::new(),
            inputs: variables::start_inputs(),
            derivatives: InputDerivatives::new(),
            force_rate: Some(0.0),
            muscle: None,
            live: false,
            pool: None,
        }
    }

    /// Whether this is a live instance (not freed): the check behind every entry point.
    pub fn is_live_instance(&self) -> bool {
        self.magic == INSTANCE_MAGIC
    }

    /// Marks the instance as freed, just before its memory is released.
    pub fn retire(&mut self) {
        self.magic = 0;
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    /// `fmi2Terminated`: true after a discarded step.
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    pub fn resource_dir(&self) -> Option<&std::path::Path> {
        self.resource_dir.as_deref()
    }

    pub fn set_resource_dir(&mut self, dir: PathBuf) {
        self.resource_dir = Some(dir);
    }

    /// `fmi2SetupExperiment` with checked arguments: the start time becomes the current
    /// time, the tolerance rescales the solver tolerances and the internal steps' local
    /// error tolerance.
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>, tolerance: Option<f64>) {
        self.start_time = start;
        self.time = start;
        self.stop_time = stop;
        self.set_tolerance(tolerance);
        self.event(&format!(
            "fmi2SetupExperiment: start {start} s, stop {:?}, tolerance {:?}: \
             solver.abs_tol = {:e} N, solver.reduced_abs_tol = {:e} N, solver.rel_tol = {:e}, \
             time.tolerance = {:e} mm",
            self.stop_time,
            self.tolerance,
            self.config.solver.abs_tol,
            self.config.solver.reduced_abs_tol,
            self.config.solver.rel_tol,
            self.config.time.tolerance
        ));
    }

    pub fn enter_initialization_mode(&mut self) {
        self.phase = Phase::InitializationMode;
        self.live = false;
        self.event("entered initialization mode");
    }

    /// Builds the muscle and its passive equilibrium; on failure the instance is in the
    /// error phase.
    pub fn exit_initialization_mode(&mut self) -> Result<(), InstanceError> {
        match self.ensure_initialized() {
            Ok(()) => {
                self.phase = Phase::StepComplete;
                self.time = self.start_time;
                self.terminated = false;
                self.event("initialized (passive equilibrium)");
                Ok(())
            }
            Err(e) => {
                self.phase = Phase::Error;
                Err(e)
            }
        }
    }

    pub fn terminate(&mut self) {
        self.phase = Phase::Terminated;
        self.event("terminated");
    }

    /// Runs `f` on the muscle slot on the instance's compute threads (see `worker`);
    /// the pool grows when the muscle assembles in parallel.
    fn compute<R: Send>(
        &mut self,
        f: impl FnOnce(&mut Option<Body>) -> R + Send,
    ) -> Result<R, InstanceError> {
        let want = self
            .muscle
            .as_ref()
            .map_or(1, |m| threads_for(m.parallel()));
        if self.pool.as_ref().is_none_or(|p| p.size() < want) {
            self.pool = None;
            self.pool = Some(Pool::new(want)?);
        }
        let slot = &mut self.muscle;
        let pool = self.pool.as_ref().expect("pool started above");
        Ok(pool.run(|| f(slot)))
    }

    /// Discard and worse are always reported so the host can say why; the rest honours
    /// `loggingOn` and the categories of `fmi2SetDebugLogging`.
    pub fn log(&self, status: Status, category: &str, msg: &str) {
        let wanted = status >= Status::Discard
            || (self.logging_on
                && (category_bit(category).is_some_and(|b| self.categories & b != 0)
                    || category_bit("logAll").is_some_and(|b| self.categories & b != 0)));
        if wanted {
            emit(&self.callbacks, &self.name, status, category, msg);
        }
    }

    pub fn error(&self, msg: &str) -> Status {
        self.log(Status::Error, "logStatusError", msg);
        Status::Error
    }

    pub fn warning(&self, msg: &str) -> Status {
        self.log(Status::Warning, "logStatusWarning", msg);
        Status::Warning
    }

    pub fn event(&self, msg: &str) {
        self.log(Status::Ok, "logEvents", msg);
    }

    pub fn set_debug_logging(&mut self, on: bool, cats: &[String]) -> Status {
        if cats.is_empty() {
            self.logging_on = on;
            self.categories = if on { all_categories() } else { 0 };
            return Status::Ok;
        }
        // Known categories are applied even if some are unknown; those make it an error.
        let mut status = Status::Ok;
        let mut bits = 0;
        for c in cats {
            match category_bit(c) {
                Some(b) => bits |= b,
                None => escalate(
                    &mut status,
                    self.error(&format!(
                        "fmi2SetDebugLogging: unknown log category '{c}' (known: {})",
                        LOG_CATEGORIES.join(", ")
                    )),
                ),
            }
        }
        if on {
            self.logging_on = true;
            self.categories = bits;
        } else {
            self.categories &= !bits;
        }
        status
    }

    /// A panic inside an entry point: the muscle may be half updated, so it is dropped.
    pub fn poison(&mut self, func: &str, what: &str) {
        self.muscle = None;
        self.live = false;
        self.phase = Phase::Error;
        self.log(
            Status::Error,
            "logStatusError",
            &format!("{func}: internal error (panic: {what}); restore an FMU state or reset"),
        );
    }

    pub fn reset(&mut self) {
        self.phase = Phase::Instantiated;
        self.time = 0.0;
        self.start_time = 0.0;
        self.stop_time = None;
        self.tolerance = None;
        self.terminated = false;
        self.explicit.clear();
        self.config = effective_config(&self.explicit, self.tolerance);
        self.inputs = variables::start_inputs();
        self.derivatives.clear();
        self.force_rate = Some(0.0);
        self.live = false;
    }

    /// Sets the experiment tolerance (checked by the caller) and rebuilds the configuration.
    pub fn set_tolerance(&mut self, tol: Option<f64>) {
        self.tolerance = tol;
        self.config = effective_config(&self.explicit, self.tolerance);
        self.values_changed();
    }

    /// Builds (or reuses) the muscle and finds the passive equilibrium at the start inputs.
    pub fn ensure_initialized(&mut self) -> Result<(), InstanceError> {
        if self.live && self.muscle.is_some() {
            return Ok(());
        }
        self.live = false;
        let cfg = self.config.clone();
        let resources = self.resource_dir.clone();
        let built = self.compute(|slot| match slot {
            Some(m) if *m.config() == cfg => {
                m.reset();
                Ok::<_, ModelError>(None)
            }
            _ => {
                *slot = None;
                let m = Body::build(&cfg, resources.as_deref())?;
                let what = m.describe();
                *slot = Some(m);
                Ok(Some(what))
            }
        })??;
        if let Some(what) = built {
            self.event(&format!("muscle built: {what}"));
        }
        let inputs = self.inputs.clone();
        let notice = self.compute(|slot| {
            let m = slot.as_mut().expect("muscle built above");
            let names = m.compartment_names();
            if names.len() != inputs.drives.len() {
                return Err(InstanceError::DriveCount {
                    names,
                    drives: inputs.drives.len(),
                });
            }
            m.initialize(&inputs)?;
            Ok::<_, InstanceError>(m.take_notice())
        })??;
        if let Some(n) = notice {
            self.warning(&n);
        }
        self.force_rate = Some(0.0);
        self.live = true;
        Ok(())
    }

    fn real_var(&self, vr: u32) -> Result<&'static Variable, InstanceError> {
        match variables::lookup(vr) {
            Some(v) if v.kind == Kind::Real => Ok(v),
            _ => Err(InstanceError::UnknownReference { kind: "Real", vr }),
        }
    }

    fn int_var(&self, vr: u32) -> Result<&'static Variable, InstanceError> {
        match variables::lookup(vr) {
            Some(v) if v.kind != Kind::Real => Ok(v),
            _ => Err(InstanceError::UnknownReference {
                kind: "Integer",
                vr,
            }),
        }
    }

    /// Whether `v` may be set now; the message names the variable.
    fn settable(&self, v: &Variable) -> Result<(), InstanceError> {
        let output = match v.causality {
            Causality::Output => true,
            Causality::Parameter if self.phase == Phase::StepComplete => false,
            _ => return Ok(()),
        };
        Err(InstanceError::NotSettable {
            name: v.name,
            output,
        })
    }

    /// Stores parameter values set by the importer (already checked) and rebuilds the
    /// configuration from the preset and all explicitly set parameters.
    fn set_parameters(&mut self, sets: impl IntoIterator<Item = (u32, ParamValue)>) {
        let before = self.config.fidelity;
        let mut explicit = self.explicit.clone();
        explicit.extend(sets);
        self.config = effective_config(&explicit, self.tolerance);
        self.explicit = explicit;
        if self.explicit.contains_key(&vr::FIDELITY) && self.config.fidelity != before {
            let f = self.config.fidelity;
            self.event(&format!(
                "fidelity = {}: {}; parameters set individually override it",
                f.name(),
                f.describe()
            ));
        }
    }

    fn values_changed(&mut self) {
        // Before the first step the muscle must be re-initialised with the new values.
        if matches!(self.phase, Phase::Instantiated | Phase::InitializationMode) {
            self.live = false;
        }
    }

    /// The outputs of the current state, with the derived ones `vars` asks for evaluated
    /// (fascicle geometry, the stiffness: only when an importer asks for them). Every
    /// requested output is finite, or this is an error: nothing non-finite is shown.
    fn outputs_for(&mut self, vars: &[&Variable]) -> Result<Outputs, InstanceError> {
        let wanted: Vec<&Variable> = vars
            .iter()
            .copied()
            .filter(|v| v.causality == Causality::Output)
            .collect();
        if wanted.is_empty() {
            return Ok(Outputs::default());
        }
        if self.phase == Phase::InitializationMode {
            self.ensure_initialized()?;
        }
        if !(self.live && self.muscle.is_some()) {
            return Err(InstanceError::NoState);
        }
        let mut sel = OutputSet::default();
        for v in &wanted {
            variables::select_output(v.vr, &mut sel);
        }
        let mut o = self.compute(|slot| slot.as_mut().map(|m| m.outputs_selected(sel)))?;
        let o = o.as_mut().ok_or(InstanceError::NoState)?;
        let (mut cfg, mut u) = (self.config.clone(), self.inputs.clone());
        for v in wanted.iter().filter(|v| v.kind == Kind::Real) {
            let x = variables::real_slot(v.vr, &mut cfg, &mut u, o).map(|x| *x);
            if !x.is_some_and(f64::is_finite) {
                return Err(InstanceError::NotEvaluated {
                    name: v.name,
                    got: x,
                });
            }
        }
        Ok(o.clone())
    }

    /// Reads the values of `vrs` into `out`: `var` checks each reference, `read` takes
    /// the value from (copies of) the configuration and inputs and the outputs.
    fn get_values<T>(
        &mut self,
        vrs: &[u32],
        out: &mut [T],
        var: fn(&Self, u32) -> Result<&'static Variable, InstanceError>,
        read: impl Fn(&Variable, &mut ModelConfig, &mut Inputs, &mut Outputs) -> Option<T>,
    ) -> Result<(), InstanceError> {
        let vars = vrs
            .iter()
            .map(|&vr| var(self, vr))
            .collect::<Result<Vec<_>, _>>()?;
        let mut y = self.outputs_for(&vars)?;
        let (mut cfg, mut u) = (self.config.clone(), self.inputs.clone());
        for (v, o) in vars.iter().zip(out.iter_mut()) {
            *o = read(v, &mut cfg, &mut u, &mut y).ok_or(InstanceError::NoStorage(v.name))?;
        }
        Ok(())
    }

    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), InstanceError> {
        self.get_values(vrs, out, Self::real_var, |v, cfg, u, y| {
            variables::real_slot(v.vr, cfg, u, y).map(|x| *x)
        })
    }

    /// All values are checked before any is stored: on error nothing changes.
    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> Result<(), InstanceError> {
        for (&vr, &x) in vrs.iter().zip(vals) {
            let v = self.real_var(vr)?;
            self.settable(v)?;
            v.check_value(x)?;
        }
        let mut params = Vec::new();
        let mut y = Outputs::default();
        for (&vr, &x) in vrs.iter().zip(vals) {
            if variables::lookup(vr).is_some_and(|v| v.causality == Causality::Parameter) {
                params.push((vr, ParamValue::Real(x)));
            } else if let Some(slot) =
                variables::real_slot(vr, &mut self.config, &mut self.inputs, &mut y)
            {
                *slot = x;
            }
        }
        if !params.is_empty() {
            self.set_parameters(params);
        }
        if !vrs.is_empty() {
            self.values_changed();
        }
        Ok(())
    }

    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), InstanceError> {
        self.get_values(vrs, out, Self::int_var, |v, cfg, _, y| {
            variables::get_integer(v.vr, cfg, y)
        })
    }

    pub fn set_integer(&mut self, vrs: &[u32], vals: &[i32]) -> Result<(), InstanceError> {
        for (&vr, &x) in vrs.iter().zip(vals) {
            let v = self.int_var(vr)?;
            self.settable(v)?;
            v.check_value(x as f64)?;
            let mut probe = self.config.clone();
            if !variables::set_integer(vr, &mut probe, x) {
                return Err(InstanceError::Range(variables::RangeError {
                    name: v.name,
                    value: x as f64,
                    finite: false,
                    allowed: v.range_text(),
                }));
            }
        }
        if !vrs.is_empty() {
            self.set_parameters(
                vrs.iter()
                    .zip(vals)
                    .map(|(&vr, &x)| (vr, ParamValue::Integer(x))),
            );
            self.values_changed();
        }
        Ok(())
    }

    /// `fmi2SetRealInputDerivatives`: checks everything first, then stores the first
    /// derivatives for the next step. `mtu.length`'s is the speed of the tendon end inside
    /// the step (it takes the place of `mtu.velocity`); those of `activation` and the
    /// drives make them linear ramps. Orders above 1 and the derivative of `mtu.velocity`
    /// are ignored with a warning.
    pub fn set_input_derivatives(
        &mut self,
        vrs: &[u32],
        orders: &[i32],
        vals: &[f64],
    ) -> Result<Status, InstanceError> {
        let mut status = Status::Ok;
        let mut keep = Vec::new();
        for ((&r, &order), &x) in vrs.iter().zip(orders).zip(vals) {
            let v = match variables::lookup(r) {
                Some(v) if v.causality == Causality::Input && v.kind == Kind::Real => v,
                Some(v) => return Err(InstanceError::NotRealInput(v.name)),
                None => {
                    return Err(InstanceError::UnknownReference {
                        kind: "Real input",
                        vr: r,
                    })
                }
            };
            if order < 1 {
                return Err(InstanceError::DerivativeOrder {
                    name: v.name,
                    order,
                });
            }
            if !x.is_finite() {
                return Err(InstanceError::NonFiniteDerivative {
                    name: v.name,
                    value: x,
                });
            }
            if order > 1 {
                escalate(
                    &mut status,
                    self.warning(&format!(
                        "fmi2SetRealInputDerivatives: order {order} of {} ignored \
                         (inputs are interpolated linearly)",
                        v.name
                    )),
                );
                continue;
            }
            match v.field {
                "inputs.mtu_velocity" => {
                    escalate(
                        &mut status,
                        self.warning(
                            "fmi2SetRealInputDerivatives: the derivative of mtu.velocity is \
                             ignored (the tendon end moves on a straight ramp inside a step)",
                        ),
                    );
                    continue;
                }
                "inputs.mtu_length" => {
                    let speed = variables::lookup(vr::MTU_VELOCITY)
                        .ok_or(InstanceError::NoStorage("mtu.velocity"))?;
                    speed
                        .check_value(x)
                        .map_err(|_| InstanceError::LengthRate {
                            value: x,
                            allowed: speed.range_text(),
                        })?;
                }
                _ => {}
            }
            keep.push((r, x));
        }
        self.derivatives.extend(keep);
        Ok(status)
    }

    /// The inputs and ramps of the next step, input derivatives applied.
    fn step_inputs(&self) -> (Inputs, InputRates) {
        let mut u = self.inputs.clone();
        let mut rates = InputRates {
            activation: 0.0,
            drives: vec![0.0; u.drives.len()],
        };
        for (&r, &d) in &self.derivatives {
            let Some(v) = variables::lookup(r) else {
                continue;
            };
            match v.field {
                "inputs.mtu_length" => u.mtu_velocity = d,
                "inputs.activation" => rates.activation = d,
                f => {
                    if let Some(slot) = drive_index(f).and_then(|i| rates.drives.get_mut(i)) {
                        *slot = d;
                    }
                }
            }
        }
        (u, rates)
    }

    /// `fmi2GetRealOutputDerivatives`: the first derivative of `tendon.force`.
    pub fn output_derivatives(
        &self,
        vrs: &[u32],
        orders: &[i32],
        out: &mut [f64],
    ) -> Result<(), InstanceError> {
        for ((&r, &order), o) in vrs.iter().zip(orders).zip(out.iter_mut()) {
            if r != vr::TENDON_FORCE || order != 1 {
                let name = variables::lookup(r).map_or("an unknown variable", |v| v.name);
                return Err(InstanceError::OutputDerivative { name, order });
            }
            *o = self.force_rate.ok_or(InstanceError::ForceRateNotFinite)?;
        }
        Ok(())
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        let tol = 1e-9 * (1.0 + self.time.abs().max(h.abs()));
        if !(h.is_finite() && h > 0.0) {
            return self.error(&format!(
                "fmi2DoStep: communicationStepSize = {h} s must be finite and > 0"
            ));
        }
        if !t.is_finite() || (t - self.time).abs() > tol {
            return self.error(&format!(
                "fmi2DoStep: currentCommunicationPoint = {t} s does not match the instance time {} s",
                self.time
            ));
        }
        if let Some(stop) = self.stop_time {
            if t + h > stop + tol {
                return self.error(&format!(
                    "fmi2DoStep: step to {} s goes past the stop time {stop} s",
                    t + h
                ));
            }
        }
        let internal = h / self.config.time.max_step;
        if internal > MAX_INTERNAL_STEPS {
            return self.error(&format!(
                "fmi2DoStep: communicationStepSize = {h} s would take {internal:.3e} internal steps \
                 of time.max_step = {} s (at most {MAX_INTERNAL_STEPS:e}); take shorter steps",
                self.config.time.max_step
            ));
        }
        if !(self.time + h).is_finite() {
            return self.error(&format!(
                "fmi2DoStep: the step to t = {t} + {h} s does not have a finite end"
            ));
        }
        if !(self.live && self.muscle.is_some()) {
            self.phase = Phase::Error;
            return self.error("fmi2DoStep: no muscle (internal error)");
        }
        let (u, rates) = self.step_inputs();
        let time = self.time;
        let r = self.compute(|slot| {
            let Some(m) = slot.as_mut() else {
                return (None, Err(ModelError::BadState("no muscle".into())));
            };
            let f0 = m.outputs_selected(OutputSet::default()).tendon_force;
            let stepped = m.step_ramped(time, h, &u, &rates);
            let notice = m.take_notice();
            let y = stepped.map(|()| m.outputs_selected(OutputSet::default()));
            (notice, y.map(|y| (f0, y)))
        });
        let r = match r {
            Ok((notice, r)) => {
                if let Some(n) = notice {
                    self.warning(&format!("fmi2DoStep: {n}"));
                }
                r
            }
            Err(e) => return self.error(&format!("fmi2DoStep: {e}")),
        };
        let r = r.map(|(f0, y)| {
            let rate = (y.tendon_force - f0) / h;
            self.force_rate = rate.is_finite().then_some(rate);
            self.derivatives.clear();
            y
        });
        self.finish_step(t, h, r)
    }

    /// Phase, time and log after the muscle's step returned `r` for the step `t → t + h`.
    pub fn finish_step(&mut self, t: f64, h: f64, r: Result<Outputs, ModelError>) -> Status {
        match r {
            Ok(o) => {
                self.time = t + h;
                let msg = format!(
                    "step to t = {} s: {} iterations, {} factorizations, volume error {:e}",
                    self.time, o.iterations, o.factorizations, o.volume_error
                );
                self.log(Status::Ok, "logSolver", &msg);
                Status::Ok
            }
            Err(ModelError::NotConverged(why)) => {
                self.phase = Phase::StepFailed;
                self.terminated = true;
                self.log(
                    Status::Discard,
                    "logStatusDiscard",
                    &format!(
                        "fmi2DoStep: step from t = {} s with h = {h} s did not converge ({why}); \
                         state kept at t = {} s",
                        self.time, self.time
                    ),
                );
                Status::Discard
            }
            Err(e) => {
                self.phase = Phase::Error;
                self.error(&format!("fmi2DoStep at t = {} s: {e}", self.time))
            }
        }
    }

    pub fn snapshot(&mut self) -> Result<Snapshot, InstanceError> {
        let muscle = match self.live {
            true => self.compute(|slot| slot.as_ref().map(|m| m.save_state()))?,
            false => None,
        };
        Ok(Snapshot {
            guid: GUID.to_string(),
            phase: self.phase,
            time: self.time,
            start_time: self.start_time,
            stop_time: self.stop_time,
            tolerance: self.tolerance,
            terminated: self.terminated,
            config: self.config.clone(),
            explicit: self.explicit.iter().map(|(&r, &x)| (r, x)).collect(),
            inputs: self.inputs.clone(),
            derivatives: self.derivatives.iter().map(|(&r, &x)| (r, x)).collect(),
            force_rate: self.force_rate,
            muscle,
        })
    }

    fn check_snapshot(s: &Snapshot) -> Result<(), InstanceError> {
        use SnapshotProblem as P;
        if s.guid != GUID {
            return Err(P::OtherModel(s.guid.clone()).into());
        }
        s.config.validate().map_err(P::Config)?;
        if let Some(tol) = s.tolerance {
            check_tolerance(tol)?;
        }
        let finite = |x: f64| x.is_finite();
        if !(finite(s.time) && finite(s.start_time) && s.stop_time.is_none_or(finite)) {
            return Err(P::NonFiniteTime.into());
        }
        if s.force_rate.is_some_and(|x| !x.is_finite()) {
            return Err(P::NonFiniteForceRate.into());
        }
        let mut explicit = ExplicitParams::new();
        for &(r, x) in &s.explicit {
            let v = variables::lookup(r)
                .filter(|v| v.causality == Causality::Parameter)
                .ok_or(P::NotAParameter(r))?;
            match (v.kind, x) {
                (Kind::Real, ParamValue::Real(x)) => v.check_value(x)?,
                (Kind::Integer | Kind::Enumeration, ParamValue::Integer(x)) => {
                    v.check_value(x as f64)?
                }
                _ => return Err(P::WrongType(v.name).into()),
            }
            if explicit.insert(r, x).is_some() {
                return Err(P::SetTwice(v.name).into());
            }
        }
        if effective_config(&explicit, s.tolerance) != s.config {
            return Err(P::ConfigMismatch.into());
        }
        let mut seen = InputDerivatives::new();
        for &(r, x) in &s.derivatives {
            let ok = variables::lookup(r).is_some_and(|v| {
                v.causality == Causality::Input
                    && v.kind == Kind::Real
                    && v.field != "inputs.mtu_velocity"
            });
            if !ok || !x.is_finite() || seen.insert(r, x).is_some() {
                return Err(P::BadDerivative(r, x).into());
            }
        }
        let stepping = matches!(
            s.phase,
            Phase::StepComplete | Phase::StepFailed | Phase::Terminated
        );
        if stepping && s.muscle.is_none() {
            return Err(P::NoMuscle(s.phase).into());
        }
        let mut u = s.inputs.clone();
        if u.drives.len() != variables::start_inputs().drives.len() {
            return Err(P::DriveCount.into());
        }
        let mut cfg = s.config.clone();
        let mut y = Outputs::default();
        for v in VARIABLES.iter().filter(|v| v.causality == Causality::Input) {
            if let Some(x) = variables::real_slot(v.vr, &mut cfg, &mut u, &mut y) {
                v.check_value(*x)?;
            }
        }
        Ok(())
    }

    /// Puts the instance where the snapshot was; on error the instance is unchanged.
    pub fn restore(&mut self, s: &Snapshot) -> Result<(), InstanceError> {
        Self::check_snapshot(s)?;
        if let Some(bytes) = &s.muscle {
            let cfg = &s.config;
            let resources = self.resource_dir.clone();
            self.compute(|slot| match slot.as_mut() {
                Some(m) if m.config() == cfg => m.load_state(bytes),
                _ => {
                    let mut m = Body::build(cfg, resources.as_deref())?;
                    m.load_state(bytes)?;
                    *slot = Some(m);
                    Ok(())
                }
            })??;
            self.live = true;
        } else {
            self.live = false;
        }
        // A discarded step leaves the state at the start of that step, which is good.
        let (phase, terminated) = match s.phase {
            Phase::StepFailed => (Phase::StepComplete, false),
            p => (p, s.terminated),
        };
        self.phase = phase;
        self.terminated = terminated;
        self.time = s.time;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.tolerance = s.tolerance;
        self.config = s.config.clone();
        self.explicit = s.explicit.iter().copied().collect();
        self.inputs = s.inputs.clone();
        self.derivatives = s.derivatives.iter().copied().collect();
        self.force_rate = s.force_rate;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ready() -> Instance {
        let cb = Fmi2CallbackFunctions {
            logger: None,
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: std::ptr::null_mut(),
        };
        let mut inst = Instance::new(CString::new("t").unwrap(), cb, true);
        inst.ensure_initialized().unwrap();
        inst.phase = Phase::StepComplete;
        assert_eq!(inst.do_step(0.0, 0.01), Status::Ok);
        inst
    }

    /// A ready instance, its state, and what it says when its next step fails with `e`.
    fn failed_step(e: ModelError) -> (Instance, Snapshot, Status) {
        let mut inst = ready();
        let good = inst.snapshot().unwrap();
        let s = inst.finish_step(0.01, 0.01, Err(e));
        (inst, good, s)
    }

    #[test]
    fn not_converged_is_a_discard_at_the_last_good_time() {
        let (mut inst, before, s) = failed_step(ModelError::NotConverged("test".into()));
        assert_eq!(s, Status::Discard);
        assert_eq!(inst.phase, Phase::StepFailed);
        assert!(inst.terminated);
        assert_eq!(inst.time, 0.01);
        // A state taken after the discard continues as a completed step.
        let after = inst.snapshot().unwrap();
        assert_eq!(after.muscle, before.muscle);
        inst.restore(&after).unwrap();
        assert_eq!(inst.phase, Phase::StepComplete);
        assert!(!inst.terminated);
        assert_eq!(inst.do_step(0.01, 0.01), Status::Ok);
    }

    #[test]
    fn other_model_errors_are_errors_recoverable_from_a_state() {
        let (mut inst, good, s) = failed_step(ModelError::InvalidInput("x".into()));
        assert_eq!(s, Status::Error);
        assert_eq!(inst.phase, Phase::Error);
        inst.restore(&good).unwrap();
        assert_eq!(inst.phase, Phase::StepComplete);
        assert_eq!(inst.do_step(0.01, 0.01), Status::Ok);
    }

    #[test]
    fn poisoned_instance_rebuilds_its_muscle_from_a_state() {
        let mut inst = ready();
        let good = inst.snapshot().unwrap();
        inst.poison("test", "boom");
        assert!(inst.muscle.is_none());
        inst.restore(&good).unwrap();
        assert_eq!(inst.do_step(0.01, 0.01), Status::Ok);
    }
}
