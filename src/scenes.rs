//! The fixed scenes the speed and accuracy studies run (the paper protocol, the gait
//! cycle, …), the fidelity settings they are run at, and the input generators behind them.
//! The timing and the tables are the `bench` tool of the binary (`src/cli/bench.rs`).

use serde::{Deserialize, Serialize};

use crate::experiments::{run_paper, Work};
use crate::model::{Inputs, ModelConfig, ModelError, Muscle, OutputSet};
use crate::params::{Fidelity, IntegratorKind, SolverKind};
use crate::ta::ankle::{mtu_length_mm, mtu_length_slope_mm_per_deg};

/// A named fidelity setting.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Setting {
    pub name: String,
    pub config: ModelConfig,
}

impl Setting {
    /// The configuration of a `fidelity` preset, named after it (`fast`, `default`,
    /// `reference`): exactly what the FMU parameter `fidelity` gives.
    pub fn preset(f: Fidelity) -> Setting {
        Setting {
            name: f.name().into(),
            config: ModelConfig::preset(f),
        }
    }
}

/// Builds a setting from the default configuration.
pub fn setting(
    name: &str,
    level: u32,
    solver: SolverKind,
    integrator: IntegratorKind,
    max_step: f64,
    abs_tol: f64,
) -> Setting {
    let mut c = ModelConfig {
        mesh_level: level,
        ..ModelConfig::default()
    };
    c.solver.kind = solver;
    c.time.integrator = integrator;
    c.time.max_step = max_step;
    c.solver.abs_tol = abs_tol;
    Setting {
        name: name.into(),
        config: c,
    }
}

/// The settings `myofem bench` runs against `Setting::preset(Fidelity::Reference)`:
/// the `fast` and `default` presets (exactly what the FMU parameter `fidelity` gives) and
/// single changes of the default (level 1, Newton, Houbolt, 1/300 s, 1e-3 N), among them
/// its step before, 5 ms.
pub fn settings() -> Vec<Setting> {
    use IntegratorKind::*;
    use SolverKind::*;
    let h = Fidelity::Default.preset().max_step;
    vec![
        Setting::preset(Fidelity::Fast),
        setting(
            "L0 broyden quasistatic",
            0,
            Broyden,
            QuasiStatic,
            0.01,
            1e-3,
        ),
        setting("L0", 0, Newton, Houbolt, h, 1e-3),
        Setting::preset(Fidelity::Default),
        setting("L1 dt 10 ms", 1, Newton, Houbolt, 0.01, 1e-3),
        setting("L1 dt 5 ms", 1, Newton, Houbolt, 0.005, 1e-3),
        setting("L1 dt 2.5 ms", 1, Newton, Houbolt, 0.0025, 1e-3),
        setting("L1 quasistatic", 1, Newton, QuasiStatic, h, 1e-3),
        setting("L1 broyden", 1, Broyden, Houbolt, h, 1e-3),
        setting("L1 tol 1e-5 N", 1, Newton, Houbolt, h, 1e-5),
        setting("L2", 2, Newton, Houbolt, h, 1e-3),
    ]
}

/// The settings for one scene: all of [`settings`], except that the paper protocol
/// (6 s simulated, one timed run) leaves out three level-1 variations: Broyden and the
/// 2.5 and 5 ms steps (its runs stay near equilibrium: level 2 on 5 ms steps is within
/// 1e-6 of its 2.5 ms steps there).
pub fn settings_for(scene: Scene) -> Vec<Setting> {
    settings()
        .into_iter()
        .filter(|s| {
            scene != Scene::Paper
                || !matches!(
                    s.name.as_str(),
                    "L1 broyden" | "L1 dt 2.5 ms" | "L1 dt 5 ms"
                )
        })
        .collect()
}

/// The gait-like cycle: θ(t) = 5° + 15° sin(2πt) (−10° … +20°), activation bursts
/// a(t) = 0.6 exp(−((t − 0.05)/0.04)²) + 0.4 exp(−((t − 0.75)/0.08)²) at heel strike and
/// in swing; 1 s at 100 Hz communication.
pub fn gait_inputs(t: f64) -> Inputs {
    let w = 2.0 * std::f64::consts::PI;
    let theta = 5.0 + 15.0 * (w * t).sin();
    let dtheta = 15.0 * w * (w * t).cos();
    let a = 0.6 * (-((t - 0.05) / 0.04).powi(2)).exp() + 0.4 * (-((t - 0.75) / 0.08).powi(2)).exp();
    Inputs {
        mtu_length: mtu_length_mm(theta) * 1e-3,
        mtu_velocity: mtu_length_slope_mm_per_deg(theta) * dtheta * 1e-3,
        activation: a.clamp(0.0, 1.0),
        drives: vec![1.0, 1.0],
    }
}

/// The bench's error of a trace `a` against the reference `r`: the largest |a − r|,
/// relative to the reference's peak |r|.
pub fn max_rel_err(a: &[f64], r: &[f64]) -> f64 {
    max_rel_err_from(a, r, 0)
}

/// [`max_rel_err`] over the outputs from index `from` on (still relative to the whole
/// reference's peak).
pub fn max_rel_err_from(a: &[f64], r: &[f64], from: usize) -> f64 {
    let scale = r.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    a.iter()
        .zip(r)
        .skip(from)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// A scene's trace: tendon force (N) and superficial fascicle length (m) per step.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Trace {
    pub force: Vec<f64>,
    pub fascicle: Vec<f64>,
    pub work: Work,
}

/// Runs `n` communication steps of size `h` with inputs `u(t_k)`.
pub fn run_trace(
    cfg: &ModelConfig,
    h: f64,
    n: usize,
    u: &dyn Fn(f64) -> Inputs,
) -> Result<Trace, ModelError> {
    run_trace_with(cfg, h, n, u, &|_| {})
}

/// [`run_trace`] on a muscle that `prepare` has set up before its initial equilibrium
/// (e.g. a solver remedy switched off, `Muscle::set_pseudo_transient(0.0)`).
pub fn run_trace_with(
    cfg: &ModelConfig,
    h: f64,
    n: usize,
    u: &dyn Fn(f64) -> Inputs,
    prepare: &dyn Fn(&mut Muscle),
) -> Result<Trace, ModelError> {
    let mut m = Muscle::new(cfg)?;
    prepare(&mut m);
    m.initialize(&u(0.0))?;
    let mut tr = Trace::default();
    tr.work.add_initialization(&m);
    for k in 0..n {
        let t = k as f64 * h;
        m.step(t, h, &u(t))?;
        let r = m.last_report();
        tr.work.steps += 1;
        tr.work.iterations += r.iterations as u64;
        tr.work.factorizations += r.factorizations as u64;
        let o = m.outputs_selected(OutputSet {
            geometry: true,
            stiffness: false,
        });
        tr.force.push(o.tendon_force);
        tr.fascicle.push(o.fascicle_superficial_length);
    }
    Ok(tr)
}

/// Inputs as a function of time (s).
pub type InputSignal = Box<dyn Fn(f64) -> Inputs>;

/// The scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scene {
    /// The paper protocol (5 passive equilibria, 7 isometric runs: 420 communication steps,
    /// 4.2 s simulated).
    Paper,
    /// The gait-like cycle, 1 s at 100 Hz.
    Gait,
    /// Activation step 0 → 1 at +10°, 0.3 s at 100 Hz.
    ActivationStep,
}

impl Scene {
    pub fn name(self) -> &'static str {
        match self {
            Scene::Paper => "paper protocol",
            Scene::Gait => "gait cycle 1 s",
            Scene::ActivationStep => "activation step",
        }
    }
    /// Simulated time (s).
    pub fn duration(self) -> f64 {
        match self {
            Scene::Paper => 7.0 * crate::experiments::T_END,
            Scene::Gait => 1.0,
            Scene::ActivationStep => 0.3,
        }
    }
    /// The number of 10 ms communication steps and the inputs of a scene driven step by
    /// step (None: the paper protocol, which runs its own experiments).
    pub fn trace_inputs(self) -> Option<(usize, InputSignal)> {
        match self {
            Scene::Paper => None,
            Scene::Gait => Some((100, Box::new(gait_inputs))),
            Scene::ActivationStep => {
                let l = mtu_length_mm(10.0) * 1e-3;
                Some((
                    30,
                    Box::new(move |t| Inputs {
                        mtu_length: l,
                        mtu_velocity: 0.0,
                        activation: if t > 0.0 { 1.0 } else { 0.0 },
                        drives: vec![1.0, 1.0],
                    }),
                ))
            }
        }
    }

    /// Runs the scene: a trace of (force, fascicle) samples to compare.
    pub fn run(self, cfg: &ModelConfig) -> Result<Trace, ModelError> {
        match self.trace_inputs() {
            Some((n, u)) => run_trace(cfg, 0.01, n, &*u),
            None => {
                let r = run_paper(cfg, &mut |_, _, _| {})?;
                let mut tr = Trace {
                    work: r.work.clone(),
                    ..Trace::default()
                };
                for o in r.samples() {
                    tr.force.push(o.tendon_force_n);
                    tr.fascicle.push(o.fascicle_superficial_length_m);
                }
                Ok(tr)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_settings_named_after_presets_are_the_presets() {
        let all = settings();
        for f in [Fidelity::Fast, Fidelity::Default] {
            let s = all.iter().find(|s| s.name == f.name()).unwrap();
            assert_eq!(s.config, ModelConfig::preset(f));
        }
        let r = Setting::preset(Fidelity::Reference);
        assert_eq!(r.name, "reference");
        assert_eq!(r.config, ModelConfig::preset(Fidelity::Reference));
        let mut names: Vec<_> = all.iter().map(|s| s.name.as_str()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), all.len(), "setting names are unique");
    }
}
