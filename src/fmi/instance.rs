//! One FMU instance: configuration, inputs, cached outputs, the muscle, the life-cycle phase
//! and logging. Everything here is per instance; nothing is global.

use std::collections::BTreeMap;
use std::ffi::CString;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::snapshot::{Phase, Snapshot};
use super::types::{escalate, Fmi2CallbackFunctions, Status};
use super::variables::{self, vr, Causality, Kind, Variable, GUID, LOG_CATEGORIES, VARIABLES};
use crate::model::{Inputs, ModelConfig, ModelError, Muscle, OutputSet, Outputs};

pub const INSTANCE_MAGIC: u64 = 0x4d79_6f46_454d_4931; // "MyoFEMI1"

/// A parameter value set by the importer (range checked when it was set).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ParamValue {
    Real(f64),
    Integer(i32),
}

/// Parameters set by the importer, by value reference; the last value set wins.
pub type ExplicitParams = BTreeMap<u32, ParamValue>;

/// The effective configuration: the preset of `fidelity` (the default one if it was not
/// set), then every other parameter the importer set. The order of the calls does not matter.
pub fn effective_config(explicit: &ExplicitParams) -> ModelConfig {
    let mut base = ModelConfig::default();
    if let Some(&ParamValue::Integer(x)) = explicit.get(&vr::FIDELITY) {
        variables::set_integer(vr::FIDELITY, &mut base, x);
    }
    let mut cfg = ModelConfig::preset(base.fidelity);
    let (mut u, mut y) = (variables::start_inputs(), Outputs::default());
    for (&r, &x) in explicit {
        match x {
            ParamValue::Real(x) => {
                if let Some(slot) = variables::real_slot(r, &mut cfg, &mut u, &mut y) {
                    *slot = x;
                }
            }
            ParamValue::Integer(x) => {
                variables::set_integer(r, &mut cfg, x);
            }
        }
    }
    cfg
}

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

pub struct Instance {
    pub magic: u64,
    pub name: CString,
    pub callbacks: Fmi2CallbackFunctions,
    pub logging_on: bool,
    /// Bit i set: `LOG_CATEGORIES[i]` enabled.
    pub categories: u64,
    pub resource_dir: Option<PathBuf>,
    pub phase: Phase,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub tolerance: Option<f64>,
    /// `fmi2Terminated` status: true after a discarded step.
    pub terminated: bool,
    /// Always `effective_config(&explicit)`.
    pub config: ModelConfig,
    /// The parameters the importer has set since instantiation or the last reset.
    pub explicit: ExplicitParams,
    pub inputs: Inputs,
    pub outputs: Outputs,
    /// Kept across `fmi2Reset` so a sweep with an unchanged config skips the mesh set-up.
    pub muscle: Option<Muscle>,
    /// The muscle holds this instance's current state (initialised with `config`/`inputs`).
    pub live: bool,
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
            outputs: Outputs::default(),
            muscle: None,
            live: false,
        }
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
        self.config = effective_config(&self.explicit);
        self.inputs = variables::start_inputs();
        self.outputs = Outputs::default();
        self.live = false;
    }

    /// Builds (or reuses) the muscle and finds the passive equilibrium at the start inputs.
    pub fn ensure_initialized(&mut self) -> Result<(), String> {
        if self.live && self.muscle.is_some() {
            return Ok(());
        }
        self.live = false;
        let reuse = matches!(&self.muscle, Some(m) if *m.config() == self.config);
        if reuse {
            if let Some(m) = self.muscle.as_mut() {
                m.reset();
            }
        } else {
            self.muscle = None;
            let m = Muscle::new(&self.config).map_err(|e| e.to_string())?;
            self.event(&format!(
                "muscle built: mesh level {}, compartments {:?}",
                self.config.mesh_level,
                m.compartment_names()
            ));
            self.muscle = Some(m);
        }
        let Some(m) = self.muscle.as_mut() else {
            return Err("muscle missing".into());
        };
        let names = m.compartment_names();
        if names.len() != self.inputs.drives.len() {
            return Err(format!(
                "the model has compartments {names:?}, the FMU interface has {} drive inputs",
                self.inputs.drives.len()
            ));
        }
        m.initialize(&self.inputs).map_err(|e| e.to_string())?;
        self.outputs = m.outputs_selected(OutputSet::default());
        self.live = true;
        Ok(())
    }

    fn real_var(&self, vr: u32) -> Result<&'static Variable, String> {
        match variables::lookup(vr) {
            Some(v) if v.kind == Kind::Real => Ok(v),
            _ => Err(format!("unknown Real value reference {vr}")),
        }
    }

    fn int_var(&self, vr: u32) -> Result<&'static Variable, String> {
        match variables::lookup(vr) {
            Some(v) if v.kind != Kind::Real => Ok(v),
            _ => Err(format!("unknown Integer value reference {vr}")),
        }
    }

    /// Whether `v` may be set now; the message names the variable.
    fn settable(&self, v: &Variable) -> Result<(), String> {
        match v.causality {
            Causality::Output => Err(format!("{} is an output and cannot be set", v.name)),
            Causality::Parameter if self.phase == Phase::StepComplete => Err(format!(
                "{} is a fixed parameter and cannot be set after initialization",
                v.name
            )),
            _ => Ok(()),
        }
    }

    /// Stores parameter values set by the importer (already checked) and rebuilds the
    /// configuration from the preset and all explicitly set parameters.
    fn set_parameters(&mut self, sets: impl IntoIterator<Item = (u32, ParamValue)>) {
        let before = self.config.fidelity;
        let mut explicit = self.explicit.clone();
        explicit.extend(sets);
        self.config = effective_config(&explicit);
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

    /// Makes the requested outputs current. Derived outputs are evaluated only when an
    /// importer asks for them: fascicle geometry for `fascicle.*`, the stiffness (one
    /// extra assembly and factorisation) for `tendon.stiffness`.
    fn outputs_ready(&mut self, vars: &[&Variable]) -> Result<(), String> {
        if !vars.iter().any(|v| v.causality == Causality::Output) {
            return Ok(());
        }
        if self.phase == Phase::InitializationMode {
            self.ensure_initialized()?;
        }
        if let (true, Some(m)) = (self.live, self.muscle.as_mut()) {
            let sel = OutputSet {
                geometry: vars.iter().any(|v| v.name.starts_with("fascicle.")),
                stiffness: vars.iter().any(|v| v.name == "tendon.stiffness"),
            };
            let o = m.outputs_selected(sel);
            let y = &mut self.outputs;
            y.tendon_force = o.tendon_force;
            y.volume_error = o.volume_error;
            y.iterations = o.iterations;
            y.factorizations = o.factorizations;
            if sel.geometry {
                y.fascicle_superficial_length = o.fascicle_superficial_length;
                y.fascicle_deep_length = o.fascicle_deep_length;
                y.fascicle_superficial_pennation = o.fascicle_superficial_pennation;
                y.fascicle_deep_pennation = o.fascicle_deep_pennation;
            }
            if sel.stiffness {
                y.tendon_stiffness = o.tendon_stiffness;
            }
        }
        Ok(())
    }

    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        let vars = vrs
            .iter()
            .map(|&vr| self.real_var(vr))
            .collect::<Result<Vec<_>, _>>()?;
        self.outputs_ready(&vars)?;
        for (v, o) in vars.iter().zip(out.iter_mut()) {
            *o = variables::real_slot(v.vr, &mut self.config, &mut self.inputs, &mut self.outputs)
                .map(|x| *x)
                .ok_or_else(|| format!("{} has no storage", v.name))?;
        }
        Ok(())
    }

    /// All values are checked before any is stored: on error nothing changes.
    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> Result<(), String> {
        for (&vr, &x) in vrs.iter().zip(vals) {
            let v = self.real_var(vr)?;
            self.settable(v)?;
            v.check_value(x)?;
        }
        let mut params = Vec::new();
        for (&vr, &x) in vrs.iter().zip(vals) {
            if variables::lookup(vr).is_some_and(|v| v.causality == Causality::Parameter) {
                params.push((vr, ParamValue::Real(x)));
            } else if let Some(slot) =
                variables::real_slot(vr, &mut self.config, &mut self.inputs, &mut self.outputs)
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

    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<(), String> {
        let vars = vrs
            .iter()
            .map(|&vr| self.int_var(vr))
            .collect::<Result<Vec<_>, _>>()?;
        self.outputs_ready(&vars)?;
        for (v, o) in vars.iter().zip(out.iter_mut()) {
            *o = variables::get_integer(v.vr, &self.config, &self.outputs)
                .ok_or_else(|| format!("{} has no storage", v.name))?;
        }
        Ok(())
    }

    pub fn set_integer(&mut self, vrs: &[u32], vals: &[i32]) -> Result<(), String> {
        for (&vr, &x) in vrs.iter().zip(vals) {
            let v = self.int_var(vr)?;
            self.settable(v)?;
            v.check_value(x as f64)?;
            let mut probe = self.config.clone();
            if !variables::set_integer(vr, &mut probe, x) {
                return Err(format!(
                    "{} = {x} rejected: allowed {}",
                    v.name,
                    v.range_text()
                ));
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
        let Some(m) = self.muscle.as_mut() else {
            self.phase = Phase::Error;
            return self.error("fmi2DoStep: no muscle (internal error)");
        };
        let r = m.step(self.time, h, &self.inputs);
        if r.is_ok() {
            self.outputs = m.outputs_selected(OutputSet::default());
        }
        self.finish_step(t, h, r)
    }

    /// Phase, time and log after `Muscle::step` returned `r` for the step `t → t + h`.
    pub fn finish_step(&mut self, t: f64, h: f64, r: Result<(), ModelError>) -> Status {
        match r {
            Ok(()) => {
                self.time = t + h;
                let o = &self.outputs;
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

    pub fn snapshot(&self) -> Snapshot {
        let muscle = match (&self.muscle, self.live) {
            (Some(m), true) => Some(m.save_state()),
            _ => None,
        };
        Snapshot {
            guid: GUID.to_string(),
            phase: self.phase,
            time: self.time,
            start_time: self.start_time,
            stop_time: self.stop_time,
            terminated: self.terminated,
            config: self.config.clone(),
            explicit: self.explicit.iter().map(|(&r, &x)| (r, x)).collect(),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            muscle,
        }
    }

    fn check_snapshot(s: &Snapshot) -> Result<(), String> {
        if s.guid != GUID {
            return Err(format!("state of model {}, this FMU is {GUID}", s.guid));
        }
        s.config.validate().map_err(|e| e.to_string())?;
        let mut explicit = ExplicitParams::new();
        for &(r, x) in &s.explicit {
            let v = variables::lookup(r)
                .filter(|v| v.causality == Causality::Parameter)
                .ok_or_else(|| format!("state sets {r}, which is not a parameter"))?;
            match (v.kind, x) {
                (Kind::Real, ParamValue::Real(x)) => v.check_value(x)?,
                (Kind::Integer | Kind::Enumeration, ParamValue::Integer(x)) => {
                    v.check_value(x as f64)?
                }
                _ => {
                    return Err(format!(
                        "state sets {} with a value of the wrong type",
                        v.name
                    ))
                }
            }
            if explicit.insert(r, x).is_some() {
                return Err(format!("state sets {} twice", v.name));
            }
        }
        if effective_config(&explicit) != s.config {
            return Err("state's configuration does not follow from its parameters".into());
        }
        let stepping = matches!(
            s.phase,
            Phase::StepComplete | Phase::StepFailed | Phase::Terminated
        );
        if stepping && s.muscle.is_none() {
            return Err(format!(
                "state in phase {:?} without a muscle state",
                s.phase
            ));
        }
        let mut u = s.inputs.clone();
        if u.drives.len() != variables::start_inputs().drives.len() {
            return Err("state has a different number of compartment drives".into());
        }
        let mut cfg = s.config.clone();
        let mut y = s.outputs.clone();
        for v in VARIABLES.iter().filter(|v| v.causality == Causality::Input) {
            if let Some(x) = variables::real_slot(v.vr, &mut cfg, &mut u, &mut y) {
                v.check_value(*x)?;
            }
        }
        Ok(())
    }

    /// Puts the instance where the snapshot was; on error the instance is unchanged.
    pub fn restore(&mut self, s: &Snapshot) -> Result<(), String> {
        Self::check_snapshot(s)?;
        if let Some(bytes) = &s.muscle {
            let reuse = matches!(&self.muscle, Some(m) if *m.config() == s.config);
            match self.muscle.as_mut() {
                Some(m) if reuse => m.load_state(bytes).map_err(|e| e.to_string())?,
                _ => {
                    let mut m = Muscle::new(&s.config).map_err(|e| e.to_string())?;
                    m.load_state(bytes).map_err(|e| e.to_string())?;
                    self.muscle = Some(m);
                }
            }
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
        self.config = s.config.clone();
        self.explicit = s.explicit.iter().copied().collect();
        self.inputs = s.inputs.clone();
        self.outputs = s.outputs.clone();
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

    #[test]
    fn not_converged_is_a_discard_at_the_last_good_time() {
        let mut inst = ready();
        let before = inst.snapshot();
        let s = inst.finish_step(0.01, 0.01, Err(ModelError::NotConverged("test".into())));
        assert_eq!(s, Status::Discard);
        assert_eq!(inst.phase, Phase::StepFailed);
        assert!(inst.terminated);
        assert_eq!(inst.time, 0.01);
        // A state taken after the discard continues as a completed step.
        let after = inst.snapshot();
        assert_eq!(after.muscle, before.muscle);
        inst.restore(&after).unwrap();
        assert_eq!(inst.phase, Phase::StepComplete);
        assert!(!inst.terminated);
        assert_eq!(inst.do_step(0.01, 0.01), Status::Ok);
    }

    #[test]
    fn other_model_errors_are_errors_recoverable_from_a_state() {
        let mut inst = ready();
        let good = inst.snapshot();
        let s = inst.finish_step(0.01, 0.01, Err(ModelError::InvalidInput("x".into())));
        assert_eq!(s, Status::Error);
        assert_eq!(inst.phase, Phase::Error);
        inst.restore(&good).unwrap();
        assert_eq!(inst.phase, Phase::StepComplete);
        assert_eq!(inst.do_step(0.01, 0.01), Status::Ok);
    }

    #[test]
    fn poisoned_instance_rebuilds_its_muscle_from_a_state() {
        let mut inst = ready();
        let good = inst.snapshot();
        inst.poison("test", "boom");
        assert!(inst.muscle.is_none());
        inst.restore(&good).unwrap();
        assert_eq!(inst.do_step(0.01, 0.01), Status::Ok);
    }
}
