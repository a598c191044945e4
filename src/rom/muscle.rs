//! The reduced-order model behind the interface of [`Muscle`]: what the FMU steps when
//! `model.order = reduced`. The inputs, the stepping (including ramped inputs), the
//! outputs and the state functions are those of the full model; the outputs are
//! evaluated on the reduced state lifted to the full mesh.
//!
//! A trained model is found among the `.rom` files of a folder (the FMU's
//! `resources/rom/`) by the hash of the configuration ([`model_hash`]); none matching is
//! an error that says what the folder holds and how to train a matching one.

use std::path::Path;

use super::file::{model_hash, TrainedRom};
use super::reduced::Rom;
use crate::model::{geometry_outputs, InputRates, Inputs, ModelConfig, ModelError, Muscle};
use crate::model::{OutputSet, Outputs};

/// A reduced model stepping one muscle instance (`Send`, as [`Muscle`]).
pub struct ReducedMuscle {
    cfg: ModelConfig,
    rom: Rom,
    /// Where the trained model came from (for messages).
    source: String,
    /// The outputs of the current converged state (each computed once per state).
    cache: Option<Outputs>,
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
        })
    }

    /// The reduced model of `cfg` from the first `.rom` file of `dir` (in name order)
    /// trained for it.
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

    /// Nothing to undo: [`ReducedMuscle::initialize`] starts from the reference state.
    pub fn reset(&mut self) {
        self.cache = None;
    }

    /// The passive static equilibrium at `u.mtu_length`, as [`Muscle::initialize`].
    pub fn initialize(&mut self, u: &Inputs) -> Result<(), ModelError> {
        self.cache = None;
        self.rom.initialize(u)
    }

    /// [`Muscle::step_ramped`] on the reduced model; on `Err` the state is that at `t`.
    pub fn step_ramped(
        &mut self,
        t: f64,
        h: f64,
        u: &Inputs,
        rates: &InputRates,
    ) -> Result<(), ModelError> {
        self.rom.step_ramped(t, h, u, rates)?;
        self.cache = None;
        Ok(())
    }

    /// [`Muscle::outputs_selected`] of the reduced state: the force is
    /// [`Rom::tendon_force`], the volume error that of the evaluated elements, the
    /// counters the reduced iterations and tangents, the geometry that of the lifted
    /// state, the stiffness [`Rom::tendon_stiffness_n_per_mm`].
    pub fn outputs_selected(&mut self, sel: OutputSet) -> Outputs {
        let rom = &mut self.rom;
        let cache = self.cache.get_or_insert_with(|| {
            let [it, fac] = rom.step_counts();
            Outputs::basic(rom.tendon_force(), rom.max_volume_error(), it, fac)
        });
        if sel.geometry && cache.fascicle_superficial_length.is_nan() {
            let x = rom.positions();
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

    /// The state as bytes (content `RomState`, see [`Rom::save_state`]).
    pub fn save_state(&self) -> Vec<u8> {
        self.rom.save_state()
    }

    /// Restores a state of [`ReducedMuscle::save_state`]; bad bytes leave the state as
    /// it was.
    pub fn load_state(&mut self, b: &[u8]) -> Result<(), ModelError> {
        self.rom.load_state(b)?;
        self.cache = None;
        Ok(())
    }
}

/// The first `.rom` file of `dir` (in name order) trained for `cfg`, and its name. The
/// error lists the files and the hashes they were trained for, and the command that
/// trains a matching one.
pub fn find_trained(cfg: &ModelConfig, dir: &Path) -> Result<(TrainedRom, String), ModelError> {
    let want = model_hash(cfg);
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| {
            ModelError::InvalidParameter(format!(
                "model.order = reduced: no trained reduced models at {} ({e})",
                dir.display()
            ))
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rom"))
        .collect();
    names.sort();
    let mut seen = Vec::new();
    for p in &names {
        let name = p
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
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
