//! The paper's three experiments (Lemos et al. 2005; SPEC §3) run natively through the
//! same [`Muscle`] API the FMU wraps, with the protocol the FMU-driven script
//! (`examples/paper_fmu.py`) uses too:
//!
//! * passive: a fresh passive initialisation at each of θ = −10, 0, 10, 20, 30°;
//! * isometric at +30°: initialise, then communication steps of 10 ms to 0.6 s with the
//!   activation held over each step at `a·min(1, t_k/0.1 s)` (a ramp over 100 ms);
//! * compartments at +30°, a = 1: both halves, deep only, superficial only.

use serde::{Deserialize, Serialize};

use crate::model::{Inputs, ModelConfig, ModelError, Muscle, Outputs};

/// Ankle angles of the passive experiment and their table lengths (mm): the points of
/// the one ankle table, `crate::ta::ankle`, from −10° on.
pub const PASSIVE_ANGLES: [(f64, f64); 5] = {
    use crate::ta::ankle::{L_MT_MM, THETA_DEG};
    [
        (THETA_DEG[1], L_MT_MM[1]),
        (THETA_DEG[2], L_MT_MM[2]),
        (THETA_DEG[3], L_MT_MM[3]),
        (THETA_DEG[4], L_MT_MM[4]),
        (THETA_DEG[5], L_MT_MM[5]),
    ]
};
pub const ACTIVATIONS: [f64; 5] = [0.2, 0.4, 0.6, 0.8, 1.0];
pub const STEP: f64 = 0.01;
pub const RAMP: f64 = 0.1;
pub const T_END: f64 = 0.6;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub tendon_force_n: f64,
    pub fascicle_superficial_length_m: f64,
    pub fascicle_deep_length_m: f64,
    pub fascicle_superficial_pennation_rad: f64,
    pub fascicle_deep_pennation_rad: f64,
    pub volume_error: f64,
    /// Free-tendon elongation against the reference state (m).
    #[serde(default)]
    pub tendon_elongation_m: f64,
    /// Mean engineering strain of the central aponeurosis along its length.
    #[serde(default)]
    pub aponeurosis_central_strain: f64,
}

impl From<&Outputs> for Sample {
    fn from(o: &Outputs) -> Self {
        Sample {
            tendon_force_n: o.tendon_force,
            fascicle_superficial_length_m: o.fascicle_superficial_length,
            fascicle_deep_length_m: o.fascicle_deep_length,
            fascicle_superficial_pennation_rad: o.fascicle_superficial_pennation,
            fascicle_deep_pennation_rad: o.fascicle_deep_pennation,
            volume_error: o.volume_error,
            tendon_elongation_m: o.tendon_elongation,
            aponeurosis_central_strain: o.aponeurosis_central_strain,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PassivePoint {
    pub theta_deg: f64,
    pub mtu_length_m: f64,
    #[serde(flatten)]
    pub out: Sample,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IsometricPoint {
    pub activation: f64,
    #[serde(flatten)]
    pub out: Sample,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Compartments {
    pub both: Sample,
    pub deep_only: Sample,
    pub superficial_only: Sample,
    pub passive_force_n: f64,
    pub f_nl_total_n: f64,
    pub f_nl_active_n: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ConfigSummary {
    pub mesh_level: u32,
    pub solver: String,
    pub integrator: String,
}

/// Work counters of a protocol run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Work {
    /// Communication steps.
    pub steps: u64,
    /// Nonlinear iterations and factorisations, of the steps and the initial equilibria.
    pub iterations: u64,
    pub factorizations: u64,
    /// Initial equilibria solved, and those restored from an earlier solve.
    #[serde(default)]
    pub initializations: u64,
    #[serde(default)]
    pub initializations_reused: u64,
}

impl Work {
    /// Counts the work of the initial equilibrium `m` has just reached.
    pub fn add_initialization(&mut self, m: &Muscle) {
        if m.initialized_from_cache() {
            self.initializations_reused += 1;
        } else {
            let r = m.last_report();
            self.initializations += 1;
            self.iterations += r.iterations as u64;
            self.factorizations += r.factorizations as u64;
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PaperResults {
    pub source: String,
    pub config: ConfigSummary,
    pub passive: Vec<PassivePoint>,
    pub isometric: Vec<IsometricPoint>,
    pub compartments: Compartments,
    /// The a = 1 isometric run at +20° (the ankle angle of Ito et al. 1998).
    #[serde(default)]
    pub mvc_20: Sample,
    pub wall_time_s: f64,
    pub work: Work,
}

impl PaperResults {
    /// Every sample of the three experiments: passive, isometric, then the two single
    /// compartments.
    pub fn samples(&self) -> impl Iterator<Item = &Sample> {
        self.passive
            .iter()
            .map(|p| &p.out)
            .chain(self.isometric.iter().map(|p| &p.out))
            .chain([
                &self.compartments.deep_only,
                &self.compartments.superficial_only,
            ])
    }
}

/// Isometric contraction at `l_mm` with the protocol's ramp to `a`; returns the outputs at T_END.
pub fn isometric(
    m: &mut Muscle,
    l_mm: f64,
    a: f64,
    drives: &[f64],
    work: &mut Work,
) -> Result<Outputs, ModelError> {
    isometric_with(m, l_mm, a, drives, work, &mut |_, _| Ok(()))
}

/// [`isometric`] calling `on_step(muscle, t)` after every communication step.
pub fn isometric_with(
    m: &mut Muscle,
    l_mm: f64,
    a: f64,
    drives: &[f64],
    work: &mut Work,
    on_step: &mut dyn FnMut(&mut Muscle, f64) -> Result<(), ModelError>,
) -> Result<Outputs, ModelError> {
    m.initialize(&Inputs::held(l_mm, 0.0, drives))?;
    work.add_initialization(m);
    let n = (T_END / STEP).round() as usize;
    for k in 0..n {
        let t = k as f64 * STEP;
        m.step(
            t,
            STEP,
            &Inputs::held(l_mm, a * (t / RAMP).min(1.0), drives),
        )?;
        let r = m.last_report();
        work.steps += 1;
        work.iterations += r.iterations as u64;
        work.factorizations += r.factorizations as u64;
        on_step(m, t + STEP)?;
    }
    Ok(m.outputs())
}

/// Runs all three experiments; `progress(done, total, label)` is called before each run.
pub fn run_paper(
    cfg: &ModelConfig,
    progress: &mut dyn FnMut(usize, usize, &str),
) -> Result<PaperResults, ModelError> {
    let t0 = std::time::Instant::now();
    let mut m = Muscle::new(cfg)?;
    let two = vec![1.0; m.compartment_names().len()];
    if two.len() != 2 {
        return Err(ModelError::InvalidParameter(
            "the paper protocol needs the two-halves compartments".into(),
        ));
    }
    let total = PASSIVE_ANGLES.len() + ACTIVATIONS.len() + 3;
    let mut done = 0;
    let mut res = PaperResults {
        source: "native".into(),
        config: ConfigSummary {
            mesh_level: cfg.mesh_level,
            solver: cfg.solver.kind.to_string(),
            integrator: cfg.time.integrator.to_string(),
        },
        ..PaperResults::default()
    };
    for (theta, l) in PASSIVE_ANGLES {
        progress(done, total, &format!("passive {theta:+.0}°"));
        m.initialize(&Inputs::held(l, 0.0, &two))?;
        res.work.add_initialization(&m);
        res.passive.push(PassivePoint {
            theta_deg: theta,
            mtu_length_m: l * 1e-3,
            out: Sample::from(&m.outputs()),
        });
        done += 1;
    }
    let l30 = PASSIVE_ANGLES[4].1;
    for a in ACTIVATIONS {
        progress(done, total, &format!("isometric a = {a:.1}"));
        let o = isometric(&mut m, l30, a, &two, &mut res.work)?;
        res.isometric.push(IsometricPoint {
            activation: a,
            out: Sample::from(&o),
        });
        done += 1;
    }
    let both = res
        .isometric
        .last()
        .map(|p| p.out.clone())
        .unwrap_or_default();
    // Compartment order is [superficial, deep]; F_A = deep only, F_B = superficial only.
    progress(done, total, "deep half only");
    let deep = Sample::from(&isometric(&mut m, l30, 1.0, &[0.0, 1.0], &mut res.work)?);
    done += 1;
    progress(done, total, "superficial half only");
    let sup = Sample::from(&isometric(&mut m, l30, 1.0, &[1.0, 0.0], &mut res.work)?);
    done += 1;
    progress(done, total, "isometric +20°, a = 1");
    res.mvc_20 = Sample::from(&isometric(
        &mut m,
        PASSIVE_ANGLES[3].1,
        1.0,
        &two,
        &mut res.work,
    )?);
    progress(done, total, "done");
    let p = res.passive[4].out.tendon_force_n;
    res.compartments = Compartments {
        f_nl_total_n: both.tendon_force_n - deep.tendon_force_n - sup.tendon_force_n,
        f_nl_active_n: (both.tendon_force_n - p)
            - (deep.tendon_force_n - p)
            - (sup.tendon_force_n - p),
        passive_force_n: p,
        both,
        deep_only: deep,
        superficial_only: sup,
    };
    res.wall_time_s = t0.elapsed().as_secs_f64();
    Ok(res)
}
