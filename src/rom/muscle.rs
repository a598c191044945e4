//! The reduced-order model behind the interface of [`Muscle`]: what the FMU steps when
//! `model.order = reduced`. The inputs, the stepping (including ramped inputs), the
//! outputs and the state functions are those of the full model; the outputs are
//! evaluated on the reduced state lifted to the full mesh.
//!
//! **Fallback.** The full model takes over from the reduced state lifted to the full mesh
//! (`Muscle::take_over`) when an input leaves the training envelope ([`Envelope`]), when a
//! reduced step does not converge, or when the guard finds the full model's residual at
//! the reduced state above `solver.reduced_residual_limit` (checked at the start of a
//! step every [`RESIDUAL_CHECK_INTERVAL`] of simulated time). It then steps the muscle
//! until the next initialisation. [`ReducedMuscle::take_notice`] says when and why (the
//! FMU logs it as a Warning).
//!
//! A trained model is found among the `.rom` files of a folder (the FMU's
//! `resources/rom/`) by the hash of the configuration ([`model_hash`]); none matching is
//! an error that says what the folder holds and how to train a matching one.

use std::path::Path;

use super::file::{model_hash, Envelope, TrainedRom};
use super::reduced::Rom;
use crate::model::{geometry_outputs, InputRates, Inputs, ModelConfig, ModelError, Muscle};
use crate::model::{OutputSet, Outputs};

/// Simulated time between two checks of the guard (s): a step is checked when it
/// starts at, or runs past, a multiple of this interval (counted from t = 0), so the
/// checks depend on the step alone and a restored state replays them the same way. 0.1 s,
/// the windows of the calibration (`examples/rom_indicator.rs`: ten 10 ms steps). One
/// check costs one full assembly without a tangent.
pub const RESIDUAL_CHECK_INTERVAL: f64 = 0.1;

/// Whether the step from `t` over `h` is one the guard checks ([`RESIDUAL_CHECK_INTERVAL`]).
pub fn residual_check_due(t: f64, h: f64) -> bool {
    let eps = 1e-9 * (1.0 + t.abs());
    let k = ((t - eps) / RESIDUAL_CHECK_INTERVAL).ceil();
    k * RESIDUAL_CHECK_INTERVAL < t + h - eps
}

/// A reduced model stepping one muscle instance (`Send`, as [`Muscle`]).
pub struct ReducedMuscle {
    cfg: ModelConfig,
    rom: Rom,
    /// Where the trained model came from (for messages).
    source: String,
    /// The outputs of the current converged state (each computed once per state).
    cache: Option<Outputs>,
    envelope: Envelope,
    /// The full model, built at the first fallback and kept for the next ones.
    full: Option<Box<Muscle>>,
    /// The full model steps the muscle (since a fallback, until the next initialisation).
    on_full: bool,
    /// What the last call did that the host should hear about (a fallback).
    notice: Option<String>,
}

impl ReducedMuscle {
    /// The reduced model of `cfg` on `trained`; refused when `cfg` is not the model it
    /// was trained for. `source` names the file in messages.
    pub fn new(cfg: &ModelConfig, trained: &TrainedRom, source: &str) -> Result<Self, ModelError> {
        let rom = trained
            .rom(cfg)
            .map_err(|e| ModelError::InvalidParameter(format!("reduced model {source}: {e}")))?;
        Ok(ReducedMuscle {
            cfg: cfg.clone(),
            rom,
            source: source.to_string(),
            cache: None,
            envelope: trained.envelope,
            full: None,
            on_full: false,
            notice: None,
        })
    }

    /// The reduced model of `cfg` from the `.rom` file of `dir` trained for it
    /// ([`find_trained`]).
    pub fn from_dir(cfg: &ModelConfig, dir: &Path) -> Result<Self, ModelError> {
        let (trained, name) = find_trained(cfg, dir)?;
        ReducedMuscle::new(cfg, &trained, &name)
    }

    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    /// The file the trained model came from.
    pub fn source(&self) -> &str {
        &self.source
    }

    pub fn rom(&self) -> &Rom {
        &self.rom
    }

    /// The full muscle the reduced model is built on.
    pub fn muscle(&self) -> &Muscle {
        self.rom.muscle()
    }

    pub fn compartment_names(&self) -> Vec<String> {
        self.rom.muscle().compartment_names()
    }

    /// Whether the full model steps the muscle (after a fallback).
    pub fn on_full_model(&self) -> bool {
        self.on_full
    }

    /// The full model, once a fallback has built it.
    pub fn full_model_built(&self) -> Option<&Muscle> {
        self.full.as_deref()
    }

    /// The training envelope.
    pub fn envelope(&self) -> Envelope {
        self.envelope
    }

    /// What the last step or initialisation did that the host should hear about (a
    /// fallback to the full model, and why); taken once.
    pub fn take_notice(&mut self) -> Option<String> {
        self.notice.take()
    }

    /// Back to the reduced model; [`ReducedMuscle::initialize`] starts from the
    /// reference state.
    pub fn reset(&mut self) {
        self.cache = None;
        self.on_full = false;
        self.notice = None;
    }

    /// The passive static equilibrium at `u.mtu_length`, as [`Muscle::initialize`], on
    /// the reduced model (the full model's if `u` is outside the training envelope).
    pub fn initialize(&mut self, u: &Inputs) -> Result<(), ModelError> {
        self.reset();
        if let Some(why) = self.envelope.outside(u) {
            self.full_model()?.initialize(u)?;
            self.on_full = true;
            self.notice = Some(format!(
                "the full model initialises and steps the muscle: {why} (the envelope of \
                 {})",
                self.source
            ));
            return Ok(());
        }
        self.rom.initialize(u)
    }

    /// The full model (built on first use).
    fn full_model(&mut self) -> Result<&mut Muscle, ModelError> {
        if self.full.is_none() {
            self.full = Some(Box::new(Muscle::new(&self.cfg)?));
        }
        Ok(self.full.as_mut().expect("built above"))
    }

    /// Hands the muscle to the full model at the reduced model's state at `t`.
    fn fall_back(&mut self, t: f64, u: &Inputs, why: &str) -> Result<(), ModelError> {
        let (st, bc_mm, pressures) = self.rom.lifted_state();
        self.full_model()?
            .take_over(&st, t, bc_mm, u, pressures.as_deref())?;
        self.on_full = true;
        self.cache = None;
        self.notice = Some(format!(
            "the full model takes over from the reduced one at t = {t} s: {why}"
        ));
        Ok(())
    }

    /// The guard's verdict on the current reduced state: why the full model should take
    /// over (‖R‖₂ of the full model's residual at the lifted state, under the last
    /// converged step's load, above `solver.reduced_residual_limit`), or None. No verdict
    /// (None) with the limit at 0, or where the residual cannot be evaluated: no step has
    /// converged since the model was built, or the lifted state inverts an element (then
    /// the full model could not take over from it either).
    pub fn residual_check(&mut self) -> Option<String> {
        let limit = self.cfg.solver.reduced_residual_limit;
        if limit <= 0.0 {
            return None;
        }
        let r = self.rom.full_residual_norm()?;
        (r > limit).then(|| {
            format!(
                "the full model's residual at the reduced state is {r:.3e} N, above \
                 solver.reduced_residual_limit = {limit} N"
            )
        })
    }

    /// [`Muscle::step_ramped`] on the reduced model, or on the full model after a
    /// fallback: an input outside the training envelope, a reduced step that does not
    /// converge, or the guard ([`ReducedMuscle::residual_check`], on the steps
    /// [`residual_check_due`] picks) hands the muscle to the full model at `t`, which
    /// then takes the step. When the guard fires but the full model cannot take over,
    /// the reduced model takes the step, and the notice says so. On `Err` the state is
    /// that at `t`.
    pub fn step_ramped(
        &mut self,
        t: f64,
        h: f64,
        u: &Inputs,
        rates: &InputRates,
    ) -> Result<(), ModelError> {
        self.cache = None;
        if !self.on_full {
            let why = self.envelope.outside(u);
            if why.is_none() && residual_check_due(t, h) {
                if let Some(guard) = self.residual_check() {
                    match self.fall_back(t, u, &guard) {
                        Ok(()) => return self.full_model()?.step_ramped(t, h, u, rates),
                        Err(e) => {
                            self.notice = Some(format!(
                                "at t = {t} s {guard}, but the full model could not take \
                                 over ({e}): the reduced model goes on"
                            ))
                        }
                    }
                }
            }
            let why = match why {
                Some(why) => why,
                None => match self.rom.step_ramped(t, h, u, rates) {
                    Ok(()) => return Ok(()),
                    Err(ModelError::NotConverged(e)) => {
                        format!("the reduced step did not converge ({e})")
                    }
                    Err(e) => return Err(e),
                },
            };
            self.fall_back(t, u, &why)?;
        }
        self.full_model()?.step_ramped(t, h, u, rates)
    }

    /// [`Muscle::outputs_selected`] of the reduced state: the force is
    /// [`Rom::tendon_force`], the volume error that of the evaluated elements, the
    /// counters the reduced iterations and tangents, the geometry that of the lifted
    /// state, the stiffness [`Rom::tendon_stiffness_n_per_mm`]. After a fallback, the
    /// full model's.
    pub fn outputs_selected(&mut self, sel: OutputSet) -> Outputs {
        if self.on_full {
            if let Some(m) = self.full.as_mut() {
                return m.outputs_selected(sel);
            }
        }
        let rom = &mut self.rom;
        let cache = self.cache.get_or_insert_with(|| {
            let [it, fac] = rom.step_counts();
            Outputs::basic(rom.tendon_force(), rom.max_volume_error(), it, fac)
        });
        if sel.geometry && cache.fascicle_superficial_length.is_nan() {
            let x = rom.output_positions();
            let m = rom.muscle();
            let (apo, end) = m.series_nodes();
            geometry_outputs(&m.simulation().sys.mesh, apo, end, &x, cache);
        }
        if sel.stiffness && cache.tendon_stiffness.is_nan() {
            // The documented fallback of `Outputs::tendon_stiffness`, as the full model's.
            cache.tendon_stiffness = rom.tendon_stiffness_n_per_mm().map_or(0.0, |k| k * 1e3);
        }
        cache.clone()
    }

    /// The state as bytes: the reduced model's (content `RomState`, see
    /// [`Rom::save_state`]), or after a fallback the full model's (content `Muscle`).
    pub fn save_state(&self) -> Vec<u8> {
        match (&self.full, self.on_full) {
            (Some(m), true) => m.save_state(),
            _ => self.rom.save_state(),
        }
    }

    /// Restores a state of [`ReducedMuscle::save_state`], either model's; bad bytes
    /// leave the state as it was.
    pub fn load_state(&mut self, b: &[u8]) -> Result<(), ModelError> {
        let reduced = match self.rom.load_state(b) {
            Ok(()) => {
                self.on_full = false;
                self.cache = None;
                return Ok(());
            }
            Err(e) => e,
        };
        match self.full_model()?.load_state(b) {
            Ok(()) => {
                self.on_full = true;
                self.cache = None;
                Ok(())
            }
            Err(full) => Err(ModelError::BadState(format!(
                "neither a reduced nor a full model state ({reduced}; {full})"
            ))),
        }
    }
}

/// How far the internal steps `t` was trained on are from those of `cfg`: first whether
/// the integrator differs, then |ln(trained `time.max_step` / `cfg`'s)|.
fn step_distance(t: &TrainedRom, cfg: &ModelConfig) -> (bool, f64) {
    match serde_json::from_str::<ModelConfig>(&t.config) {
        Ok(c) => (
            c.time.integrator != cfg.time.integrator,
            (c.time.max_step / cfg.time.max_step).ln().abs(),
        ),
        Err(_) => (true, f64::INFINITY),
    }
}

/// The `.rom` file of `dir` trained for `cfg`, and its name. Of the files trained for
/// its model (mesh, geometry and materials: the hash) it takes the one trained on the
/// internal steps nearest to `cfg`'s: the same integrator first, then the nearest
/// `time.max_step` in ratio; the first in name order of equals. One mesh may ship
/// several (bases of different sizes, trained on different steps). The error lists the
/// files and the hashes they were trained for, and the command that trains a matching
/// one.
pub fn find_trained(cfg: &ModelConfig, dir: &Path) -> Result<(TrainedRom, String), ModelError> {
    let want = model_hash(cfg);
    let names = super::file::rom_files(dir).map_err(|e| {
        ModelError::InvalidParameter(format!(
            "model.order = reduced: no trained reduced models at {} ({e})",
            dir.display()
        ))
    })?;
    let name_of = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    // The files that state the wanted hash are read (and checked) first; the others
    // only for the error message.
    let mut best: Option<((bool, f64), TrainedRom, String)> = None;
    for p in names
        .iter()
        .filter(|p| TrainedRom::peek_hash(p) == Some(want))
    {
        if let Ok(t) = TrainedRom::read(p) {
            let d = step_distance(&t, cfg);
            if t.hash == want && best.as_ref().is_none_or(|(b, _, _)| d < *b) {
                best = Some((d, t, name_of(p)));
            }
        }
    }
    if let Some((_, t, name)) = best {
        return Ok((t, name));
    }
    let mut seen = Vec::new();
    for p in &names {
        let name = name_of(p);
        match TrainedRom::read(p) {
            Ok(t) if t.hash == want => return Ok((t, name)),
            Ok(t) => seen.push(format!("{name} (model hash {:016x})", t.hash)),
            Err(e) => seen.push(format!("{name} (unreadable: {e})")),
        }
    }
    Err(ModelError::InvalidParameter(format!(
        "model.order = reduced: none of the trained reduced models in {} is for this \
         configuration (model hash {want:016x}; mesh level {}, geometry and materials): {}; \
         train one with `myofem train-rom` and the same model options",
        dir.display(),
        cfg.mesh_level,
        if seen.is_empty() {
            "the folder holds none".to_string()
        } else {
            seen.join(", ")
        }
    )))
}
