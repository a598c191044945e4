//! A trained reduced model as one file: its bases, its ECSW sampling, the hash of the
//! model configuration it was trained for and the report of its training, in the crate's
//! binary format (`crate::codec`, content `Rom`). [`train`] is the offline pipeline
//! (`myofem train-rom`): full-model snapshots on random trajectories and passive
//! equilibria, a mass-weighted POD of the displacements with the linear lifting of the
//! tendon end, a volume-weighted POD of the element pressures, supremizers, and ECSW
//! weights by NNLS on every `ecsw_every`-th snapshot.
//!
//! A file is tied to the model it was trained on: [`TrainedRom::rom`] refuses a
//! configuration whose [`model_hash`] differs, with the reason and the command that
//! trains a matching one.

use std::time::Instant;

use crate::codec::{self, fnv1a64, CodecError, Content, Writer};
use crate::model::{Inputs, ModelConfig, ModelError, Muscle};
use crate::rom::reduced::{Basis, Rom, Sampling};
use crate::rom::train::{
    build_basis, linear_lifting, mixed_basis, passive_snapshots, pressure_basis,
    random_trajectory_in, run_full, train_ecsw, Snapshot,
};

/// Layout version of the reduced-model file (content `Rom`).
const ROM_FILE_VERSION: u32 = 2;

/// The part of a configuration a trained reduced model depends on: the mesh (level,
/// divisions, heads), the geometry and the materials. The solver and the time stepping
/// are not part of it: the bases span displacements and pressures, and the reduced model
/// takes its own tolerances and steps from the configuration it runs with.
///
/// A material parameter added after models were trained enters it only when it is on
/// (`materials.fibre_damping` ≠ 0), so that a file trained before it keeps the hash of
/// the same model.
pub fn model_hash(cfg: &ModelConfig) -> u64 {
    let mut materials = serde_json::to_value(&cfg.materials).expect("materials serialise");
    if cfg.materials.fibre_damping == 0.0 {
        if let Some(m) = materials.as_object_mut() {
            m.remove("fibre_damping");
        }
    }
    let key = serde_json::json!({
        "mesh_level": cfg.mesh_level,
        "divisions": cfg.divisions,
        "three_heads": cfg.three_heads,
        "geometry": cfg.geometry,
        "materials": materials,
    });
    fnv1a64(key.to_string().as_bytes())
}

/// What [`train`] runs. The defaults are those of the level-1 study in docs/rom/.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Random training trajectories (seeds `seed`, `seed + 1`, …).
    pub trajectories: usize,
    /// Length of each (s).
    pub duration: f64,
    /// Communication step of the training runs (s).
    pub h: f64,
    /// MTU length range of the trajectories (m).
    pub length_range: (f64, f64),
    /// Frequency band of the trajectories' MTU length sinusoids (Hz): with the length
    /// range it sets their MTU velocities, and so the speed of the training envelope.
    pub frequencies: (f64, f64),
    /// Compartment drives varied by the trajectories.
    pub drives: usize,
    pub seed: u64,
    /// MTU lengths of the passive static snapshots (m).
    pub passive_lengths: Vec<f64>,
    /// Displacement POD modes (before the supremizers).
    pub modes: usize,
    /// Pressure modes (the mixed form); each adds one supremizer.
    pub pressure_modes: usize,
    /// ECSW tolerance on the relative force residual of the NNLS.
    pub ecsw_tol: f64,
    /// ECSW is trained on every n-th snapshot.
    pub ecsw_every: usize,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            trajectories: 4,
            duration: 1.5,
            h: 0.01,
            length_range: (0.296, 0.330),
            frequencies: super::train::DEFAULT_FREQUENCIES,
            drives: 2,
            seed: 1000,
            passive_lengths: vec![0.2926, 0.300, 0.310, 0.320, 0.330, 0.335],
            modes: 30,
            pressure_modes: 10,
            ecsw_tol: 1e-2,
            ecsw_every: 4,
        }
    }
}

/// The inputs a reduced model was trained on: outside them it extrapolates, and the FMU
/// hands the muscle to the full model (`crate::rom::ReducedMuscle`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Envelope {
    /// MTU lengths (m) of the training trajectories and passive equilibria.
    pub length: (f64, f64),
    /// Largest |MTU velocity| (m/s) of the training trajectories.
    pub speed: f64,
}

impl Envelope {
    /// The model's whole declared input range (a basis that spans every state, such as
    /// the complete one of the tests).
    pub fn declared() -> Envelope {
        Envelope {
            length: crate::model::MTU_LENGTH_RANGE,
            speed: crate::model::MTU_SPEED_MAX,
        }
    }

    /// Why `u` is outside the envelope (None: inside).
    pub fn outside(&self, u: &Inputs) -> Option<String> {
        let (lo, hi) = self.length;
        if !(lo..=hi).contains(&u.mtu_length) {
            Some(format!(
                "mtu.length = {} m is outside the trained {lo}..{hi} m",
                u.mtu_length
            ))
        } else if u.mtu_velocity.abs() > self.speed {
            Some(format!(
                "|mtu.velocity| = {} m/s is above the trained {} m/s",
                u.mtu_velocity.abs(),
                self.speed
            ))
        } else {
            None
        }
    }

    /// The envelope of the given inputs.
    fn of(inputs: &[Inputs], lengths: &[f64]) -> Envelope {
        let ls = inputs
            .iter()
            .map(|u| u.mtu_length)
            .chain(lengths.iter().copied());
        let (lo, hi) = ls.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), l| {
            (a.min(l), b.max(l))
        });
        let speed = inputs
            .iter()
            .fold(0.0f64, |m, u| m.max(u.mtu_velocity.abs()));
        Envelope {
            length: (lo, hi),
            speed,
        }
    }
}

/// The `.rom` files of `dir`, in name order (the order in which a trained model is
/// chosen and packed).
pub fn rom_files(dir: &std::path::Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    let mut paths: Vec<_> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rom"))
        .collect();
    paths.sort();
    Ok(paths)
}

/// A trained reduced model.
#[derive(Clone, Debug)]
pub struct TrainedRom {
    /// [`model_hash`] of the configuration it was trained on.
    pub hash: u64,
    /// That configuration (JSON), for the messages of a refused file.
    pub config: String,
    pub basis: Basis,
    pub sampling: Sampling,
    /// What was trained, how, and what it cost (text).
    pub report: String,
    /// The inputs it was trained on.
    pub envelope: Envelope,
}

/// Why a reduced-model file cannot be used.
#[derive(Debug)]
pub enum RomFileError {
    Io(std::io::Error),
    Codec(CodecError),
    /// Trained for another model configuration.
    Stale {
        file: u64,
        model: u64,
    },
}

impl std::fmt::Display for RomFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RomFileError::Io(e) => write!(f, "reduced-model file: {e}"),
            RomFileError::Codec(e) => write!(f, "reduced-model file: {e}"),
            RomFileError::Stale { file, model } => write!(
                f,
                "reduced-model file trained for model hash {file:016x}, this configuration \
                 has {model:016x} (mesh, geometry or materials differ): train a matching one \
                 with `myofem train-rom`"
            ),
        }
    }
}

impl std::error::Error for RomFileError {}

impl From<RomFileError> for ModelError {
    fn from(e: RomFileError) -> ModelError {
        ModelError::InvalidParameter(e.to_string())
    }
}

impl TrainedRom {
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.u64(self.hash);
        w.bytes(self.config.as_bytes());
        w.bytes(self.report.as_bytes());
        let b = &self.basis;
        w.f64(b.mbar);
        w.vec(&b.lift);
        w.vec(&b.energy);
        w.u64(b.modes.len() as u64);
        for m in &b.modes {
            w.vec(m);
        }
        w.u64(b.pressure.len() as u64);
        for m in &b.pressure {
            w.vec(m);
        }
        let elements: Vec<f64> = self.sampling.elements.iter().map(|&e| e as f64).collect();
        w.vec(&elements);
        w.vec(&self.sampling.weights);
        let e = &self.envelope;
        w.vec(&[e.length.0, e.length.1, e.speed]);
        w.seal(Content::Rom, ROM_FILE_VERSION)
    }

    /// Reads a file written by [`TrainedRom::to_bytes`]; a corrupted or truncated one is
    /// refused as a whole.
    pub fn from_bytes(bytes: &[u8]) -> Result<TrainedRom, RomFileError> {
        let read = || -> Result<TrainedRom, CodecError> {
            let mut r = codec::open(bytes, Content::Rom, ROM_FILE_VERSION)?;
            let hash = r.u64()?;
            let config = String::from_utf8_lossy(r.bytes()?).into_owned();
            let report = String::from_utf8_lossy(r.bytes()?).into_owned();
            let mbar = r.f64()?;
            let lift = r.vec()?;
            let energy = r.vec()?;
            let modes = (0..r.u64()?).map(|_| r.vec()).collect::<Result<_, _>>()?;
            let pressure = (0..r.u64()?).map(|_| r.vec()).collect::<Result<_, _>>()?;
            let elements = r.vec()?.into_iter().map(|e| e as usize).collect();
            let weights = r.vec()?;
            let env = r.vec()?;
            r.finish()?;
            let [lo, hi, speed] = env[..] else {
                return Err(CodecError::Serde {
                    what: "reduced-model envelope",
                    message: format!("{} values, not 3", env.len()),
                });
            };
            Ok(TrainedRom {
                hash,
                config,
                report,
                basis: Basis {
                    lift,
                    modes,
                    mbar,
                    energy,
                    pressure,
                },
                sampling: Sampling { elements, weights },
                envelope: Envelope {
                    length: (lo, hi),
                    speed,
                },
            })
        };
        read().map_err(RomFileError::Codec)
    }

    pub fn write(&self, path: &std::path::Path) -> Result<(), RomFileError> {
        std::fs::write(path, self.to_bytes()).map_err(RomFileError::Io)
    }

    /// The model hash a file states, read from its first bytes without checking the
    /// rest (for picking the file to read among several: [`TrainedRom::read`] then checks
    /// the whole of it). None if the file cannot be read or does not start as a
    /// trained-model file.
    pub fn peek_hash(path: &std::path::Path) -> Option<u64> {
        use std::io::Read;
        let mut head = [0u8; codec::HEAD + 8];
        std::fs::File::open(path).ok()?.read_exact(&mut head).ok()?;
        codec::peek_u64_after_head(&head, Content::Rom, ROM_FILE_VERSION)
    }

    pub fn read(path: &std::path::Path) -> Result<TrainedRom, RomFileError> {
        let b = std::fs::read(path).map_err(RomFileError::Io)?;
        TrainedRom::from_bytes(&b)
    }

    /// The reduced model of `cfg` on these bases and this sampling; refused when `cfg`
    /// is not the model they were trained for.
    pub fn rom(&self, cfg: &ModelConfig) -> Result<Rom, ModelError> {
        let model = model_hash(cfg);
        if model != self.hash {
            return Err(RomFileError::Stale {
                file: self.hash,
                model,
            }
            .into());
        }
        Rom::new(cfg, self.basis.clone(), Some(&self.sampling))
    }
}

/// Trains a reduced model of `cfg` (on fixed internal steps: `time.tolerance` is set to
/// 0 for the training runs, as the reduced model takes fixed steps). `progress` receives
/// one line per stage.
pub fn train(
    cfg: &ModelConfig,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<TrainedRom, ModelError> {
    if opts.trajectories == 0 && opts.passive_lengths.is_empty() {
        return Err(ModelError::InvalidParameter(
            "train-rom: no training trajectory and no passive length".into(),
        ));
    }
    let mut cfg = cfg.clone();
    cfg.time.tolerance = 0.0;
    let mut report = String::new();
    let mut say = |s: String, report: &mut String| {
        progress(&s);
        report.push_str(&s);
        report.push('\n');
    };
    let t0 = Instant::now();
    let mut snaps: Vec<Snapshot> = passive_snapshots(&cfg, &opts.passive_lengths)?;
    let mut steps = 0;
    let mut seen: Vec<Inputs> = Vec::new();
    for s in 0..opts.trajectories {
        let t = Instant::now();
        let tr = random_trajectory_in(
            &format!("train {s}"),
            opts.seed + s as u64,
            opts.duration,
            opts.h,
            opts.length_range,
            opts.drives,
            opts.frequencies,
        );
        let r = run_full(&cfg, &tr, Some(&mut snaps))?;
        steps += r.force.len();
        seen.extend_from_slice(&tr.inputs[..r.force.len().min(tr.inputs.len())]);
        let stop = r
            .failure
            .as_ref()
            .map_or(String::new(), |f| format!(" (stopped: {f})"));
        say(
            format!(
                "training trajectory {}/{} (seed {}): {} steps of the full model in {:.1} s{stop}",
                s + 1,
                opts.trajectories,
                opts.seed + s as u64,
                r.force.len(),
                t.elapsed().as_secs_f64()
            ),
            &mut report,
        );
    }
    let full_s = t0.elapsed().as_secs_f64();
    let t = Instant::now();
    let disp = build_basis(&cfg, linear_lifting(&cfg)?, &snaps, opts.modes)?;
    let proto = Muscle::new(&cfg)?;
    let sys = &proto.simulation().sys;
    let (pmodes, _) = pressure_basis(sys, &snaps, opts.pressure_modes);
    let basis = mixed_basis(sys, &disp, &pmodes, true);
    let pod_s = t.elapsed().as_secs_f64();
    let e = &disp.energy;
    let tot: f64 = e.iter().sum::<f64>().max(1e-300);
    say(
        format!(
            "bases: {} snapshots ({steps} full-model steps, {full_s:.1} s); {} displacement modes \
             (POD energy left out {:.1e}) + {} supremizers, {} pressure modes, in {pod_s:.1} s",
            snaps.len(),
            disp.k(),
            1.0 - e.iter().take(disp.k()).sum::<f64>() / tot,
            basis.k() - disp.k(),
            basis.kp()
        ),
        &mut report,
    );
    let proj = Rom::new(&cfg, basis.clone(), None)?;
    let every: Vec<Snapshot> = snaps
        .iter()
        .step_by(opts.ecsw_every.max(1))
        .cloned()
        .collect();
    let rep = train_ecsw(&proj, &every, opts.ecsw_tol);
    say(
        format!(
            "ECSW: {} of {} elements ({} fixed on the tendon end), NNLS residual {:.2e} (tol {:e}) \
             on {} snapshots, in {:.1} s",
            rep.sampling.elements.len(),
            sys.mesh.hexes.len(),
            rep.fixed,
            rep.relative_residual,
            opts.ecsw_tol,
            every.len(),
            rep.wall_s
        ),
        &mut report,
    );
    let envelope = Envelope::of(&seen, &opts.passive_lengths);
    say(
        format!(
            "envelope: mtu.length {:.4}..{:.4} m, |mtu.velocity| up to {:.3} m/s (outside it \
             the FMU hands over to the full model)",
            envelope.length.0, envelope.length.1, envelope.speed
        ),
        &mut report,
    );
    say(
        format!(
            "training cost: {:.1} s in all (full model {full_s:.1} s)",
            t0.elapsed().as_secs_f64()
        ),
        &mut report,
    );
    Ok(TrainedRom {
        hash: model_hash(&cfg),
        config: serde_json::to_string(&cfg).unwrap_or_default(),
        basis,
        sampling: rep.sampling,
        report,
        envelope,
    })
}
