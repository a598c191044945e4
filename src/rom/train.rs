//! Training of the reduced model on the full one: random input trajectories, snapshot
//! collection, the lifting, the POD basis and the ECSW sampling.

use std::time::Instant;

use crate::assembly::FeSystem;
use crate::assembly::Load;
use crate::element::hex8::hex8;
use crate::element::hex8::Vec24;
use crate::material::mooney_rivlin::Volumetric;
use crate::model::{Inputs, ModelConfig, ModelError, Muscle, OutputSet};
use crate::rng::Rng;
use crate::rom::nnls::{nnls, ColMatrix};
use crate::rom::pod::{mdot, orthonormalize, pod};
use crate::rom::reduced::{element_force, element_force_vol, Basis, Rom, Sampling};

/// Inputs at the communication points t_k = k h.
#[derive(Clone, Debug)]
pub struct Trajectory {
    pub name: String,
    pub h: f64,
    pub inputs: Vec<Inputs>,
}

/// The bench's gait-like cycle (`crate::scenes::gait_inputs`) as a trajectory of 1 s at
/// step `h`: the held-out scene that no training run sees.
pub fn gait_trajectory(h: f64) -> Trajectory {
    let n = (1.0 / h).round() as usize;
    Trajectory {
        name: "gait".into(),
        h,
        inputs: (0..n)
            .map(|k| crate::scenes::gait_inputs(k as f64 * h))
            .collect(),
    }
}

/// A random training or test trajectory of `duration` s at step `h`:
///
/// - MTU length: the mid-length plus four sinusoids of random phase at 0.2–1.5 Hz,
///   scaled to span `length_range` (m) (band-limited; the velocity, its exact derivative,
///   mostly stays below 0.5 m/s), plus, with probability ½, one fast stretch–shortening
///   pulse of up to 1.5 m/s;
/// - activation: a sequence of rests at exactly 0, steps, ramps and bell-shaped bursts
///   to random levels, each returning to 0 or moving to a new level;
/// - drives: both 1, or random levels changing at random times.
pub fn random_trajectory(
    name: &str,
    seed: u64,
    duration: f64,
    h: f64,
    length_range: (f64, f64),
    n_drives: usize,
) -> Trajectory {
    random_trajectory_in(
        name,
        seed,
        duration,
        h,
        length_range,
        n_drives,
        DEFAULT_FREQUENCIES,
    )
}

/// The frequency band (Hz) of [`random_trajectory`]'s MTU length sinusoids.
pub const DEFAULT_FREQUENCIES: (f64, f64) = (0.2, 1.5);

/// [`random_trajectory`] with the length sinusoids' frequencies drawn from `frequencies`
/// (Hz, lowest and highest): a wider band gives faster MTU velocities over the same
/// length range. The default band's trajectories are those of `random_trajectory`, draw
/// for draw.
#[allow(clippy::too_many_arguments)]
pub fn random_trajectory_in(
    name: &str,
    seed: u64,
    duration: f64,
    h: f64,
    length_range: (f64, f64),
    n_drives: usize,
    frequencies: (f64, f64),
) -> Trajectory {
    let mut rng = Rng::new(seed);
    let (lo, hi) = length_range;
    let freqs: Vec<(f64, f64, f64)> = (0..4)
        .map(|_| {
            (
                rng.range(frequencies.0, frequencies.1),
                rng.range(0.0, std::f64::consts::TAU),
                rng.range(0.3, 1.0),
            )
        })
        .collect();
    let n = (duration / h).round() as usize;
    let raw = |t: f64| -> (f64, f64) {
        freqs.iter().fold((0.0, 0.0), |(l, v), &(f, ph, a)| {
            let w = std::f64::consts::TAU * f;
            (l + a * (w * t + ph).sin(), v + a * w * (w * t + ph).cos())
        })
    };
    let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..=n {
        let (l, _) = raw(k as f64 * h);
        mn = mn.min(l);
        mx = mx.max(l);
    }
    let scale = (hi - lo) / (mx - mn).max(1e-12);
    // Optional fast pulse: a raised cosine of amplitude ±3 mm over 20 ms.
    let pulse =
        (rng.unit() < 0.5).then(|| (rng.range(0.1, duration - 0.1), rng.range(-3e-3, 3e-3), 0.02));
    // Activation events.
    let mut act = vec![0.0; n + 1];
    let mut t = rng.range(0.0, 0.1);
    let mut level = 0.0f64;
    while t < duration {
        let kind = rng.next_u64() % 5;
        let dur = rng.range(0.05, 0.25);
        let target = if rng.unit() < 0.4 {
            0.0
        } else {
            rng.range(0.1, 1.0)
        };
        let (k0, k1) = (
            (t / h).round() as usize,
            (((t + dur) / h).round() as usize).min(n),
        );
        for (k, a) in act.iter_mut().enumerate().take(k1 + 1).skip(k0) {
            let s = (k - k0) as f64 / (k1 - k0).max(1) as f64;
            *a = match kind {
                0 => target,                                            // step
                1 => level + (target - level) * s,                      // ramp
                2 => target * (std::f64::consts::PI * s).sin().powi(2), // burst, back to 0
                3 => 0.0,                                               // rest
                _ => level + (target - level) * (s * 4.0).min(1.0),     // fast ramp
            };
        }
        level = act[k1];
        t += dur;
    }
    // Drives.
    let mut drives = vec![vec![1.0; n_drives]; n + 1];
    if rng.unit() < 0.6 {
        let mut cur: Vec<f64> = (0..n_drives).map(|_| rng.range(0.2, 1.0)).collect();
        for (k, dk) in drives.iter_mut().enumerate() {
            if k % 37 == 0 && rng.unit() < 0.5 {
                cur = (0..n_drives)
                    .map(|_| {
                        if rng.unit() < 0.2 {
                            0.0
                        } else {
                            rng.range(0.2, 1.0)
                        }
                    })
                    .collect();
            }
            dk.clone_from(&cur);
        }
    }
    let inputs = (0..n)
        .map(|k| {
            let t = k as f64 * h;
            let (l, v) = raw(t);
            let (mut l, mut v) = (lo + (l - mn) * scale, v * scale);
            if let Some((tp, amp, w)) = pulse {
                let s = (t - tp) / w;
                if (0.0..1.0).contains(&s) {
                    let c = std::f64::consts::TAU;
                    l += amp * 0.5 * (1.0 - (c * s).cos());
                    v += amp * 0.5 * c / w * (c * s).sin();
                }
            }
            Inputs {
                mtu_length: l.clamp(lo - 3e-3, hi + 3e-3),
                mtu_velocity: v,
                activation: act[k].clamp(0.0, 1.0),
                drives: drives[k].clone(),
            }
        })
        .collect();
    Trajectory {
        name: name.into(),
        h,
        inputs,
    }
}

/// One converged state of the full model.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// Free displacements.
    pub u_free: Vec<f64>,
    /// Tendon-end displacement (mm).
    pub d: f64,
    pub activation: Vec<f64>,
    pub r0: Vec<Option<f64>>,
    pub lambda: Vec<f64>,
    /// Element pressures p_e = λ_e + κ_e(Θ_e − 1) (MPa).
    pub pressure: Vec<f64>,
}

/// Outputs of a run, per communication step.
#[derive(Clone, Debug, Default)]
pub struct RunTrace {
    pub force: Vec<f64>,
    pub fascicle_sup: Vec<f64>,
    pub fascicle_deep: Vec<f64>,
    /// Wall time of the steps (initialisation excluded), s.
    pub step_wall_s: f64,
    /// Reduced runs, per step: max |Θ_e − 1| over all elements and the volumetric share
    /// of the element strain energy ([`Rom::volume_diagnostics`]).
    pub volume_error: Vec<f64>,
    pub volume_share: Vec<f64>,
    /// The x-reaction of the tendon-end elements per step: the full model's output (the
    /// same as `force`), the reduced model's diagnostic [`Rom::tendon_force_reaction`].
    pub force_reaction: Vec<f64>,
    /// Reduced runs: [`Rom::full_residual_norm`] every [`INDICATOR_EVERY`] steps (N).
    pub indicator: Vec<f64>,
    /// Error that ended the run early, if any.
    pub failure: Option<String>,
}

impl RunTrace {
    fn push(&mut self, f: f64, sup: f64, deep: f64) {
        self.force.push(f);
        self.fascicle_sup.push(sup);
        self.fascicle_deep.push(deep);
    }
}

fn snapshot_of(m: &Muscle) -> Snapshot {
    let sim = m.simulation();
    let sys = &sim.sys;
    let end = sys.mesh.node_set("tendon_end").map_or(0, |s| s[0]);
    Snapshot {
        u_free: sys.dofs.free_dofs.iter().map(|&g| sim.u[g]).collect(),
        d: sim.u[3 * end],
        activation: sim.activation.clone(),
        r0: sim.memory.iter().map(|m| m.r0()).collect(),
        lambda: sys.lambda.clone(),
        pressure: sys.elem_state.iter().map(|s| s.pressure).collect(),
    }
}

/// Runs the full model on `traj`, recording the outputs and, with `snaps`, a snapshot
/// after the initialisation and after every step.
pub fn run_full(
    cfg: &ModelConfig,
    traj: &Trajectory,
    mut snaps: Option<&mut Vec<Snapshot>>,
) -> Result<RunTrace, ModelError> {
    let mut m = Muscle::new(cfg)?;
    m.initialize(&traj.inputs[0])?;
    if let Some(s) = snaps.as_deref_mut() {
        s.push(snapshot_of(&m));
    }
    let mut tr = RunTrace::default();
    let sel = OutputSet {
        geometry: true,
        stiffness: false,
    };
    for (k, u) in traj.inputs.iter().enumerate() {
        let t = k as f64 * traj.h;
        let t0 = Instant::now();
        let r = m.step(t, traj.h, u);
        tr.step_wall_s += t0.elapsed().as_secs_f64();
        if let Err(e) = r {
            tr.failure = Some(e.to_string());
            break;
        }
        let o = m.outputs_selected(sel);
        tr.force_reaction.push(o.tendon_force);
        tr.push(
            o.tendon_force,
            o.fascicle_superficial_length,
            o.fascicle_deep_length,
        );
        if let Some(s) = snaps.as_deref_mut() {
            s.push(snapshot_of(&m));
        }
    }
    Ok(tr)
}

/// The internal sub-steps the full model takes on `traj`: per communication step, the
/// lengths (s) of its accepted sub-steps, cut-backs included (read from the simulation's
/// step trace: an attempt is accepted when the next one starts later, or it is the
/// step's last; lengths are snapped to the nominal step over a power of 2).
pub fn full_substeps(cfg: &ModelConfig, traj: &Trajectory) -> Result<Vec<Vec<f64>>, ModelError> {
    let mut m = Muscle::new(cfg)?;
    m.initialize(&traj.inputs[0])?;
    let nominal = {
        let n = ((traj.h / cfg.time.max_step) * (1.0 - 1e-9))
            .ceil()
            .max(1.0);
        traj.h / n
    };
    let mut out = Vec::new();
    for (k, u) in traj.inputs.iter().enumerate() {
        m.set_trace(true);
        m.step(k as f64 * traj.h, traj.h, u)?;
        let lines = m.simulation().trace.clone().unwrap_or_default();
        // (start, length) of every attempt.
        let attempts: Vec<(f64, f64)> = lines
            .iter()
            .filter_map(|l| {
                let rest = l.strip_prefix("sub-step ")?;
                let start: f64 = rest.split_whitespace().next()?.parse().ok()?;
                let h: f64 = rest
                    .split("(h = ")
                    .nth(1)?
                    .trim_end_matches(" s)")
                    .parse()
                    .ok()?;
                Some((start, h))
            })
            .collect();
        let mut steps = Vec::new();
        for (i, &(start, h)) in attempts.iter().enumerate() {
            let accepted = attempts
                .get(i + 1)
                .is_none_or(|&(next, _)| next > start + 1e-7);
            if accepted {
                let j = (nominal / h).log2().round().max(0.0);
                steps.push(nominal / 2f64.powi(j as i32));
            }
        }
        // The last sub-step ends the interval (it may be a remainder).
        let sum: f64 = steps.iter().sum();
        if let Some(l) = steps.last_mut() {
            *l += traj.h - sum;
        }
        out.push(steps);
    }
    Ok(out)
}

/// Communication steps between two evaluations of the error indicator in [`run_rom`].
pub const INDICATOR_EVERY: usize = 10;

/// Runs the reduced model on `traj`.
pub fn run_rom(rom: &mut Rom, traj: &Trajectory) -> Result<RunTrace, ModelError> {
    run_rom_from(rom, traj, None)
}

/// [`run_rom`] from the reduced model's own initial equilibrium (`start` None), or from
/// the full-model state `start` (the scene's initial equilibrium) projected on the bases.
pub fn run_rom_from(
    rom: &mut Rom,
    traj: &Trajectory,
    start: Option<&Snapshot>,
) -> Result<RunTrace, ModelError> {
    run_rom_planned(rom, traj, start, None)
}

/// [`run_rom_from`] on planned internal sub-steps per communication step (e.g. those of
/// [`full_substeps`]; see [`Rom::step_planned`]).
pub fn run_rom_planned(
    rom: &mut Rom,
    traj: &Trajectory,
    start: Option<&Snapshot>,
    plan: Option<&[Vec<f64>]>,
) -> Result<RunTrace, ModelError> {
    match start {
        None => rom.initialize(&traj.inputs[0])?,
        Some(s) => {
            let q = project(rom, s);
            let pi = project_pressure(rom.system(), &rom.basis().pressure, &s.pressure);
            rom.initialize_at(&traj.inputs[0], &q, &pi)?;
        }
    }
    let mut tr = RunTrace::default();
    for (k, u) in traj.inputs.iter().enumerate() {
        let t = k as f64 * traj.h;
        let t0 = Instant::now();
        let r = rom.step_planned(t, traj.h, u, plan.and_then(|p| p.get(k)).map(|p| &p[..]));
        let f = rom.tendon_force();
        tr.step_wall_s += t0.elapsed().as_secs_f64();
        if let Err(e) = r {
            tr.failure = Some(e.to_string());
            break;
        }
        // The fascicle geometry reconstructs the whole mesh: an output, timed apart
        // (the full model's is not timed either).
        let (sup, deep) = rom.fascicle_lengths();
        tr.push(f, sup, deep);
        let (th, share) = rom.volume_diagnostics();
        tr.volume_error.push(th);
        tr.volume_share.push(share);
        tr.force_reaction.push(rom.tendon_force_reaction());
        if k % INDICATOR_EVERY == INDICATOR_EVERY - 1 {
            tr.indicator
                .push(rom.full_residual_norm().unwrap_or(f64::INFINITY));
        }
    }
    Ok(tr)
}

/// Passive equilibria of the full model at `lengths` (m) as snapshots.
pub fn passive_snapshots(cfg: &ModelConfig, lengths: &[f64]) -> Result<Vec<Snapshot>, ModelError> {
    let mut m = Muscle::new(cfg)?;
    let mut out = Vec::new();
    for &l in lengths {
        m.initialize(&Inputs::held(
            l * 1e3,
            0.0,
            &vec![1.0; m.compartment_names().len()],
        ))?;
        out.push(snapshot_of(&m));
    }
    Ok(out)
}

/// The affine lifting: 1 mm along x on the tendon end, the linear static response
/// K_ff⁻¹(−K_fp e) of the free dofs at the reference state, 0 on the fixed dofs.
pub fn linear_lifting(cfg: &ModelConfig) -> Result<Vec<f64>, ModelError> {
    Muscle::new(cfg)?.length_rate()
}

/// POD basis of `k` modes from the snapshots (the lifting removed first).
pub fn build_basis(
    cfg: &ModelConfig,
    lift: Vec<f64>,
    snaps: &[Snapshot],
    k: usize,
) -> Result<Basis, ModelError> {
    let m = Muscle::new(cfg)?;
    let sys = &m.simulation().sys;
    let mass = sys.free_mass();
    let mbar = mass.iter().sum::<f64>() / mass.len().max(1) as f64;
    let lift_f: Vec<f64> = sys.dofs.free_dofs.iter().map(|&g| lift[g]).collect();
    let data: Vec<Vec<f64>> = snaps
        .iter()
        .map(|s| {
            s.u_free
                .iter()
                .zip(&lift_f)
                .map(|(u, l)| u - l * s.d)
                .collect()
        })
        .collect();
    let p = pod(&data, &mass, mbar, k);
    Ok(Basis {
        lift,
        modes: p.modes,
        mbar,
        energy: p.energy,
        pressure: Vec::new(),
    })
}

/// Pressure modes: POD of the snapshots' element pressures p_e = λ_e + κ_e(Θ_e − 1) in
/// the volume inner product Σ_e V_e a_e b_e / V̄; returns the modes and all energies.
pub fn pressure_basis(sys: &FeSystem, snaps: &[Snapshot], kp: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let (vols, vbar) = element_volumes(sys);
    let data: Vec<Vec<f64>> = snaps.iter().map(|s| s.pressure.clone()).collect();
    let p = pod(&data, &vols, vbar, kp);
    (p.modes, p.energy)
}

fn element_volumes(sys: &FeSystem) -> (Vec<f64>, f64) {
    let vols: Vec<f64> = sys.refs.iter().map(|r| r.volume).collect();
    let vbar = vols.iter().sum::<f64>() / vols.len().max(1) as f64;
    (vols, vbar)
}

/// Coordinates of element pressures `p` on the pressure modes (orthogonal projection in
/// the volume inner product).
pub fn project_pressure(sys: &FeSystem, modes: &[Vec<f64>], p: &[f64]) -> Vec<f64> {
    let (vols, vbar) = element_volumes(sys);
    modes.iter().map(|m| mdot(&vols, vbar, m, p)).collect()
}

/// The mixed basis: `disp` with the pressure modes `pressure`, and with `supremizers`
/// the displacement modes enriched by s_j = M⁻¹ Bᵀ φp_j (B = ∂v/∂u of the elements at
/// the reference state, so Bᵀ φp_j is the nodal force of the pressure field φp_j), then
/// re-orthonormalised in the mass inner product (the POD modes first, unchanged).
pub fn mixed_basis(
    sys: &FeSystem,
    disp: &Basis,
    pressure: &[Vec<f64>],
    supremizers: bool,
) -> Basis {
    let mut b = disp.clone();
    b.pressure = pressure.to_vec();
    if supremizers {
        let mass = sys.free_mass();
        let u0 = vec![0.0; 3 * sys.mesh.nodes.len()];
        let dv: Vec<[f64; 24]> = (0..sys.mesh.hexes.len())
            .map(|e| {
                let x = sys.element_x(e, &u0);
                let mut f = Vec24::zeros();
                let vol = Volumetric { kappa: 0.0 };
                hex8(
                    &sys.refs[e],
                    &x,
                    &sys.mr[e],
                    &vol,
                    0.0,
                    sys.formulation,
                    &mut f,
                    None,
                )
                .map(|o| o.dv)
                .unwrap_or([0.0; 24])
            })
            .collect();
        for phi in pressure {
            let mut s = vec![0.0; sys.n_free()];
            for (e, d) in dv.iter().enumerate() {
                for a in 0..24 {
                    let fi = sys.dofs.free_index[sys.elem_dofs[e][a]];
                    if fi != u32::MAX {
                        s[fi as usize] += phi[e] * d[a];
                    }
                }
            }
            s.iter_mut().zip(&mass).for_each(|(v, m)| *v /= m);
            b.modes.push(s);
        }
        orthonormalize(&mut b.modes, &mass, b.mbar);
    }
    b
}

/// The basis coordinates q of a snapshot (M-orthogonal projection).
pub fn project(rom: &Rom, s: &Snapshot) -> Vec<f64> {
    let sys = rom.system();
    let b = rom.basis();
    b.modes
        .iter()
        .map(|v| {
            sys.dofs
                .free_dofs
                .iter()
                .enumerate()
                .map(|(i, &g)| v[i] * sys.mass[g / 3] * (s.u_free[i] - b.lift[g] * s.d))
                .sum::<f64>()
                / b.mbar
        })
        .collect()
}

/// Result of the ECSW training.
#[derive(Clone, Debug)]
pub struct EcswReport {
    pub sampling: Sampling,
    pub relative_residual: f64,
    pub iterations: usize,
    pub reached_tolerance: bool,
    pub fixed: usize,
    pub wall_s: f64,
}

/// ECSW: for each training snapshot s (projected on the basis) and element e, the
/// reduced internal force c_es = V_eᵀ f_e(u_s) under the snapshot's static load
/// (activation and memories) with zero volume multipliers, as the reduced model runs
/// (see `Rom::max_volume_updates`), each snapshot's block scaled by 1/‖Σ_e c_es‖; the elements on the
/// tendon end get weight 1, the others non-negative weights by NNLS, stopping at
/// ‖G w − b‖ ≤ `tol` ‖b‖. `rom` must be a projection-only model with the basis.
///
/// In the mixed form (`rom` with pressure modes) the elements are evaluated with κ = 0
/// and the snapshot's pressures projected on the modes, and each snapshot adds kp rows
/// of the constraint Φp_ej [V_e(Θ_e − 1) − V_e p_e/κ_e], scaled as its own block (by
/// the norm of its total, floored at 1e-6 of the root-sum-square of the elements' parts),
/// so the same weights serve both residual blocks.
pub fn train_ecsw(rom: &Rom, snaps: &[Snapshot], tol: f64) -> EcswReport {
    let t0 = Instant::now();
    let sys = rom.system();
    let b = rom.basis();
    let k = b.k();
    let kp = b.kp();
    // Mixed form: one more row, the lifting-weighted force ℓ_eᵀ f_e (the variational
    // reaction), its own block.
    let nl = usize::from(kp > 0);
    let nr = k + kp + nl;
    let ne = sys.mesh.hexes.len();
    let free_vol = Volumetric { kappa: 0.0 };
    let ends = sys.mesh.node_set("tendon_end").unwrap_or(&[]).to_vec();
    let fixed: Vec<bool> = (0..ne)
        .map(|e| sys.mesh.hexes[e].nodes.iter().any(|n| ends.contains(n)))
        .collect();
    let rows = nr * snaps.len();
    let mut cols = vec![vec![0.0; rows]; ne];
    let mut f = Vec24::zeros();
    for (s, snap) in snaps.iter().enumerate() {
        let q = project(rom, snap);
        let u = rom.full_u(&q, snap.d);
        let load = Load {
            activation: snap.activation.clone(),
            r0: snap.r0.clone(),
            rate: None,
            inertia: None,
        };
        let pi = project_pressure(sys, &b.pressure, &snap.pressure);
        let mut block = vec![vec![0.0; nr]; ne];
        for (e, blk) in block.iter_mut().enumerate() {
            let x = sys.element_x(e, &u);
            if kp > 0 {
                let p: f64 = b.pressure.iter().zip(&pi).map(|(m, c)| m[e] * c).sum();
                let Ok(o) = element_force_vol(sys, e, &x, &load, p, &free_vol, &mut f, None) else {
                    continue;
                };
                let v = sys.refs[e].volume;
                let c = v * (o.theta - 1.0) - v * p / sys.vol[e].kappa;
                for j in 0..kp {
                    blk[k + j] = b.pressure[j][e] * c;
                }
            } else if element_force(sys, e, &x, &load, 0.0, &mut f, None).is_err() {
                continue;
            }
            let ed = &sys.elem_dofs[e];
            for a in 0..24 {
                let fi = sys.dofs.free_index[ed[a]];
                if fi != u32::MAX && f[a] != 0.0 {
                    for j in 0..k {
                        blk[j] += b.modes[j][fi as usize] * f[a];
                    }
                }
            }
            if nl > 0 {
                blk[k + kp] = (0..24).map(|a| b.lift[ed[a]] * f[a]).sum();
            }
        }
        let mut tot = vec![0.0; nr];
        let mut rss = 0.0;
        for blk in &block {
            for j in 0..nr {
                tot[j] += blk[j];
            }
            rss += blk[k..k + kp].iter().map(|v| v * v).sum::<f64>();
        }
        let scale = 1.0
            / tot[..k]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt()
                .max(1e-12);
        let scale_c = 1.0
            / tot[k..k + kp]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt()
                .max(1e-6 * rss.sqrt())
                .max(1e-300);
        let scale_l = if nl > 0 {
            1.0 / tot[k + kp].abs().max(1e-12)
        } else {
            0.0
        };
        for (e, blk) in block.iter().enumerate() {
            for j in 0..nr {
                let sc = if j < k {
                    scale
                } else if j < k + kp {
                    scale_c
                } else {
                    scale_l
                };
                cols[e][s * nr + j] = blk[j] * sc;
            }
        }
    }
    let mut rhs = vec![0.0; rows];
    for col in &cols {
        for (r, c) in rhs.iter_mut().zip(col) {
            *r += c;
        }
    }
    let bnorm = rhs.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut target = rhs.clone();
    for (e, col) in cols.iter().enumerate() {
        if fixed[e] {
            for (r, c) in target.iter_mut().zip(col) {
                *r -= c;
            }
        }
    }
    let free: Vec<usize> = (0..ne).filter(|&e| !fixed[e]).collect();
    let a = ColMatrix {
        rows,
        cols: free.iter().map(|&e| cols[e].clone()).collect(),
    };
    // The stopping tolerance is relative to ‖b‖ of all elements.
    let tnorm = target.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-300);
    let res = nnls(&a, &target, tol * bnorm / tnorm, free.len());
    let mut elements = Vec::new();
    let mut weights = Vec::new();
    for e in 0..ne {
        if fixed[e] {
            elements.push(e);
            weights.push(1.0);
        }
    }
    for (i, &e) in free.iter().enumerate() {
        if res.x[i] > 0.0 {
            elements.push(e);
            weights.push(res.x[i]);
        }
    }
    EcswReport {
        sampling: Sampling { elements, weights },
        relative_residual: res.relative_residual * tnorm / bnorm.max(1e-300),
        iterations: res.iterations,
        reached_tolerance: res.reached_tolerance,
        fixed: fixed.iter().filter(|&&v| v).count(),
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// [`max_rel_err`] restricted to the communication steps at least `lag` steps after the
/// last change of `traj`'s activation by more than 0.05 (the scale is still the
/// reference's peak over the whole trace): the error away from activation jumps.
pub fn max_rel_err_away_from_jumps(a: &[f64], r: &[f64], traj: &Trajectory, lag: usize) -> f64 {
    let n = a.len().min(r.len()).min(traj.inputs.len());
    let peak = r[..n]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-300);
    let mut since = usize::MAX / 2;
    let mut away = 0.0f64;
    for k in 0..n {
        let prev = if k == 0 {
            0.0
        } else {
            traj.inputs[k - 1].activation
        };
        if (traj.inputs[k].activation - prev).abs() > 0.05 {
            since = 0;
        } else {
            since += 1;
        }
        if since >= lag {
            away = away.max((a[k] - r[k]).abs() / peak);
        }
    }
    away
}

/// Maximum absolute difference over the maximum magnitude of the reference (the bench's
/// error measure), over the common length of the two traces.
pub fn max_rel_err(a: &[f64], r: &[f64]) -> f64 {
    let n = a.len().min(r.len());
    let scale = r[..n]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1e-300);
    a[..n]
        .iter()
        .zip(&r[..n])
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn put(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_all(out: &mut Vec<u8>, v: &[f64]) {
    put(out, v.len() as f64);
    v.iter().for_each(|x| put(out, *x));
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn get(&mut self) -> Option<f64> {
        let s = self.b.get(self.at..self.at + 8)?;
        self.at += 8;
        Some(f64::from_le_bytes(s.try_into().ok()?))
    }
    fn get_all(&mut self) -> Option<Vec<f64>> {
        let n = self.get()?;
        if !(0.0..1e9).contains(&n) || n.fract() != 0.0 {
            return None;
        }
        (0..n as usize).map(|_| self.get()).collect()
    }
}

const SNAP_MAGIC: f64 = 13.0625;

/// Writes snapshots and run traces (the expensive full-model part of a study) as
/// little-endian f64 records; read back by [`read_cache`].
pub fn write_cache(
    path: &std::path::Path,
    snaps: &[Snapshot],
    traces: &[RunTrace],
) -> std::io::Result<()> {
    let mut b = Vec::new();
    put(&mut b, SNAP_MAGIC);
    put(&mut b, snaps.len() as f64);
    for s in snaps {
        put_all(&mut b, &s.u_free);
        put(&mut b, s.d);
        put_all(&mut b, &s.activation);
        let r0: Vec<f64> = s.r0.iter().map(|r| r.unwrap_or(f64::NAN)).collect();
        put_all(&mut b, &r0);
        put_all(&mut b, &s.lambda);
        put_all(&mut b, &s.pressure);
    }
    put(&mut b, traces.len() as f64);
    for t in traces {
        put_all(&mut b, &t.force);
        put_all(&mut b, &t.fascicle_sup);
        put_all(&mut b, &t.fascicle_deep);
        put(&mut b, t.step_wall_s);
        put(&mut b, if t.failure.is_some() { 1.0 } else { 0.0 });
    }
    std::fs::write(path, b)
}

/// Reads what [`write_cache`] wrote; None if the file is missing or malformed.
pub fn read_cache(path: &std::path::Path) -> Option<(Vec<Snapshot>, Vec<RunTrace>)> {
    let b = std::fs::read(path).ok()?;
    let mut r = Reader { b: &b, at: 0 };
    if r.get()? != SNAP_MAGIC {
        return None;
    }
    let n = r.get()? as usize;
    let mut snaps = Vec::with_capacity(n.min(1 << 20));
    for _ in 0..n {
        let u_free = r.get_all()?;
        let d = r.get()?;
        let activation = r.get_all()?;
        let r0 = r
            .get_all()?
            .into_iter()
            .map(|v| (!v.is_nan()).then_some(v))
            .collect();
        let lambda = r.get_all()?;
        let pressure = r.get_all()?;
        snaps.push(Snapshot {
            u_free,
            d,
            activation,
            r0,
            lambda,
            pressure,
        });
    }
    let nt = r.get()? as usize;
    let mut traces = Vec::new();
    for _ in 0..nt {
        let force = r.get_all()?;
        let fascicle_sup = r.get_all()?;
        let fascicle_deep = r.get_all()?;
        let step_wall_s = r.get()?;
        let failed = r.get()? != 0.0;
        traces.push(RunTrace {
            force_reaction: force.clone(),
            force,
            fascicle_sup,
            fascicle_deep,
            step_wall_s,
            failure: failed.then(|| "failed (cached)".to_string()),
            ..RunTrace::default()
        });
    }
    (r.at == b.len()).then_some((snaps, traces))
}

/// Tendon forces of one displacement state under four volumetric treatments, and its
/// largest element volume error; see [`best_approximation`].
#[derive(Clone, Copy, Debug)]
pub struct StateForces {
    /// The full model's element: λ_e of the snapshot with the penalty κ_e.
    pub al: f64,
    /// The penalty alone, λ = 0 (the penalty reduced form's element).
    pub penalty: f64,
    /// κ = 0 with the snapshot's pressures p_e (exact pressure).
    pub exact_pressure: f64,
    /// κ = 0 with the snapshot's pressures projected on the pressure modes.
    pub projected_pressure: f64,
    /// The variationally consistent reaction ℓᵀ f(u) (ℓ the lifting over all dofs, so
    /// the free dofs' residual is weighted by the lifting's response), κ = 0 with the
    /// snapshot's pressures, under the same static load.
    pub variational: f64,
    /// max_e |Θ_e − 1|.
    pub max_volume_error: f64,
}

/// The best approximation in the reduced space of a full-model snapshot: its
/// displacement projected on the basis of `rom` (M-orthogonal) and its pressures on
/// `pmodes`, and the tendon force evaluated from the tendon-end elements under the
/// snapshot's static load (activation and memories, no rate or inertia terms). Returns
/// (the full state, the projected state); compare the forces of the two.
pub fn best_approximation(
    rom: &Rom,
    pmodes: &[Vec<f64>],
    s: &Snapshot,
) -> (StateForces, StateForces) {
    let sys = rom.system();
    let b = rom.basis();
    let mut uf: Vec<f64> = b.lift.iter().map(|l| l * s.d).collect();
    for (i, &g) in sys.dofs.free_dofs.iter().enumerate() {
        uf[g] = s.u_free[i];
    }
    let up = rom.full_u(&project(rom, s), s.d);
    let pi = project_pressure(sys, pmodes, &s.pressure);
    let pp: Vec<f64> = (0..s.pressure.len())
        .map(|e| pmodes.iter().zip(&pi).map(|(m, c)| m[e] * c).sum())
        .collect();
    let load = Load {
        activation: s.activation.clone(),
        r0: s.r0.clone(),
        rate: None,
        inertia: None,
    };
    let ends = sys.mesh.node_set("tendon_end").unwrap_or(&[]).to_vec();
    let free = Volumetric { kappa: 0.0 };
    let forces = |u: &[f64]| {
        let mut f = Vec24::zeros();
        let mut out = [0.0; 4];
        let mut th = 0.0f64;
        let mut var = 0.0;
        for (e, h) in sys.mesh.hexes.iter().enumerate() {
            let x = sys.element_x(e, u);
            th = th.max((sys.refs[e].volume_ratio(&x) - 1.0).abs());
            if element_force_vol(sys, e, &x, &load, s.pressure[e], &free, &mut f, None).is_ok() {
                let ed = &sys.elem_dofs[e];
                var += (0..24).map(|a| b.lift[ed[a]] * f[a]).sum::<f64>();
            } else {
                var = f64::NAN;
            }
            let local: Vec<usize> = (0..8).filter(|&a| ends.contains(&h.nodes[a])).collect();
            if local.is_empty() {
                continue;
            }
            let variants = [
                (s.lambda[e], sys.vol[e]),
                (0.0, sys.vol[e]),
                (s.pressure[e], free),
                (pp[e], free),
            ];
            for (o, (lam, vol)) in out.iter_mut().zip(variants) {
                if element_force_vol(sys, e, &x, &load, lam, &vol, &mut f, None).is_ok() {
                    *o += local.iter().map(|&a| f[3 * a]).sum::<f64>();
                } else {
                    *o = f64::NAN;
                }
            }
        }
        StateForces {
            al: out[0],
            penalty: out[1],
            exact_pressure: out[2],
            projected_pressure: out[3],
            variational: var,
            max_volume_error: th,
        }
    };
    (forces(&uf), forces(&up))
}
