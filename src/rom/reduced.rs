//! The reduced-order muscle: displacements u = ℓ d + V q (the affine lifting ℓ carries
//! the prescribed tendon-end displacement d, V the POD modes over the free dofs), a
//! Galerkin-projected residual Vᵀ R(u) = 0 solved for q by the crate's Newton on dense
//! k × k systems, and two ways to evaluate it:
//!
//! - **projection only**: the full assembly ([`FeSystem::evaluate`]) then Vᵀ R, Vᵀ K V
//!   (as expensive as the full model per iteration; it separates the projection error);
//! - **ECSW** (energy-conserving sampling and weighting, Farhat et al. 2014): only the
//!   sampled elements (with their hosted fibre and tendon lines) are evaluated, each
//!   weighted, Σ_e w_e V_eᵀ f_e and Σ_e w_e V_eᵀ K_e V_e; the tangent stays symmetric.
//!   The elements on the tendon end carry weight 1, so the tendon force (their reaction)
//!   is evaluated exactly on the reduced state.
//!
//! Inertia (Houbolt) is exact in the reduced space: Vᵀ M ü with the constant k × k
//! matrices Vᵀ M V and Vᵀ M ℓ. The fibre memories r₀ and the rate terms are computed
//! exactly on the evaluated lines.
//!
//! Two treatments of incompressibility:
//!
//! - **penalty** (no pressure modes): each element's volume penalty κ_e(Θ_e − 1) with the
//!   multipliers λ_e (0 unless `max_volume_updates` > 0). With k modes against one
//!   constraint per element the reduced space cannot keep every element isochoric, and
//!   κ = 2·10⁴ μ turns the remaining volume errors into element pressures that are
//!   mostly spurious: the tendon-end reaction was off by 100–300 % on level 1
//!   (docs/rom/).
//! - **mixed** (pressure modes Φp, p = Φp π): unknowns (q, π), each element evaluated
//!   with κ = 0 and λ = p_e (the isochoric force plus p_e ∂v/∂x), and the constraint rows
//!   Σ_e w_e Φp_ej [(v_e − V_e) − V_e p_e/κ_e] = 0 (perturbed Lagrangian). The dense
//!   (k + kp) saddle-point block is symmetric; with supremizers in V
//!   ([`crate::rom::train::mixed_basis`]) it is inf-sup stable in practice. In projection
//!   mode every element is evaluated at weight 1; ECSW weights serve both blocks.

#![allow(non_snake_case)]

use crate::assembly::{FeSystem, Load};
use crate::codec::{self, CodecError, Content, Writer};
use crate::element::hex8::{hex8, hex8_force_at_pressure, Hex8Out, Mat24, Vec24};
use crate::integrator::{History, Houbolt};
use crate::material::active::Memory;
use crate::material::mooney_rivlin::Volumetric;
use crate::mesh::LineKind;
use crate::model::{InputRates, Inputs, ModelConfig, ModelError, Muscle};
use crate::params::IntegratorKind;
use crate::simulation::BodyState;
use crate::solver::nonlinear::{self, EvalError, Problem, Settings};
use crate::ta::geometry::fascicle_geometry;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// Layout version of the reduced model's state (`crate::codec`, content `RomState`).
const ROM_STATE_VERSION: u32 = 5;

/// Lifting and modes of a reduced model.
#[derive(Clone, Debug)]
pub struct Basis {
    /// Displacement of all dofs for a unit tendon-end displacement (1 mm along x on the
    /// tendon end, the linear static response of the free dofs, 0 on the fixed ones).
    pub lift: Vec<f64>,
    /// Modes over the free dofs, orthonormal in aᵀ M b / m̄.
    pub modes: Vec<Vec<f64>>,
    /// Mean lumped mass of the free dofs (t).
    pub mbar: f64,
    /// POD energies of the snapshots (all, decreasing).
    pub energy: Vec<f64>,
    /// Pressure modes over the elements (empty: the volume penalty formulation), each
    /// p_e per unit coordinate (MPa), orthonormal in Σ_e V_e a_e b_e / V̄.
    pub pressure: Vec<Vec<f64>>,
}

impl Basis {
    pub fn k(&self) -> usize {
        self.modes.len()
    }
    /// Number of pressure modes (0: penalty formulation).
    pub fn kp(&self) -> usize {
        self.pressure.len()
    }
    /// The complete basis of the free dofs (one unit mode per dof, scaled to be
    /// orthonormal in aᵀ M b / m̄): with it the reduced model is the full model.
    pub fn complete(sys: &FeSystem, lift: Vec<f64>) -> Basis {
        let nf = sys.n_free();
        let mf = sys.free_mass();
        let mbar = mf.iter().sum::<f64>() / nf.max(1) as f64;
        let modes = (0..nf)
            .map(|i| {
                let mut v = vec![0.0; nf];
                v[i] = (mbar / mf[i]).sqrt();
                v
            })
            .collect();
        Basis {
            lift,
            modes,
            mbar,
            energy: Vec::new(),
            pressure: Vec::new(),
        }
    }

    /// One pressure mode per element (p_e = π_e): with [`Basis::complete`] the mixed
    /// reduced model is the full model's perturbed-Lagrangian form.
    pub fn complete_pressure(sys: &FeSystem) -> Vec<Vec<f64>> {
        let ne = sys.mesh.hexes.len();
        let vbar = sys.refs.iter().map(|r| r.volume).sum::<f64>() / ne.max(1) as f64;
        (0..ne)
            .map(|e| {
                let mut v = vec![0.0; ne];
                v[e] = (vbar / sys.refs[e].volume).sqrt();
                v
            })
            .collect()
    }

    /// The same lifting with the first `k` modes (and the same pressure modes).
    pub fn truncated(&self, k: usize) -> Basis {
        Basis {
            lift: self.lift.clone(),
            modes: self.modes[..k.min(self.modes.len())].to_vec(),
            mbar: self.mbar,
            energy: self.energy.clone(),
            pressure: self.pressure.clone(),
        }
    }
}

/// Sampled elements and their ECSW weights.
#[derive(Clone, Debug)]
pub struct Sampling {
    pub elements: Vec<usize>,
    pub weights: Vec<f64>,
}

/// Work counters of a reduced model.
#[derive(Clone, Debug, Default)]
pub struct RomWork {
    pub steps: usize,
    pub iterations: usize,
    pub evaluations: usize,
    /// Predictor residuals taken from the converged one by a pass over the lines
    /// ([`Rom::incremental_predictor`]), not counted in `evaluations`.
    pub line_passes: usize,
    /// Evaluations with the tangent (and its factorisation).
    pub tangents: usize,
    pub cutbacks: usize,
    /// Internal steps repeated shorter by the error control.
    pub rejected: usize,
    /// Kept tangents taken to another Houbolt step length with their inertia term
    /// updated ([`Rom::update_inertia`]): a dense k × k factorisation each, not counted
    /// in `tangents`.
    pub updated_tangents: usize,
}

/// One sampled element: its weight and its rows of ℓ and V.
struct Sample {
    e: usize,
    w: f64,
    /// ℓ on the element's 24 local dofs.
    lift: [f64; 24],
    /// V on the local dofs, row-major 24 × k (zero rows on prescribed dofs).
    ve: Vec<f64>,
    /// Local nodes on the tendon end (their x-force is the reaction).
    tendon_local: Vec<usize>,
    /// Mixed form: the element's row of the pressure modes (kp).
    pe: Vec<f64>,
}

/// Internal force (and tangent) of element `e` with its hosted lines at nodal positions
/// `x`, multiplier `lambda`; returns Θ. The same as the full assembly's element kernel.
#[allow(clippy::too_many_arguments)]
pub fn element_force(
    sys: &FeSystem,
    e: usize,
    x: &[[f64; 3]; 8],
    load: &Load,
    lambda: f64,
    f: &mut Vec24,
    k: Option<&mut Mat24>,
) -> Result<f64, EvalError> {
    element_force_vol(sys, e, x, load, lambda, &sys.vol[e], f, k).map(|o| o.theta)
}

/// [`element_force`] with the volumetric law `vol` in place of the element's own (the
/// mixed reduced form calls it with κ = 0 and λ = p_e: the isochoric force and tangent
/// plus p_e ∂v/∂x and p_e ∂²v/∂x²); returns the kernel's output (Θ, ∂v/∂x, energies).
#[allow(clippy::too_many_arguments)]
pub fn element_force_vol(
    sys: &FeSystem,
    e: usize,
    x: &[[f64; 3]; 8],
    load: &Load,
    lambda: f64,
    vol: &Volumetric,
    f: &mut Vec24,
    k: Option<&mut Mat24>,
) -> Result<Hex8Out, EvalError> {
    let mut k = k;
    let out = hex8(
        &sys.refs[e],
        x,
        &sys.mr[e],
        vol,
        lambda,
        sys.formulation,
        f,
        k.as_deref_mut(),
    )
    .map_err(|_| EvalError::Inverted { element: e })?;
    add_hosted_lines(sys, e, x, load, f, k);
    Ok(out)
}

/// Adds the forces (and with `k` the stiffnesses) of the lines hosted by element `e`.
fn add_hosted_lines(
    sys: &FeSystem,
    e: usize,
    x: &[[f64; 3]; 8],
    load: &Load,
    f: &mut Vec24,
    mut k: Option<&mut Mat24>,
) {
    for &i in &sys.hosted[e] {
        let l = sys.lines[i].length(x);
        let (n, dn) = sys.line_force(i, l, load);
        if n != 0.0 || dn != 0.0 {
            sys.lines[i].add_force(x, n, dn, f, k.as_deref_mut());
        }
    }
}

/// What a sampled element's evaluation gives the reduced sums: Θ, and ∂v/∂x when the
/// tangent is built.
struct ElementOut {
    theta: f64,
    dv: Option<[f64; 24]>,
}

/// [`element_force_vol`] without a tangent in the mixed reduced form (κ = 0, λ = p_e):
/// the element's force at the pressure `p` and its hosted lines'; returns Θ. The kernel
/// sums each Gauss point's two stresses first ([`hex8_force_at_pressure`]): the same
/// force to rounding, without ∂v/∂x (the constraint rows need only Θ).
fn element_force_at_pressure(
    sys: &FeSystem,
    e: usize,
    x: &[[f64; 3]; 8],
    load: &Load,
    p: f64,
    f: &mut Vec24,
) -> Result<f64, EvalError> {
    let theta = hex8_force_at_pressure(&sys.refs[e], x, &sys.mr[e], p, f)
        .map_err(|_| EvalError::Inverted { element: e })?;
    add_hosted_lines(sys, e, x, load, f, None);
    Ok(theta)
}

/// The displacements [V_n | ℓ_n] (q, d) of the sampled nodes' rows into `out`.
fn node_displacements(vnode: MatRef<f64>, q: &[f64], d: f64, out: faer::MatMut<f64>) {
    let k = q.len();
    let mut zq = Mat::<f64>::zeros(k + 1, 1);
    for (j, v) in q.iter().enumerate() {
        zq[(j, 0)] = *v;
    }
    zq[(k, 0)] = d;
    matmul(out, Accum::Replace, vnode, zq.as_ref(), 1.0, Par::Seq);
}

/// Nodal positions of sampled element `e`, its nodes `sn` as rows of the sampled-node
/// displacements `u` ([`node_displacements`]).
fn sample_positions(sys: &FeSystem, e: usize, sn: &[usize; 8], u: &Mat<f64>) -> [[f64; 3]; 8] {
    let h = &sys.mesh.hexes[e];
    std::array::from_fn(|a| {
        let X = sys.mesh.nodes[h.nodes[a]];
        std::array::from_fn(|c| X[c] + u[(3 * sn[a] + c, 0)])
    })
}

/// Dense LU with partial pivoting of a k × k row-major matrix (in place).
fn lu_factor(a: &mut [f64], n: usize, piv: &mut [usize]) -> bool {
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i * n + c].abs().total_cmp(&a[j * n + c].abs()))
            .unwrap_or(c);
        if a[p * n + c] == 0.0 || !a[p * n + c].is_finite() {
            return false;
        }
        piv[c] = p;
        if p != c {
            for j in 0..n {
                a.swap(c * n + j, p * n + j);
            }
        }
        let d = a[c * n + c];
        for i in c + 1..n {
            let m = a[i * n + c] / d;
            a[i * n + c] = m;
            if m != 0.0 {
                for j in c + 1..n {
                    a[i * n + j] -= m * a[c * n + j];
                }
            }
        }
    }
    true
}

fn lu_solve(a: &[f64], n: usize, piv: &[usize], b: &mut [f64]) {
    // The factorisation swapped whole rows (multipliers included): all swaps first.
    for c in 0..n {
        b.swap(c, piv[c]);
    }
    for c in 0..n {
        for i in c + 1..n {
            b[i] -= a[i * n + c] * b[c];
        }
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for j in i + 1..n {
            s -= a[i * n + j] * b[j];
        }
        b[i] = s / a[i * n + i];
    }
}

/// Result of one reduced evaluation.
struct RedEval {
    r: Vec<f64>,
    k: Option<Vec<f64>>,
    /// With the tangent: ∂r/∂d, the coupling to the tendon-end displacement.
    g: Option<Vec<f64>>,
}

/// The reduced muscle. It owns a full [`Muscle`] for the mesh, the materials and the
/// boundary-condition sets (and, in projection mode, the full assembly); the state of
/// that muscle is not used.
pub struct Rom {
    muscle: Muscle,
    basis: Basis,
    samples: Option<Vec<Sample>>,
    /// ECSW: the basis rows of the sampled elements stacked, 24 per sample,
    /// [V_e | ℓ_e] (24·ns × (k + 1)), the right factor of the tangent's projection.
    vstack: Mat<f64>,
    /// Workspace on the same rows: w K_e [V_e | ℓ_e], then the mixed form's columns
    /// w Φp_ej ∂v/∂x (24·ns × (k + 1 + kp)).
    kvstack: Mat<f64>,
    /// ECSW: the basis rows of the sampled elements' nodes, each node once,
    /// [V_n | ℓ_n] (3·nn × (k + 1)): positions and forces go through these (a node is
    /// shared by up to eight sampled elements, so this is a third of the stacked rows).
    vnode: Mat<f64>,
    /// Each sample's eight nodes as rows of `vnode` (node-major, 3 per node).
    sample_nodes: Vec<[usize; 8]>,
    /// Workspaces on the node rows: the displacements [V_n | ℓ_n] (q, d) and Σ w f_e.
    unode: Mat<f64>,
    fnode: Mat<f64>,
    /// ECSW: each element's index among the samples (u32::MAX: not sampled).
    sample_of: Vec<u32>,
    /// Elements whose volume ratio is checked and whose multiplier is updated.
    elems: Vec<usize>,
    /// Lines whose memory and rate are kept.
    lines: Vec<usize>,
    /// The nodes the geometry outputs read (fascicle chains and their aponeurosis
    /// nodes, the central-aponeurosis face lines, the tendon end): the only ones
    /// [`Rom::output_positions`] lifts.
    output_nodes: Vec<usize>,
    /// Active lines outside the sampled elements: not evaluated, but their memories are
    /// kept (set from the lifted state at activation onset) for a take-over by the full
    /// model ([`Rom::lifted_state`]).
    untracked: Vec<usize>,
    tendon_end: Vec<usize>,
    l_ref_mm: f64,
    mq: Vec<f64>,
    mg: Vec<f64>,
    /// ℓ_fᵀ M ℓ_f.
    mll: f64,
    settings: Settings,
    volume_tol: f64,
    /// Augmented-Lagrangian rounds per step on the evaluated elements (default 0: the
    /// volume penalty alone). The reduced space cannot make every element isochoric, so
    /// element-wise updates λ_e += κ(Θ_e − 1) accumulate from step to step: on level 0
    /// the gait cycle's force went to −3200 N with 8 rounds per step, and follows the
    /// full model with none (`examples/rom_study.rs`, docs/rom/).
    pub max_volume_updates: usize,
    /// Whether an interval whose activation jumps takes its first fixed Houbolt step as
    /// two halves, as the full model's (`Simulation::halve_at_jumps`).
    pub halve_at_jumps: bool,
    max_cutbacks: usize,
    integrator: IntegratorKind,
    max_step: f64,
    /// Local error tolerance of the internal steps (mm; `time.tolerance`, 0: fixed steps),
    /// as the full model's: see [`Rom::step_error`].
    step_tol: f64,
    // State.
    q: Vec<f64>,
    /// Mixed form: the pressure coordinates π (p = Φp π).
    pi: Vec<f64>,
    d: f64,
    hist: History,
    memory: Vec<Memory>,
    activation: Vec<f64>,
    theta: Vec<f64>,
    reaction: f64,
    reaction_var: f64,
    /// The data of the last converged internal step (for the error indicator).
    last_step: Option<StepData>,
    bc_mm: f64,
    /// Reuse the last factorised reduced tangent across iterations and steps (Broyden on
    /// the reduced unknowns, the predictor from the kept factorisation) instead of a
    /// fresh tangent at the predictor and at every Newton iteration. The equations and
    /// tolerances are the same; only the path to them differs.
    pub reuse_tangent: bool,
    /// The predictor's residual at the converged state under the new step's data taken
    /// from the residual stored there ([`Rom::residual_from_converged`]: only the lines
    /// and the inertia depend on the step's data) instead of a full evaluation. The same
    /// residual to rounding; with hyper-reduction and a kept factorisation only.
    pub incremental_predictor: bool,
    /// With `reuse_tangent`: a Houbolt step of another length (the error control's, or
    /// a planned sub-step) takes the kept tangent with its inertia term c_acc M_q updated
    /// exactly and its rate terms left at the step it was evaluated for, while that step
    /// is within `UPDATE_DT_RATIO` (2) of it, instead of a fresh tangent. The equations
    /// and tolerances are the same; only the path to them differs.
    pub update_inertia: bool,
    /// The kept factorisation (with `reuse_tangent`): a cache, not part of the state.
    factor: Option<Factor>,
    /// The residual of the last successful evaluation.
    last_r: Vec<f64>,
    /// After a step: the converged (q, π), d and the residual there under the step's
    /// data (`last_step`), for the next step's predictor. Saved with the state, so that a
    /// restored model takes the same predictor.
    converged_r: Option<(Vec<f64>, f64, Vec<f64>)>,
    /// The kept lines' lengths at the last few (q, d) a step asked for (the converged
    /// state and its Houbolt history levels, which recur for three steps): a cache of
    /// [`Rom::line_lengths`] keyed by the exact (q, d), not part of the state.
    length_cache: Vec<(Vec<f64>, Vec<f64>)>,
    /// Reduced iterations and tangents (factorisations) of the last step or
    /// initialisation, the FMU's solver counters.
    step_counts: [u64; 2],
    /// The step the error control proposes for the next internal step (s; 0: none yet).
    /// Part of the state, as the full model's.
    next_step: f64,
    /// The state [`Rom::initialize`] reached last, with what it was reached from (the
    /// MTU length's bits and the public solver switches): initialising again from the same
    /// restores it instead of solving the same equilibrium again (an importer's
    /// `fmi2Reset` and re-initialisation, the paper protocol's isometric runs). A cache,
    /// not part of the state.
    initial: Option<(InitialKey, SavedState)>,
    /// ∂(q, π)/∂d at that equilibrium, once [`Rom::start_moving`] has solved for it.
    initial_rate: Option<Vec<f64>>,
    pub work: RomWork,
    /// The Gram matrix Zᵀ Z of Z = [V | ℓ_f] over the free displacements, (k + 1)²
    /// row-major, for [`Rom::step_error`] in O(k²) rather than O(n k): built on the first
    /// error-controlled step. A cache, not part of the state.
    error_gram: std::cell::OnceCell<Vec<f64>>,
}

/// A factorised reduced tangent, the internal step it was built for (its inertia and
/// rate coefficients depend on it) and the coupling ∂r/∂d at the same point.
#[derive(Clone)]
struct Factor {
    lu: Vec<f64>,
    piv: Vec<usize>,
    g: Vec<f64>,
    dt: Option<f64>,
    /// The matrix before its factorisation and the inertia coefficient c_acc in it (0
    /// without inertia), so that another step length can take it with its inertia term
    /// c_acc M_q exact ([`Factor::for_step`]).
    k: Vec<f64>,
    c: f64,
    /// The step the tangent itself was evaluated for: its rate terms (the fibres'
    /// force–velocity factor, ∝ 1/dt) are that step's.
    built_dt: Option<f64>,
}

impl Factor {
    /// Factorises the reduced tangent `k` (n × n) of a step `dt` with inertia coefficient
    /// `c` and coupling `g`; None if it is singular.
    fn new(k: Vec<f64>, g: Vec<f64>, dt: Option<f64>, c: f64) -> Option<Factor> {
        let n = g.len();
        let mut lu = k.clone();
        let mut piv = vec![0; n];
        lu_factor(&mut lu, n, &mut piv).then_some(Factor {
            lu,
            piv,
            g,
            dt,
            k,
            c,
            built_dt: dt,
        })
    }

    /// This factorisation for a Houbolt step `dt` with inertia coefficient `c`: the
    /// inertia term changed exactly, K + (c − c₀) M_q and g + (c − c₀) m_g on the
    /// displacement rows (`mq` k × k, `mg` k), the rate terms left at the step the tangent
    /// was evaluated for. One dense k × k factorisation, no element kernel; None if the
    /// step is more than `UPDATE_DT_RATIO` from that step, or the matrix is singular.
    fn for_step(&self, dt: f64, c: f64, mq: &[f64], mg: &[f64]) -> Option<Factor> {
        let b = self.built_dt?;
        if dt.max(b) > UPDATE_DT_RATIO * dt.min(b) * (1.0 + 1e-9) {
            return None;
        }
        let n = self.g.len();
        let k = mg.len();
        let dc = c - self.c;
        let mut kmat = self.k.clone();
        let mut g = self.g.clone();
        for i in 0..k {
            for j in 0..k {
                kmat[i * n + j] += dc * mq[i * k + j];
            }
            g[i] += dc * mg[i];
        }
        let mut f = Factor::new(kmat, g, Some(dt), c)?;
        f.built_dt = self.built_dt;
        Some(f)
    }
}

/// What the initial equilibrium of [`Rom::initialize`] depends on besides the model:
/// the MTU length (bits) and the public switches of the solve.
type InitialKey = (u64, bool, bool, usize);

/// The dynamic state: what [`Rom::save_state`] writes and [`Rom::load_state`] reads
/// (there, before it is checked against the model), and a step's restore point.
#[derive(Clone)]
struct SavedState {
    k: usize,
    kp: usize,
    q: Vec<f64>,
    pi: Vec<f64>,
    d: f64,
    bc_mm: f64,
    hist: History,
    memory: Vec<Memory>,
    activation: Vec<f64>,
    theta: Vec<f64>,
    reaction: f64,
    reaction_var: f64,
    lambda: Vec<f64>,
    factor: Option<Factor>,
    step_counts: [u64; 2],
    next_step: f64,
    last_step: Option<StepData>,
    converged_r: Option<(Vec<f64>, f64, Vec<f64>)>,
}

/// Writes a step's data into a state (`Rom::save_state`).
fn write_step(w: &mut Writer, sd: &StepData) {
    w.f64(sd.d);
    w.vec(&sd.load.activation);
    w.u64(sd.load.r0.len() as u64);
    for r0 in &sd.load.r0 {
        w.flag(r0.is_some());
        w.f64(r0.unwrap_or(0.0));
    }
    w.flag(sd.load.rate.is_some());
    if let Some((c, h)) = &sd.load.rate {
        w.f64(*c);
        w.vec(h);
    }
    w.flag(sd.inertia.is_some());
    if let Some((c, hq, hd)) = &sd.inertia {
        w.f64(*c);
        w.vec(hq);
        w.f64(*hd);
    }
    w.flag(sd.dt.is_some());
    w.f64(sd.dt.unwrap_or(0.0));
}

/// Reads what [`write_step`] wrote.
fn read_step(r: &mut codec::Reader) -> Result<StepData, CodecError> {
    let d = r.f64()?;
    let activation = r.vec()?;
    let n = r.u64()? as usize;
    let mut r0 = Vec::with_capacity(n.min(1 << 20));
    for _ in 0..n {
        let some = r.flag()?;
        let v = r.f64()?;
        r0.push(some.then_some(v));
    }
    let rate = if r.flag()? {
        Some((r.f64()?, r.vec()?))
    } else {
        None
    };
    let inertia = if r.flag()? {
        Some((r.f64()?, r.vec()?, r.f64()?))
    } else {
        None
    };
    let some = r.flag()?;
    let dt = r.f64()?;
    Ok(StepData {
        d,
        load: Load {
            activation,
            r0,
            rate,
            inertia: None,
        },
        inertia,
        dt: some.then_some(dt),
    })
}

/// Per-step data of the reduced residual.
#[derive(Clone)]
struct StepData {
    d: f64,
    load: Load,
    /// Houbolt: (c_acc, history part of q̈, of d̈).
    inertia: Option<(f64, Vec<f64>, f64)>,
    /// The internal step (None: static).
    dt: Option<f64>,
}

/// Tendon-end displacement (mm) of the stiffness' central difference along the
/// linearised direction, the full model's (`Muscle::tendon_stiffness_n_per_mm`).
const STIFFNESS_STEP_MM: f64 = 1e-4;

/// The largest ratio of step lengths over which a kept factorisation is reused (a
/// documented choice, measured on the gait cycle with error-controlled steps of 0.01 /
/// 0.03 mm: 427 / 214 factorisations at 1 (none across lengths), 229 / 119 at 1.25, 161 /
/// 84 at 1.5, 131 / 66 at 2.5, the iterations rising 1173 → 2391 and the force the same
/// to 1e-5; wall time best at 1.25 within the machine's noise).
const REUSE_DT_RATIO: f64 = 1.25;

/// The largest ratio between a Houbolt step and the step a kept tangent was evaluated
/// for, over which the tangent is taken with its inertia term updated
/// ([`Factor::for_step`]) instead of evaluated afresh (a documented choice, measured on
/// the gait cycle with error-controlled steps: `docs/rom/README.md`).
const UPDATE_DT_RATIO: f64 = 2.0;

/// Entries of [`Rom::line_lengths_cached`]: the converged state and the three Houbolt
/// history levels.
const LENGTH_CACHE: usize = 4;

/// A step's time and length: finite, and h > 0.
fn check_step(t: f64, h: f64) -> Result<(), ModelError> {
    if t.is_finite() && h.is_finite() && h > 0.0 {
        Ok(())
    } else {
        Err(ModelError::InvalidInput(format!(
            "step t = {t} s, h = {h} s: t must be finite and h finite and > 0"
        )))
    }
}

impl Rom {
    /// A reduced model of `cfg` with `basis`; `sampling` None evaluates the full
    /// assembly (projection only; in the mixed form, every element at weight 1).
    pub fn new(
        cfg: &ModelConfig,
        basis: Basis,
        sampling: Option<&Sampling>,
    ) -> Result<Rom, ModelError> {
        let muscle = Muscle::new(cfg)?;
        let sys = &muscle.simulation().sys;
        let ne = sys.mesh.hexes.len();
        let every;
        let sampling = match sampling {
            None if basis.kp() > 0 => {
                every = Sampling {
                    elements: (0..ne).collect(),
                    weights: vec![1.0; ne],
                };
                Some(&every)
            }
            s => s,
        };
        if basis.pressure.iter().any(|v| v.len() != ne) {
            return Err(ModelError::InvalidParameter(
                "reduced pressure basis does not fit this mesh".into(),
            ));
        }
        let tendon_end = sys
            .mesh
            .node_set("tendon_end")
            .ok_or_else(|| ModelError::InvalidParameter("mesh lacks node set tendon_end".into()))?
            .to_vec();
        let k = basis.k();
        let nf = sys.n_free();
        if basis.lift.len() != 3 * sys.mesh.nodes.len() || basis.modes.iter().any(|v| v.len() != nf)
        {
            return Err(ModelError::InvalidParameter(
                "reduced basis does not fit this mesh".into(),
            ));
        }
        let mf = sys.free_mass();
        let mut mq = vec![0.0; k * k];
        let mut mg = vec![0.0; k];
        let lift_f: Vec<f64> = sys.dofs.free_dofs.iter().map(|&g| basis.lift[g]).collect();
        for i in 0..k {
            let mv: Vec<f64> = basis.modes[i].iter().zip(&mf).map(|(v, m)| v * m).collect();
            for j in 0..=i {
                let m: f64 = mv.iter().zip(&basis.modes[j]).map(|(a, b)| a * b).sum();
                mq[i * k + j] = m;
                mq[j * k + i] = m;
            }
            mg[i] = mv.iter().zip(&lift_f).map(|(a, b)| a * b).sum();
        }
        let mll = (0..nf).map(|a| lift_f[a] * mf[a] * lift_f[a]).sum();
        if let Some(s) = sampling {
            let mut seen = vec![false; ne];
            let ok = s.elements.len() == s.weights.len()
                && s.weights.iter().all(|w| w.is_finite() && *w >= 0.0)
                && s.elements
                    .iter()
                    .all(|&e| e < ne && !std::mem::replace(&mut seen[e], true));
            if !ok {
                return Err(ModelError::InvalidParameter(
                    "reduced sampling does not fit this mesh (elements out of range or \
                     repeated, or weights not finite and non-negative)"
                        .into(),
                ));
            }
        }
        let (samples, elems, lines) = match sampling {
            None => (None, (0..ne).collect(), (0..sys.mesh.lines.len()).collect()),
            Some(s) => {
                let mut samples = Vec::new();
                let mut lines = Vec::new();
                for (&e, &w) in s.elements.iter().zip(&s.weights) {
                    let ed = &sys.elem_dofs[e];
                    let mut ve = vec![0.0; 24 * k];
                    for a in 0..24 {
                        let fi = sys.dofs.free_index[ed[a]];
                        if fi != u32::MAX {
                            for j in 0..k {
                                ve[a * k + j] = basis.modes[j][fi as usize];
                            }
                        }
                    }
                    let tendon_local = (0..8)
                        .filter(|&a| tendon_end.contains(&sys.mesh.hexes[e].nodes[a]))
                        .collect();
                    lines.extend_from_slice(&sys.hosted[e]);
                    samples.push(Sample {
                        e,
                        w,
                        lift: std::array::from_fn(|a| basis.lift[ed[a]]),
                        ve,
                        tendon_local,
                        pe: basis.pressure.iter().map(|v| v[e]).collect(),
                    });
                }
                (Some(samples), s.elements.clone(), lines)
            }
        };
        let kp = basis.kp();
        let ns = samples.as_ref().map_or(0, |v| v.len());
        let mut vstack = Mat::<f64>::zeros(24 * ns, k + 1);
        for (si, s) in samples.iter().flatten().enumerate() {
            for a in 0..24 {
                for j in 0..k {
                    vstack[(24 * si + a, j)] = s.ve[a * k + j];
                }
                vstack[(24 * si + a, k)] = s.lift[a];
            }
        }
        let kvstack = Mat::<f64>::zeros(24 * ns, k + 1 + kp);
        let mut node_index = vec![usize::MAX; sys.mesh.nodes.len()];
        let mut nodes = Vec::new();
        let sample_nodes: Vec<[usize; 8]> = samples
            .iter()
            .flatten()
            .map(|s| {
                std::array::from_fn(|a| {
                    let n = sys.mesh.hexes[s.e].nodes[a];
                    if node_index[n] == usize::MAX {
                        node_index[n] = nodes.len();
                        nodes.push(n);
                    }
                    node_index[n]
                })
            })
            .collect();
        let mut vnode = Mat::<f64>::zeros(3 * nodes.len(), k + 1);
        for (i, &n) in nodes.iter().enumerate() {
            for c in 0..3 {
                let g = 3 * n + c;
                let fi = sys.dofs.free_index[g];
                if fi != u32::MAX {
                    for j in 0..k {
                        vnode[(3 * i + c, j)] = basis.modes[j][fi as usize];
                    }
                }
                vnode[(3 * i + c, k)] = basis.lift[g];
            }
        }
        let (unode, fnode) = (
            Mat::<f64>::zeros(3 * nodes.len(), 1),
            Mat::<f64>::zeros(3 * nodes.len(), 1),
        );
        let mut sample_of = vec![u32::MAX; ne];
        for (si, s) in samples.iter().flatten().enumerate() {
            sample_of[s.e] = si as u32;
        }
        let nl = sys.mesh.lines.len();
        let c = muscle.config();
        let settings = Settings {
            abs_tol: c.solver.reduced_abs_tol,
            rel_tol: c.solver.rel_tol,
            du_tol: c.solver.du_tol,
            max_iterations: c.solver.max_iterations,
            // From the consistent predictor a full first step can overshoot into a
            // locked region of the reduced space; a monotone search is safer here.
            full_first_step: false,
            monotone: true,
            // The reduced model's studies were measured with the search on ‖R‖; the
            // potential's (the full model's on Houbolt steps) is not measured here yet.
            energy_line_search: false,
            ..Settings::default()
        };
        let (volume_tol, max_cutbacks) = (c.solver.volume_tol, c.solver.max_cutbacks);
        let (integrator, max_step) = (c.time.integrator, c.time.max_step);
        let l_ref_mm = muscle.reference_length() * 1e3;
        let untracked = {
            let all = &muscle.simulation().sys.mesh.lines;
            let mut tracked = vec![false; all.len()];
            for &i in &lines {
                tracked[i] = true;
            }
            (0..all.len())
                .filter(|&i| !tracked[i] && matches!(all[i].kind, LineKind::Active { .. }))
                .collect()
        };
        let output_nodes = {
            let mesh = &muscle.simulation().sys.mesh;
            let (apo, end) = muscle.series_nodes();
            let mut n: Vec<usize> = mesh
                .chains
                .iter()
                .flat_map(|c| c.nodes.iter().chain(&c.apo_nodes))
                .chain(apo.iter().flatten())
                .chain(end)
                .copied()
                .collect();
            n.sort_unstable();
            n.dedup();
            n
        };
        Ok(Rom {
            output_nodes,
            basis,
            samples,
            vstack,
            kvstack,
            vnode,
            sample_nodes,
            unode,
            fnode,
            sample_of,
            elems,
            lines,
            untracked,
            tendon_end,
            l_ref_mm,
            mq,
            mg,
            mll,
            error_gram: std::cell::OnceCell::new(),
            settings,
            volume_tol,
            max_volume_updates: 0,
            halve_at_jumps: true,
            max_cutbacks,
            integrator,
            max_step,
            step_tol: c.time.tolerance,
            q: vec![0.0; k],
            pi: vec![0.0; kp],
            d: 0.0,
            hist: History::at_rest(&vec![0.0; k + 1], max_step),
            memory: vec![Memory::default(); nl],
            activation: vec![0.0; nl],
            theta: vec![1.0; ne],
            reaction: 0.0,
            reaction_var: 0.0,
            last_step: None,
            bc_mm: 0.0,
            reuse_tangent: true,
            update_inertia: true,
            incremental_predictor: true,
            factor: None,
            last_r: Vec::new(),
            converged_r: None,
            length_cache: Vec::new(),
            step_counts: [0; 2],
            next_step: 0.0,
            initial: None,
            initial_rate: None,
            work: RomWork::default(),
            muscle,
        })
    }

    pub fn basis(&self) -> &Basis {
        &self.basis
    }
    /// Number of evaluated elements (all in projection mode).
    pub fn sampled_elements(&self) -> usize {
        self.elems.len()
    }
    pub fn system(&self) -> &FeSystem {
        &self.muscle.simulation().sys
    }
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// All dofs u = ℓ d + V q.
    pub fn full_u(&self, q: &[f64], d: f64) -> Vec<f64> {
        let sys = self.system();
        // V q over the free dofs in contiguous passes, then one scatter.
        let mut vq = vec![0.0; sys.dofs.free_dofs.len()];
        for (v, &c) in self.basis.modes.iter().zip(q) {
            if c != 0.0 {
                for (a, b) in vq.iter_mut().zip(v) {
                    *a += c * b;
                }
            }
        }
        let mut u: Vec<f64> = self.basis.lift.iter().map(|l| l * d).collect();
        for (&g, a) in sys.dofs.free_dofs.iter().zip(&vq) {
            u[g] += a;
        }
        u
    }

    /// Nodal positions of element `e` at (q, d), from the basis rows of its dofs.
    fn element_x(&self, e: usize, q: &[f64], d: f64) -> [[f64; 3]; 8] {
        let sys = self.system();
        let ed = &sys.elem_dofs[e];
        let h = &sys.mesh.hexes[e];
        std::array::from_fn(|a| {
            let X = sys.mesh.nodes[h.nodes[a]];
            std::array::from_fn(|c| {
                let g = ed[3 * a + c];
                let mut v = X[c] + self.basis.lift[g] * d;
                let fi = sys.dofs.free_index[g];
                if fi != u32::MAX {
                    for (j, m) in self.basis.modes.iter().enumerate() {
                        v += m[fi as usize] * q[j];
                    }
                }
                v
            })
        })
    }

    /// Lengths of the kept lines at (q, d), indexed by line (0 on the others). With
    /// ECSW the sampled elements' positions come from one product over the stacked rows.
    fn line_lengths(&self, q: &[f64], d: f64) -> Vec<f64> {
        let sys = self.system();
        let mut out = vec![0.0; sys.mesh.lines.len()];
        if self.samples.is_none() {
            for &i in &self.lines {
                out[i] = self.line_length(i, q, d);
            }
            return out;
        }
        let mut u = Mat::<f64>::zeros(self.vnode.nrows(), 1);
        node_displacements(self.vnode.as_ref(), q, d, u.as_mut());
        for &i in &self.lines {
            let host = sys.mesh.lines[i].host;
            let sn = self.sample_nodes[self.sample_of[host] as usize];
            let x = sample_positions(sys, host, &sn, &u);
            out[i] = sys.lines[i].length(&x);
        }
        out
    }

    /// [`Rom::line_lengths`] through `length_cache`: the same numbers, computed once for
    /// each (q, d) while it is among the last [`LENGTH_CACHE`] asked for.
    fn line_lengths_cached(&mut self, q: &[f64], d: f64) -> Vec<f64> {
        let hit = self
            .length_cache
            .iter()
            .position(|(z, _)| z[..z.len() - 1] == *q && z[z.len() - 1] == d);
        if let Some(i) = hit {
            return self.length_cache[i].1.clone();
        }
        let l = self.line_lengths(q, d);
        if self.length_cache.len() == LENGTH_CACHE {
            self.length_cache.remove(0);
        }
        let mut z = q.to_vec();
        z.push(d);
        self.length_cache.push((z, l.clone()));
        l
    }

    fn line_length(&self, i: usize, q: &[f64], d: f64) -> f64 {
        let sys = self.system();
        let host = sys.mesh.lines[i].host;
        sys.lines[i].length(&self.element_x(host, q, d))
    }

    /// Reduced residual (and tangent, row-major k × k) at q for one step's data.
    fn evaluate(&mut self, q: &[f64], sd: &StepData, tangent: bool) -> Result<RedEval, EvalError> {
        self.work.evaluations += 1;
        self.work.tangents += usize::from(tangent);
        let k = self.basis.k();
        let n = k + self.basis.kp();
        let mut r = vec![0.0; n];
        let mut kq = if tangent {
            Some(vec![0.0; n * n])
        } else {
            None
        };
        let mut g = if tangent { Some(vec![0.0; n]) } else { None };
        let reaction: f64;
        let reaction_var: f64;
        match self.samples.take() {
            None => {
                let u = self.full_u(q, sd.d);
                let mut load = sd.load.clone();
                if let Some((c, hq, hd)) = &sd.inertia {
                    load.inertia = Some((*c, self.full_u(hq, *hd)));
                }
                let tendon_end = self.tendon_end.clone();
                let sim = self.muscle.simulation_mut();
                let sys = &mut sim.sys;
                let nf = sys.n_free();
                let mut rf = vec![0.0; nf];
                let presc: Vec<f64> = self
                    .basis
                    .lift
                    .iter()
                    .enumerate()
                    .map(|(i, l)| {
                        if sys.dofs.free_index[i] == u32::MAX {
                            *l
                        } else {
                            0.0
                        }
                    })
                    .collect();
                sys.evaluate(&u, &load, &mut rf, tangent, tangent.then_some(&presc[..]))
                    .map_err(|e| match e {
                        crate::assembly::AssemblyError::Inverted { element } => {
                            EvalError::Inverted { element }
                        }
                        crate::assembly::AssemblyError::NonFinite => EvalError::NonFinite,
                    })?;
                reaction = sys.reaction(&tendon_end, [1.0, 0.0, 0.0]);
                // ℓᵀ(f + M ü) = ℓ_pᵀ f_p + ℓ_fᵀ r_f.
                reaction_var = reaction
                    + sys
                        .dofs
                        .free_dofs
                        .iter()
                        .zip(&rf)
                        .map(|(&d, v)| self.basis.lift[d] * v)
                        .sum::<f64>();
                for (t, s) in self.theta.iter_mut().zip(&sys.elem_state) {
                    *t = s.theta;
                }
                let modes = &self.basis.modes;
                for (j, v) in modes.iter().enumerate() {
                    r[j] = v.iter().zip(&rf).map(|(a, b)| a * b).sum();
                }
                if let (Some(kq), Some(g)) = (kq.as_mut(), g.as_mut()) {
                    // K V from the lower triangle (symmetric), then Vᵀ (K V); the
                    // coupling Vᵀ (K_ff ℓ_f + K_fp ℓ_p) in the same pass (column k).
                    let p = &sys.pattern;
                    let vals = &sys.values;
                    let lift_f: Vec<f64> = sys
                        .dofs
                        .free_dofs
                        .iter()
                        .map(|&d| self.basis.lift[d])
                        .collect();
                    let mut kv = vec![vec![0.0; nf]; k + 1];
                    kv[k].clone_from(&sys.kfp_du);
                    for c in 0..nf {
                        for s in p.col_ptr[c]..p.col_ptr[c + 1] {
                            let row = p.row_idx[s];
                            let a = vals[s];
                            for j in 0..k {
                                kv[j][row] += a * modes[j][c];
                                if row != c {
                                    kv[j][c] += a * modes[j][row];
                                }
                            }
                            kv[k][row] += a * lift_f[c];
                            if row != c {
                                kv[k][c] += a * lift_f[row];
                            }
                        }
                    }
                    for i in 0..k {
                        g[i] = modes[i].iter().zip(&kv[k]).map(|(a, b)| a * b).sum();
                    }
                    for i in 0..k {
                        for j in 0..k {
                            kq[i * k + j] = modes[i].iter().zip(&kv[j]).map(|(a, b)| a * b).sum();
                        }
                    }
                }
            }
            Some(samples) => {
                let res = self.evaluate_sampled(
                    &samples,
                    q,
                    sd,
                    &mut r,
                    kq.as_deref_mut(),
                    g.as_deref_mut(),
                );
                self.samples = Some(samples);
                let (re, rv) = res?;
                reaction = re;
                let mut var = rv;
                if let Some((c, hq, hd)) = &sd.inertia {
                    var += self.mll * (c * sd.d + hd);
                    for j in 0..k {
                        var += self.mg[j] * (c * q[j] + hq[j]);
                    }
                    for i in 0..k {
                        r[i] += self.inertia_row(i, q, sd.d, (*c, hq, *hd));
                        if let Some(kq) = kq.as_mut() {
                            for j in 0..k {
                                kq[i * n + j] += c * self.mq[i * k + j];
                            }
                        }
                        if let Some(g) = g.as_mut() {
                            g[i] += c * self.mg[i];
                        }
                    }
                }
                reaction_var = var;
            }
        }
        if r.iter().any(|v| !v.is_finite()) {
            return Err(EvalError::NonFinite);
        }
        self.reaction = reaction;
        self.reaction_var = reaction_var;
        self.last_r.clone_from(&r);
        Ok(RedEval { r, k: kq, g })
    }

    /// ECSW sums over the sampled elements; returns the tendon-end reaction and the
    /// weighted Σ_e w_e ℓ_eᵀ f_e (the element part of the variational reaction). `z` is q, or
    /// (q, π) in the mixed form, where each element is evaluated with κ = 0 and λ = p_e =
    /// Φp_e π (the isochoric part plus p_e ∂v/∂x) and the constraint rows are
    /// Σ_e w_e Φp_ej [(v_e − V_e) − V_e p_e/κ_e] (perturbed Lagrangian: the saddle-point
    /// block stays symmetric and the pressure block −Σ w Φp Φpᵀ V/κ nonsingular).
    fn evaluate_sampled(
        &mut self,
        samples: &[Sample],
        z: &[f64],
        sd: &StepData,
        r: &mut [f64],
        mut kq: Option<&mut [f64]>,
        mut g: Option<&mut [f64]>,
    ) -> Result<(f64, f64), EvalError> {
        let k = self.basis.k();
        let kp = self.basis.kp();
        let n = k + kp;
        let (q, pi) = z.split_at(k);
        let sys = &self.muscle.simulation().sys;
        let mut f = Vec24::zeros();
        let mut ke = Mat24::zeros();
        let mut reaction = 0.0;
        let mut var = 0.0;
        let free_vol = Volumetric { kappa: 0.0 };
        let want_k = kq.is_some();
        let nr = 24 * samples.len();
        // The sampled elements' displacements [V_e | ℓ_e] (q, d) in one product.
        node_displacements(self.vnode.as_ref(), q, sd.d, self.unode.as_mut());
        self.fnode.fill(0.0);
        for (si, s) in samples.iter().enumerate() {
            let e = s.e;
            let rows = 24 * si;
            let sn = self.sample_nodes[si];
            let x = sample_positions(sys, e, &sn, &self.unode);
            let (lambda, vol) = if kp > 0 {
                (s.pe.iter().zip(pi).map(|(a, b)| a * b).sum(), &free_vol)
            } else {
                (sys.lambda[e], &sys.vol[e])
            };
            // The mixed form's residual alone needs the force and Θ only.
            let out = if kp > 0 && !want_k {
                let theta = element_force_at_pressure(sys, e, &x, &sd.load, lambda, &mut f)?;
                ElementOut { theta, dv: None }
            } else {
                let o = element_force_vol(
                    sys,
                    e,
                    &x,
                    &sd.load,
                    lambda,
                    vol,
                    &mut f,
                    if want_k { Some(&mut ke) } else { None },
                )?;
                ElementOut {
                    theta: o.theta,
                    dv: Some(o.dv),
                }
            };
            self.theta[e] = out.theta;
            for &a in &s.tendon_local {
                reaction += f[3 * a];
            }
            for a in 0..8 {
                for c in 0..3 {
                    self.fnode[(3 * sn[a] + c, 0)] += s.w * f[3 * a + c];
                }
            }
            if kp > 0 {
                // Constraint rows and, with the tangent, the pressure block and the
                // columns w Φp_ej ∂v/∂x whose projection Vᵀ(…) is the coupling block.
                let ve_ref = sys.refs[e].volume;
                let kappa = sys.vol[e].kappa;
                let c = ve_ref * (out.theta - 1.0) - ve_ref * lambda / kappa;
                for j in 0..kp {
                    r[k + j] += s.w * s.pe[j] * c;
                }
                if let (Some(kq), Some(dv)) = (kq.as_deref_mut(), out.dv.as_ref()) {
                    let bl: f64 = (0..24).map(|a| dv[a] * s.lift[a]).sum();
                    for j in 0..kp {
                        let c = s.w * s.pe[j];
                        for a in 0..24 {
                            self.kvstack[(rows + a, k + 1 + j)] = c * dv[a];
                        }
                        for l in 0..kp {
                            kq[(k + j) * n + k + l] -= c * s.pe[l] * ve_ref / kappa;
                        }
                        if let Some(g) = g.as_deref_mut() {
                            g[k + j] += c * bl;
                        }
                    }
                }
            }
            if want_k {
                // The element's rows of w K_e [V_e | ℓ_e]; projected below in one product.
                let kem = MatRef::from_column_major_slice(ke.as_slice(), 24, 24);
                matmul(
                    self.kvstack.as_mut().submatrix_mut(rows, 0, 24, k + 1),
                    Accum::Replace,
                    kem,
                    self.vstack.as_ref().submatrix(rows, 0, 24, k + 1),
                    s.w,
                    Par::Seq,
                );
            }
        }
        // [V_n | ℓ_n]ᵀ (Σ w f) over the node rows: the reduced force Σ w V_eᵀ f_e and
        // the element part of the variational reaction Σ w ℓ_eᵀ f_e.
        let t = self.project_fnode();
        for j in 0..k {
            r[j] += t[(j, 0)];
        }
        var += t[(k, 0)];
        if let Some(kq) = kq {
            // [V_s]ᵀ [w K_e [V_e | ℓ_e] | w Φp ∂v/∂x] over the stacked sample rows: the
            // displacement block Σ w V_eᵀ K_e V_e, the coupling to the tendon end
            // Σ w V_eᵀ K_e ℓ_e and the displacement–pressure block, in one product.
            let mut t = Mat::<f64>::zeros(k, k + 1 + kp);
            matmul(
                t.as_mut(),
                Accum::Replace,
                self.vstack.as_ref().submatrix(0, 0, nr, k).transpose(),
                self.kvstack.as_ref().submatrix(0, 0, nr, k + 1 + kp),
                1.0,
                Par::Seq,
            );
            for i in 0..k {
                for j in 0..k {
                    kq[i * n + j] += t[(i, j)];
                }
                for j in 0..kp {
                    let v = t[(i, k + 1 + j)];
                    kq[i * n + k + j] += v;
                    kq[(k + j) * n + i] += v;
                }
            }
            if let Some(g) = g {
                for i in 0..k {
                    g[i] += t[(i, k)];
                }
            }
        }
        Ok((reaction, var))
    }

    /// [V_n | ℓ_n]ᵀ over the sampled nodes' forces `fnode`: the reduced force (rows 0..k)
    /// and the tendon end's (row k).
    fn project_fnode(&self) -> Mat<f64> {
        let mut t = Mat::<f64>::zeros(self.basis.k() + 1, 1);
        matmul(
            t.as_mut(),
            Accum::Replace,
            self.vnode.as_ref().transpose(),
            self.fnode.as_ref(),
            1.0,
            Par::Seq,
        );
        t
    }

    /// The reduced residual at the converged state (z, d) under the step data `new`, from
    /// the residual `r_old` stored there under `old`. Only the lines' forces and the
    /// inertia depend on the step data; the elements' isochoric and pressure terms and
    /// the constraint rows are those of the same state. So
    /// `r_new = r_old + Σ_e w_e V_eᵀ (f_lines(new) − f_lines(old)) + M_r-terms(new − old)`:
    /// one pass over the sampled elements' lines, no element kernel.
    fn residual_from_converged(
        &mut self,
        samples: &[Sample],
        z: &[f64],
        d: f64,
        r_old: &[f64],
        old: &StepData,
        new: &StepData,
    ) -> Vec<f64> {
        let k = self.basis.k();
        let q = &z[..k];
        let sys = &self.muscle.simulation().sys;
        node_displacements(self.vnode.as_ref(), q, d, self.unode.as_mut());
        self.fnode.fill(0.0);
        let mut f = Vec24::zeros();
        for (si, s) in samples.iter().enumerate() {
            let hosted = &sys.hosted[s.e];
            if hosted.is_empty() {
                continue;
            }
            let sn = self.sample_nodes[si];
            let x = sample_positions(sys, s.e, &sn, &self.unode);
            f.fill(0.0);
            let mut changed = false;
            for &i in hosted {
                let l = sys.lines[i].length(&x);
                let (n_new, _) = sys.line_force(i, l, &new.load);
                let (n_old, _) = sys.line_force(i, l, &old.load);
                if n_new != n_old {
                    // The line's force is n ∂l/∂x: linear in n.
                    sys.lines[i].add_force(&x, n_new - n_old, 0.0, &mut f, None);
                    changed = true;
                }
            }
            if changed {
                for a in 0..8 {
                    for c in 0..3 {
                        self.fnode[(3 * sn[a] + c, 0)] += s.w * f[3 * a + c];
                    }
                }
            }
        }
        let t = self.project_fnode();
        let mut r = r_old.to_vec();
        for j in 0..k {
            r[j] += t[(j, 0)];
        }
        for (sd, sign) in [(new, 1.0), (old, -1.0)] {
            if let Some((c, hq, hd)) = &sd.inertia {
                for (i, ri) in r.iter_mut().enumerate().take(k) {
                    *ri += sign * self.inertia_row(i, q, d, (*c, hq, *hd));
                }
            }
        }
        r
    }

    /// Row i of the reduced inertia force [Vᵀ M V | Vᵀ M ℓ] (c (q, d) + (h_q, h_d)) of a
    /// Houbolt step's data (c, h_q, h_d).
    fn inertia_row(&self, i: usize, q: &[f64], d: f64, (c, hq, hd): (f64, &[f64], f64)) -> f64 {
        let k = self.basis.k();
        let mut s = self.mg[i] * (c * d + hd);
        for j in 0..k {
            s += self.mq[i * k + j] * (c * q[j] + hq[j]);
        }
        s
    }

    /// Reduced residual and tangent at (q, d) under a static load built from the given
    /// per-line activation, the memories of active lines set at their ratios at
    /// (`q_memory`, d): for tests of the derivative and of the reduced assembly. Returns
    /// (r, the tangent, the tendon-force output [`Rom::tendon_force`] at that state).
    pub fn residual_and_tangent(
        &mut self,
        q: &[f64],
        d: f64,
        act: &[f64],
        q_memory: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>, f64), EvalError> {
        let r0 = (0..act.len())
            .map(|i| {
                let sys = self.system();
                match sys.mesh.lines[i].kind {
                    LineKind::Active { l_opt, .. } if act[i] > 0.0 => {
                        Some(self.line_length(i, q_memory, d) / l_opt)
                    }
                    _ => None,
                }
            })
            .collect();
        let sd = StepData {
            d,
            load: Load {
                activation: act.to_vec(),
                r0,
                rate: None,
                inertia: None,
            },
            inertia: None,
            dt: None,
        };
        let e = self.evaluate(q, &sd, true)?;
        Ok((e.r, e.k.unwrap_or_default(), self.reaction_var))
    }

    /// Reduced internal force Vᵀ f(ℓ d + V q) under `load` (no inertia) at the current
    /// multipliers: the quantity ECSW approximates.
    pub fn reduced_internal_force(
        &mut self,
        q: &[f64],
        d: f64,
        load: &Load,
    ) -> Result<Vec<f64>, EvalError> {
        let sd = StepData {
            d,
            load: Load {
                inertia: None,
                ..load.clone()
            },
            inertia: None,
            dt: None,
        };
        Ok(self.evaluate(q, &sd, false)?.r)
    }

    /// [`Rom::step_internal`] as an attempt of a sub-step: when a failure would be
    /// retried shorter (`retried`), a solve whose ‖R‖ is still above its start after
    /// 4 iterations is given up, as on the full model
    /// ([`crate::simulation::retried_shorter`]), so that both take the same sub-steps.
    fn attempt(
        &mut self,
        d: f64,
        act: &[f64],
        dt: Option<f64>,
        retried: bool,
    ) -> Result<(), String> {
        let keep = (self.settings.diverged_after, self.settings.diverged_gain);
        if retried {
            crate::simulation::retried_shorter(
                &mut self.settings,
                crate::simulation::DIVERGED_AFTER,
            );
        }
        let r = self.step_internal(d, act, dt);
        (self.settings.diverged_after, self.settings.diverged_gain) = keep;
        r
    }

    /// One internal step to tendon-end displacement `d` with per-line activation `act`;
    /// `dt` None is a static step. On error the state is unchanged.
    fn step_internal(&mut self, d: f64, act: &[f64], dt: Option<f64>) -> Result<(), String> {
        let k = self.basis.k();
        let n = k + self.basis.kp();
        let old_mem = self.memory.clone();
        let old_hist = self.hist.clone();
        let old_lambda: Vec<f64> = self.system().lambda.clone();
        let (q0, d0) = (self.q.clone(), self.d);
        let pi0 = self.pi.clone();
        let z0: Vec<f64> = q0.iter().chain(&pi0).copied().collect();
        let nl = self.memory.len();
        let len0 = self.line_lengths_cached(&q0, d0);
        for &i in &self.lines.clone() {
            if let LineKind::Active { l_opt, .. } = self.system().mesh.lines[i].kind {
                self.memory[i].update(act[i], len0[i] / l_opt);
            }
        }
        for j in 0..self.untracked.len() {
            let i = self.untracked[j];
            if let LineKind::Active { l_opt, .. } = self.system().mesh.lines[i].kind {
                if act[i] > 0.0 && self.memory[i].r0().is_none() {
                    let r = self.line_length(i, &q0, d0) / l_opt;
                    self.memory[i].update(act[i], r);
                } else if act[i] <= 0.0 {
                    self.memory[i] = Memory::default();
                }
            }
        }
        let mut load = Load {
            activation: act.to_vec(),
            r0: self.memory.iter().map(|m| m.r0()).collect(),
            rate: None,
            inertia: None,
        };
        let mut inertia = None;
        match (dt, self.integrator) {
            (None, _) => {}
            (Some(dt), IntegratorKind::QuasiStatic) => {
                // The history is kept for the error control's predictor only and follows
                // the step as Houbolt's does (a no-op on fixed steps).
                self.hist.resample(dt);
                let mut hist = vec![0.0; nl];
                for &i in &self.lines {
                    hist[i] = -len0[i] / dt;
                }
                load.rate = Some((1.0 / dt, hist));
            }
            (Some(dt), IntegratorKind::Houbolt) => {
                self.hist.resample(dt);
                let lv: Vec<(Vec<f64>, f64)> = (0..3)
                    .map(|l| {
                        let z = &self.hist.levels[l];
                        (z[..k].to_vec(), z[k])
                    })
                    .collect();
                let mut hist = vec![0.0; nl];
                let ll: Vec<Vec<f64>> = lv
                    .iter()
                    .map(|(q, d)| self.line_lengths_cached(q, *d))
                    .collect();
                for &i in &self.lines {
                    hist[i] = Houbolt::vel_hist_of([ll[0][i], ll[1][i], ll[2][i]], dt);
                }
                load.rate = Some((Houbolt::vel_coef(dt), hist));
                let hz: Vec<f64> = (0..=k).map(|j| Houbolt::acc_hist(&self.hist, j)).collect();
                inertia = Some((Houbolt::acc_coef(dt), hz[..k].to_vec(), hz[k]));
            }
        }
        // Consistent predictor: the linearisation at the converged state under the new
        // load, q += −K⁻¹ (r(q_n, d_n) + ∂r/∂d Δd).
        let pred = StepData {
            d: d0,
            load: load.clone(),
            inertia: inertia.clone(),
            dt,
        };
        // A factorisation is kept for steps of about the same length: its inertia and rate
        // coefficients go with 1/dt² and 1/dt, and the chord and Broyden iterations on it
        // converge on the true residual while the step changes by at most
        // `REUSE_DT_RATIO` (the error control changes it a little at every step; a
        // cut-back, a halving, always refactorises). Fixed steps differ by rounding only
        // (planned sub-steps are differences of their sums).
        let ratio = REUSE_DT_RATIO;
        let same = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => a.max(b) <= ratio * a.min(b) * (1.0 + 1e-9),
            (None, None) => true,
            _ => false,
        };
        if let Some(f) = self.factor.as_ref().filter(|f| !same(f.dt, dt)) {
            // A Houbolt step of another length takes the kept tangent with its inertia
            // term updated (no element kernel), while the step stays within
            // `UPDATE_DT_RATIO` of the one it was evaluated for; else a fresh tangent.
            self.factor = match (dt, &inertia) {
                (Some(dt), Some((c, _, _))) if self.reuse_tangent && self.update_inertia => {
                    f.for_step(dt, *c, &self.mq, &self.mg)
                }
                _ => None,
            };
            self.work.updated_tangents += usize::from(self.factor.is_some());
        }
        if d != d0 {
            // With `reuse_tangent` and a kept factorisation for this step length, the
            // predictor is a chord step on it: one residual, no tangent.
            let kept = if self.reuse_tangent {
                self.factor.clone()
            } else {
                None
            };
            let want = kept.is_none();
            // The residual at the converged state under the new data: from the one stored
            // there when that is this state's (no element kernel), else evaluated.
            let stored = self.incremental_predictor
                && !want
                && self.samples.is_some()
                && self.last_step.is_some()
                && matches!(&self.converged_r, Some((zc, dc, _)) if *zc == z0 && *dc == d0);
            let pre = if stored {
                let samples = self.samples.take().unwrap_or_default();
                let (zc, dc, r_old) = self.converged_r.take().unwrap_or_default();
                let old = self.last_step.take();
                let r = old
                    .as_ref()
                    .map(|old| self.residual_from_converged(&samples, &z0, d0, &r_old, old, &pred));
                self.samples = Some(samples);
                self.converged_r = Some((zc, dc, r_old));
                self.last_step = old;
                self.work.line_passes += 1;
                r.map(|r| (r, None, None))
            } else {
                self.evaluate(&z0, &pred, want)
                    .ok()
                    .map(|e| (e.r, e.k, e.g))
            };
            if let Some((r_pred, kmat, gvec)) = pre {
                let f = match kept {
                    Some(f) => Some(f),
                    None => {
                        let c = inertia.as_ref().map_or(0.0, |x| x.0);
                        let (kmat, g) = (kmat.unwrap_or_default(), gvec.unwrap_or_default());
                        debug_assert_eq!(kmat.len(), n * n);
                        Factor::new(kmat, g, dt, c)
                    }
                };
                if let Some(f) = f {
                    let mut dq: Vec<f64> =
                        (0..n).map(|i| -(r_pred[i] + f.g[i] * (d - d0))).collect();
                    lu_solve(&f.lu, n, &f.piv, &mut dq);
                    if dq.iter().all(|v| v.is_finite()) {
                        for (a, b) in self.q.iter_mut().chain(self.pi.iter_mut()).zip(&dq) {
                            *a += b;
                        }
                    }
                    if self.reuse_tangent {
                        self.factor = Some(f);
                    }
                }
            }
        }
        let sd = StepData {
            d,
            load,
            inertia,
            dt,
        };
        let res = self.solve(&sd);
        match res {
            Ok(mut q) => {
                self.pi = q.split_off(k);
                let mut z = q.clone();
                z.push(d);
                if dt.is_some() {
                    self.hist.push(&z);
                } else {
                    self.hist = History::at_rest(&z, self.hist.dt);
                }
                self.q = q;
                self.d = d;
                self.activation = act.to_vec();
                self.work.steps += 1;
                self.last_step = Some(sd);
                // The solver ended on an evaluation at the converged state.
                let mut zc = self.q.clone();
                zc.extend_from_slice(&self.pi);
                self.converged_r = Some((zc, d, self.last_r.clone()));
                Ok(())
            }
            Err(e) => {
                self.factor = None;
                self.q = q0;
                self.pi = pi0;
                self.memory = old_mem;
                self.hist = old_hist;
                self.muscle.simulation_mut().sys.lambda = old_lambda;
                Err(e)
            }
        }
    }

    /// Newton on q with augmented-Lagrangian volume updates on the evaluated elements, or
    /// on (q, π) in the mixed form (no updates); returns q, or q followed by π.
    fn solve(&mut self, sd: &StepData) -> Result<Vec<f64>, String> {
        let mut q: Vec<f64> = self.q.iter().chain(&self.pi).copied().collect();
        let settings = self.settings.clone();
        let rounds = if self.basis.kp() > 0 {
            0
        } else {
            self.max_volume_updates
        };
        for round in 0..=rounds {
            let reuse = self.reuse_tangent;
            let kept = reuse && self.factor.is_some();
            let mut p = RedProblem { rom: self, sd };
            let stats = if reuse {
                nonlinear::broyden(&mut p, &mut q, &settings, kept)
            } else {
                nonlinear::newton(&mut p, &mut q, &settings)
            }
            .map_err(|e| e.to_string())?;
            self.work.iterations += stats.iterations;
            // The solver ends on an evaluation at q, so θ and the reaction are those of q.
            let max_err = self
                .elems
                .iter()
                .fold(0.0f64, |m, &e| m.max((self.theta[e] - 1.0).abs()));
            if max_err <= self.volume_tol || round == rounds {
                break;
            }
            let elems = self.elems.clone();
            let theta = self.theta.clone();
            let sys = &mut self.muscle.simulation_mut().sys;
            for &e in &elems {
                sys.lambda[e] += sys.vol[e].kappa * (theta[e] - 1.0);
            }
        }
        // No evaluation here: `newton` and `broyden` end on an evaluation at the q they
        // return (the line search re-evaluates when the accepted point is not its last
        // trial), so θ, the reaction and its variational form are already those of q.
        Ok(q)
    }

    /// Per-line activation of the inputs (activation × the fibre's compartment drive).
    fn line_activation(&self, u: &Inputs) -> Vec<f64> {
        self.system()
            .mesh
            .lines
            .iter()
            .map(|l| match l.kind {
                LineKind::Active { compartment, .. } => {
                    u.activation * u.drives.get(compartment).copied().unwrap_or(1.0)
                }
                LineKind::Tendon { .. } => 0.0,
            })
            .collect()
    }

    /// Passive static equilibrium at `u.mtu_length` from the reference state in
    /// increments of at most 2 mm (as [`Muscle::initialize`]); time reset.
    pub fn initialize(&mut self, u: &Inputs) -> Result<(), ModelError> {
        self.muscle.check_inputs(u)?;
        // The equilibrium depends on the MTU length alone (passive, memories cleared, at
        // rest): the one reached last at this length is the one a solve would reach again.
        let key = (
            u.mtu_length.to_bits(),
            self.reuse_tangent,
            self.incremental_predictor,
            self.max_volume_updates,
        );
        if let Some((k, st)) = &self.initial {
            if *k == key {
                let st = st.clone();
                self.restore(st);
                self.start_moving(u.mtu_velocity * 1e3);
                return Ok(());
            }
        }
        self.factor = None;
        self.next_step = 0.0;
        let work0 = (self.work.iterations, self.work.tangents);
        let k = self.basis.k();
        self.q = vec![0.0; k];
        self.pi = vec![0.0; self.basis.kp()];
        self.d = 0.0;
        self.converged_r = None;
        self.memory.iter_mut().for_each(|m| *m = Memory::default());
        self.muscle
            .simulation_mut()
            .sys
            .lambda
            .iter_mut()
            .for_each(|l| *l = 0.0);
        self.hist = History::at_rest(&vec![0.0; k + 1], self.max_step);
        let target = u.mtu_length * 1e3 - self.l_ref_mm;
        let n = (target.abs() / 2.0).ceil().max(1.0) as usize;
        let zero = vec![0.0; self.memory.len()];
        // As the full model's: at least the default iteration limit, so that settings
        // meant to make steps cheap cannot make the model impossible to initialise.
        let kept = self.settings.max_iterations;
        let least = crate::params::NonlinearSolver::default().max_iterations;
        self.settings.max_iterations = kept.max(least);
        let solved = (1..=n).try_for_each(|s| {
            self.step_internal(target * s as f64 / n as f64, &zero, None)
                .map_err(|e| ModelError::NotConverged(format!("reduced initial equilibrium: {e}")))
        });
        self.settings.max_iterations = kept;
        solved?;
        let mut z = self.q.clone();
        z.push(self.d);
        self.hist = History::at_rest(&z, self.max_step);
        self.activation = zero;
        self.bc_mm = target;
        self.step_counts = self.counts_since(work0);
        self.initial = Some((key, self.snapshot()));
        self.initial_rate = None;
        self.start_moving(u.mtu_velocity * 1e3);
        Ok(())
    }

    /// The Houbolt history of steady motion at the MTU velocity `v` (mm/s) through the
    /// initial equilibrium, as the full model's `Muscle::start_moving`: levels
    /// (q, d)₋ₖ = (q, d) − k h v (∂q/∂d, 1), ∂q/∂d = −K⁻¹ ∂r/∂d from the reduced tangent
    /// there (in the mixed form the first k entries of the solve). At rest (v = 0), on
    /// quasi-static steps, or if the solve fails, the history stays at rest.
    fn start_moving(&mut self, v: f64) {
        if v == 0.0 || self.integrator != IntegratorKind::Houbolt {
            return;
        }
        let k = self.basis.k();
        let n = k + self.basis.kp();
        let dq = match self.initial_rate.clone() {
            // Kept with the initial equilibrium: a restored one needs no evaluation.
            Some(dq) => dq,
            None => {
                let zq: Vec<f64> = self.q.iter().chain(&self.pi).copied().collect();
                let sd = self.static_step();
                let kept = (self.theta.clone(), self.reaction, self.reaction_var);
                let e = self.evaluate(&zq, &sd, true);
                (self.theta, self.reaction, self.reaction_var) = kept;
                let Ok(RedEval {
                    k: Some(mut lu),
                    g: Some(g),
                    ..
                }) = e
                else {
                    return;
                };
                let mut piv = vec![0; n];
                if !lu_factor(&mut lu, n, &mut piv) {
                    return;
                }
                let mut dq: Vec<f64> = g.iter().map(|v| -v).collect();
                lu_solve(&lu, n, &piv, &mut dq);
                if !dq.iter().all(|v| v.is_finite()) {
                    return;
                }
                self.initial_rate = Some(dq.clone());
                dq
            }
        };
        let mut z = self.q.clone();
        z.push(self.d);
        let mut rate: Vec<f64> = dq[..k].iter().map(|b| v * b).collect();
        rate.push(v);
        self.hist = History::moving(&z, &rate, self.max_step);
    }

    /// [`Rom::initialize`], then the state replaced by the given reduced coordinates
    /// (q, and π in the mixed form) at the same tendon-end displacement, at rest: e.g.
    /// the full model's initial equilibrium projected on the bases, in place of the
    /// reduced model's own equilibrium (a study of the start of a scene).
    pub fn initialize_at(&mut self, u: &Inputs, q: &[f64], pi: &[f64]) -> Result<(), ModelError> {
        self.factor = None;
        if q.len() != self.basis.k() || pi.len() != self.basis.kp() {
            return Err(ModelError::InvalidParameter(format!(
                "initial reduced state of {} + {} coordinates, the bases have {} + {}",
                q.len(),
                pi.len(),
                self.basis.k(),
                self.basis.kp()
            )));
        }
        self.initialize(u)?;
        let (q0, pi0) = (std::mem::take(&mut self.q), std::mem::take(&mut self.pi));
        self.q = q.to_vec();
        self.pi = pi.to_vec();
        self.converged_r = None;
        let mut z = self.q.clone();
        z.push(self.d);
        let sd = self.static_step();
        let zq: Vec<f64> = self.q.iter().chain(&self.pi).copied().collect();
        if let Err(e) = self.evaluate(&zq, &sd, false) {
            self.q = q0;
            self.pi = pi0;
            return Err(ModelError::NotConverged(format!(
                "given initial reduced state: {e:?}"
            )));
        }
        self.hist = History::at_rest(&z, self.max_step);
        Ok(())
    }

    /// Advances from t to t + h as [`Muscle::step`] does (tendon end along
    /// L(t) + v (τ − t), a mismatch at t blended out, internal steps of at most
    /// `time.max_step`, halving on failure).
    pub fn step(&mut self, t: f64, h: f64, u: &Inputs) -> Result<(), ModelError> {
        self.step_planned(t, h, u, None)
    }

    /// [`Rom::step`] on given internal sub-steps (their lengths, summing to `h`), e.g. the
    /// ones the full model took on the same step, cut-backs included (a study of the time
    /// discretisation's share of the error); a failed planned sub-step is halved as in
    /// [`Rom::step`]. `None` is [`Rom::step`]. On `Err` the state is exactly that at `t`.
    pub fn step_planned(
        &mut self,
        t: f64,
        h: f64,
        u: &Inputs,
        plan: Option<&[f64]>,
    ) -> Result<(), ModelError> {
        self.muscle.check_inputs(u)?;
        if let Some(p) = plan {
            let total: f64 = p.iter().sum();
            if p.iter().any(|v| !(v.is_finite() && *v > 0.0)) || (total - h).abs() > 1e-9 * h {
                return Err(ModelError::InvalidInput(format!(
                    "planned sub-steps sum to {total} s, the step is {h} s"
                )));
            }
        }
        check_step(t, h)?;
        let act = self.line_activation(u);
        self.advance(t, h, u, &|_| act.clone(), plan)
    }

    /// [`Rom::step`] with activation and drives on linear ramps inside the step, as
    /// [`Muscle::step_ramped`]: every internal step of at most `time.max_step` takes the
    /// ramps' values (clamped to [0, 1]) at its end, and its cut-backs keep them. Zero
    /// rates are [`Rom::step`] exactly. On `Err` the state is exactly that at `t`.
    pub fn step_ramped(
        &mut self,
        t: f64,
        h: f64,
        u: &Inputs,
        rates: &InputRates,
    ) -> Result<(), ModelError> {
        self.muscle.check_inputs(u)?;
        check_step(t, h)?;
        if !(rates.activation.is_finite() && rates.drives.iter().all(|r| r.is_finite())) {
            return Err(ModelError::InvalidInput(
                "activation and drive rates must be finite".into(),
            ));
        }
        let rate = |i: usize| rates.drives.get(i).copied().unwrap_or(0.0);
        let at = |tau: f64| {
            let mut v = u.clone();
            v.activation = (u.activation + rates.activation * (tau - t)).clamp(0.0, 1.0);
            for (i, d) in v.drives.iter_mut().enumerate() {
                *d = (*d + rate(i) * (tau - t)).clamp(0.0, 1.0);
            }
            self.line_activation(&v)
        };
        let ramps = rates.activation != 0.0 || (0..u.drives.len()).any(|i| rate(i) != 0.0);
        if !ramps {
            let act = at(t);
            return self.advance(t, h, u, &|_| act.clone(), None);
        }
        // The activations of the internal steps, computed before stepping (the closure
        // cannot borrow the model while it steps).
        let n = ((h / self.max_step) * (1.0 - 1e-9)).ceil().max(1.0) as usize;
        let acts: Vec<Vec<f64>> = (1..=n).map(|k| at(t + h * k as f64 / n as f64)).collect();
        let dt = h / n as f64;
        self.advance(
            t,
            h,
            u,
            &|te| {
                let k = (((te - t) / dt) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
                acts[k.min(n) - 1].clone()
            },
            None,
        )
    }

    /// The stepping of [`Rom::step_planned`] and [`Rom::step_ramped`]: internal steps of
    /// at most `time.max_step` (or the planned ones), halved on failure, the activation
    /// of each given by `act_at` at its end time. On `Err` the state at `t` is restored.
    fn advance(
        &mut self,
        t: f64,
        h: f64,
        u: &Inputs,
        act_at: &dyn Fn(f64) -> Vec<f64>,
        plan: Option<&[f64]>,
    ) -> Result<(), ModelError> {
        let backup = self.snapshot();
        let work0 = (self.work.iterations, self.work.tangents);
        let (l0, v) = (u.mtu_length * 1e3 - self.l_ref_mm, u.mtu_velocity * 1e3);
        let gap = self.bc_mm - l0;
        let bc = |tau: f64| l0 + v * (tau - t) + gap * (1.0 - (tau - t) / h);
        if self.step_tol > 0.0 && plan.is_none() {
            let r = self.advance_controlled(t, h, &bc, act_at);
            if let Err(e) = r {
                self.restore(backup);
                return Err(ModelError::NotConverged(format!(
                    "reduced step t = {t} s, h = {h} s: {e}"
                )));
            }
            self.bc_mm = l0 + v * h;
            self.step_counts = self.counts_since(work0);
            return Ok(());
        }
        let n = ((h / self.max_step) * (1.0 - 1e-9)).ceil().max(1.0) as usize;
        let dt = h / n as f64;
        // An activation jump takes the first Houbolt step as two halves, as on the full
        // model (`Simulation::halve_at_jumps`), so that both take the same sub-steps.
        let jump = plan.is_none()
            && self.integrator == IntegratorKind::Houbolt
            && self.halve_at_jumps
            && crate::simulation::activation_jumps(&act_at(t + dt), &self.activation);
        let (mut tau, mut hh, mut level) = (t, if jump { 0.5 * dt } else { dt }, 0usize);
        let t1 = t + h;
        // Planned sub-step ends (the last one is t1).
        let mut ends = plan.map(|p| {
            let mut acc = t;
            let mut e: Vec<f64> = p
                .iter()
                .map(|v| {
                    acc += v;
                    acc
                })
                .collect();
            if let Some(l) = e.last_mut() {
                *l = t1;
            }
            e.into_iter().rev().collect::<Vec<f64>>()
        });
        while tau < t1 - 1e-12 * h {
            let te = match ends.as_ref().and_then(|e| e.last()) {
                Some(&end) => tau + (end - tau) / (1u64 << level) as f64,
                None => (tau + hh).min(t1),
            };
            let act = act_at(te);
            let retried = level < self.max_cutbacks;
            match self.attempt(bc(te), &act, Some(te - tau), retried) {
                Ok(()) => {
                    tau = te;
                    if let Some(e) = ends.as_mut() {
                        if e.last().is_some_and(|&end| te >= end - 1e-12 * h) {
                            e.pop();
                            level = 0;
                        } else {
                            level = level.saturating_sub(1);
                        }
                        continue;
                    }
                    // The halves of a jump cover the first nominal step.
                    if jump && level == 0 && tau >= t + dt * (1.0 - 1e-9) {
                        hh = dt;
                    }
                    // After a cut-back the rest of the interval stays at the shorter
                    // step, as on the full model (`Simulation::advance_fixed`).
                }
                Err(e) => {
                    if level >= self.max_cutbacks {
                        self.restore(backup);
                        return Err(ModelError::NotConverged(format!(
                            "reduced step t = {t} s, h = {h} s: {e}"
                        )));
                    }
                    level += 1;
                    self.work.cutbacks += 1;
                    hh *= 0.5;
                }
            }
        }
        self.bc_mm = l0 + v * h;
        self.step_counts = self.counts_since(work0);
        Ok(())
    }

    /// The error-controlled internal steps of [`Rom::advance`] (Houbolt or quasi-static, a
    /// positive `time.tolerance`), as the full model's (`Simulation::advance_controlled`,
    /// which also says what the estimate is on quasi-static steps): the step error is
    /// [`Rom::step_error`], a step above the tolerance is repeated shorter, the next step
    /// is scaled by 0.9 (tol / e)^⅓ within [0.2, 2], at most `time.max_step`, at least
    /// `time.max_step` / 2^`max_cutbacks`; a step that does not converge is halved. The
    /// proposed step carries over to the next call. On `Err` the caller restores the state.
    fn advance_controlled(
        &mut self,
        t: f64,
        h: f64,
        bc: &dyn Fn(f64) -> f64,
        act_at: &dyn Fn(f64) -> Vec<f64>,
    ) -> Result<(), String> {
        let max_dt = self.max_step;
        let h_min = max_dt / (1u64 << self.max_cutbacks.min(30)) as f64;
        let mut h_ctrl = if self.next_step > 0.0 {
            self.next_step.clamp(h_min, max_dt)
        } else {
            max_dt
        };
        let (t1, end) = (t + h, 1e-12 * h);
        let (mut tau, mut failures, mut cap) = (t, 0usize, max_dt);
        while tau < t1 - end {
            let rest = t1 - tau;
            h_ctrl = h_ctrl.min(cap);
            let n = (rest / h_ctrl * (1.0 - 1e-9)).ceil().max(1.0);
            let hs = rest / n;
            let te = if n == 1.0 { t1 } else { tau + hs };
            let predicted = self.hist.extrapolate(hs);
            let before = self.snapshot();
            let retried = failures < self.max_cutbacks && hs > h_min * (1.0 + 1e-9);
            match self.attempt(bc(te), &act_at(te), Some(te - tau), retried) {
                Ok(()) => {
                    let e = self.step_error(&predicted);
                    let tol = self.step_tol;
                    let factor = crate::integrator::step_factor(tol, e);
                    if e > tol && hs > h_min * (1.0 + 1e-9) {
                        self.restore(before);
                        self.work.rejected += 1;
                        h_ctrl = (hs * factor).max(h_min);
                        continue;
                    }
                    tau = te;
                    failures = 0;
                    h_ctrl = (hs * factor).clamp(h_min, max_dt);
                }
                Err(e) => {
                    failures += 1;
                    if failures > self.max_cutbacks || hs <= h_min * (1.0 + 1e-9) {
                        return Err(e);
                    }
                    self.work.cutbacks += 1;
                    h_ctrl = (0.5 * hs).max(h_min);
                    cap = h_ctrl;
                }
            }
        }
        self.next_step = h_ctrl;
        Ok(())
    }

    /// The local error estimate of the last internal step against its `predicted`
    /// reduced coordinates z = (q, d) (the quadratic through the history): the root mean
    /// square over the free displacements of the difference, V Δq + ℓ_f Δd, in mm, the
    /// full model's estimate (`Simulation::step_error`) on the reduced state.
    ///
    /// The sum of squares is Δzᵀ G Δz with the Gram matrix G of [V | ℓ_f]
    /// ([`Rom::error_gram`]), the same number to rounding as the sum over the free
    /// displacements (tested against it).
    fn step_error(&self, predicted: &[f64]) -> f64 {
        let k = self.basis.k();
        let mut dz: Vec<f64> = self.q.iter().zip(predicted).map(|(a, b)| a - b).collect();
        dz.push(self.d - predicted[k]);
        let g = self.error_gram();
        let m = k + 1;
        let mut sq = 0.0;
        for i in 0..m {
            let row: f64 = (0..m).map(|j| g[i * m + j] * dz[j]).sum();
            sq += dz[i] * row;
        }
        let nf = self.system().dofs.free_dofs.len().max(1);
        (sq.max(0.0) / nf as f64).sqrt()
    }

    /// The Gram matrix Zᵀ Z of Z = [V | ℓ_f] over the free displacements ((k + 1)²,
    /// row-major; the modes are columns 0..k, the lift on the free displacements column
    /// k), built on first use.
    fn error_gram(&self) -> &[f64] {
        self.error_gram.get_or_init(|| {
            let k = self.basis.k();
            let m = k + 1;
            let free = &self.system().dofs.free_dofs;
            let lift_f: Vec<f64> = free.iter().map(|&g| self.basis.lift[g]).collect();
            let col = |j: usize| -> &[f64] {
                if j < k {
                    &self.basis.modes[j]
                } else {
                    &lift_f
                }
            };
            let mut g = vec![0.0; m * m];
            for i in 0..m {
                for j in 0..=i {
                    let v: f64 = col(i).iter().zip(col(j)).map(|(a, b)| a * b).sum();
                    g[i * m + j] = v;
                    g[j * m + i] = v;
                }
            }
            g
        })
    }

    /// [`Rom::step_error`]'s root mean square as the sum over the free displacements
    /// (O(n k)), for the test of the Gram form.
    #[doc(hidden)]
    pub fn step_error_direct(&self, predicted: &[f64]) -> f64 {
        let k = self.basis.k();
        let dq: Vec<f64> = self.q.iter().zip(predicted).map(|(a, b)| a - b).collect();
        let dd = self.d - predicted[k];
        let free = &self.system().dofs.free_dofs;
        let mut sq = 0.0;
        for (i, &g) in free.iter().enumerate() {
            let mut x = self.basis.lift[g] * dd;
            for (j, m) in self.basis.modes.iter().enumerate() {
                x += m[i] * dq[j];
            }
            sq += x * x;
        }
        (sq / free.len().max(1) as f64).sqrt()
    }

    /// [`Rom::step_error`] against `predicted`, for the test of the Gram form.
    #[doc(hidden)]
    pub fn step_error_gram(&self, predicted: &[f64]) -> f64 {
        self.step_error(predicted)
    }

    /// Iterations and tangents since the work counters read `work0`.
    fn counts_since(&self, work0: (usize, usize)) -> [u64; 2] {
        [
            (self.work.iterations - work0.0) as u64,
            (self.work.tangents - work0.1) as u64,
        ]
    }

    /// Reduced iterations and tangents (each one factorisation) of the last step or
    /// initialisation.
    pub fn step_counts(&self) -> [u64; 2] {
        self.step_counts
    }

    /// The dynamic state as bytes in the crate's state format (`crate::codec`, content
    /// `RomState`), bit-exact: coordinates, Houbolt history, fibre memories, multipliers,
    /// the converged outputs, and the kept factorisation, so that a restored model takes
    /// exactly the path the saved one would. The last internal step's data are part of
    /// it too (the next predictor starts from them, and [`Rom::full_residual_norm`]
    /// evaluates under them), so the guard's checks after a restore see what they saw.
    pub fn save_state(&self) -> Vec<u8> {
        let st = self.snapshot();
        let mut w = Writer::new();
        w.u64(st.k as u64);
        w.u64(st.kp as u64);
        w.vec(&st.q);
        w.vec(&st.pi);
        w.f64(st.d);
        w.f64(st.bc_mm);
        w.f64(st.hist.dt);
        for l in &st.hist.levels {
            w.vec(l);
        }
        w.u64(st.memory.len() as u64);
        for m in &st.memory {
            w.flag(m.0.is_some());
            w.f64(m.0.unwrap_or(0.0));
        }
        w.vec(&st.activation);
        w.vec(&st.theta);
        w.f64(st.reaction);
        w.f64(st.reaction_var);
        w.vec(&st.lambda);
        w.flag(st.factor.is_some());
        if let Some(f) = &st.factor {
            w.vec(&f.lu);
            w.vec(&f.piv.iter().map(|&p| p as f64).collect::<Vec<_>>());
            w.vec(&f.g);
            w.flag(f.dt.is_some());
            w.f64(f.dt.unwrap_or(0.0));
            w.vec(&f.k);
            w.f64(f.c);
            w.flag(f.built_dt.is_some());
            w.f64(f.built_dt.unwrap_or(0.0));
        }
        w.u64(st.step_counts[0]);
        w.u64(st.step_counts[1]);
        w.f64(st.next_step);
        // The last step's data and the residual stored at its converged state: the next
        // step's predictor starts from them (`incremental_predictor`), so a restored
        // model continues bit-identically.
        w.flag(st.last_step.is_some());
        if let Some(sd) = &st.last_step {
            write_step(&mut w, sd);
        }
        w.flag(st.converged_r.is_some());
        if let Some((z, d, r)) = &st.converged_r {
            w.vec(z);
            w.f64(*d);
            w.vec(r);
        }
        w.seal(Content::RomState, ROM_STATE_VERSION)
    }

    /// The dynamic state in memory: what [`Rom::save_state`] writes, for the restore
    /// point of a step (no encoding, no checksum).
    fn snapshot(&self) -> SavedState {
        SavedState {
            k: self.basis.k(),
            kp: self.basis.kp(),
            q: self.q.clone(),
            pi: self.pi.clone(),
            d: self.d,
            bc_mm: self.bc_mm,
            hist: self.hist.clone(),
            memory: self.memory.clone(),
            activation: self.activation.clone(),
            theta: self.theta.clone(),
            reaction: self.reaction,
            reaction_var: self.reaction_var,
            lambda: self.system().lambda.clone(),
            factor: self.factor.clone(),
            step_counts: self.step_counts,
            next_step: self.next_step,
            last_step: self.last_step.clone(),
            converged_r: self.converged_r.clone(),
        }
    }

    /// Puts back a [`Rom::snapshot`] of this model (its sizes are this model's).
    fn restore(&mut self, st: SavedState) {
        self.q = st.q;
        self.pi = st.pi;
        self.d = st.d;
        self.bc_mm = st.bc_mm;
        self.hist = st.hist;
        self.memory = st.memory;
        self.activation = st.activation;
        self.theta = st.theta;
        self.reaction = st.reaction;
        self.reaction_var = st.reaction_var;
        self.muscle.simulation_mut().sys.lambda = st.lambda;
        self.factor = st.factor;
        self.step_counts = st.step_counts;
        self.next_step = st.next_step;
        self.last_step = st.last_step;
        self.converged_r = st.converged_r;
    }

    /// Restores a state written by [`Rom::save_state`] of a reduced model on the same
    /// bases. Corrupted or truncated bytes, or a state of other bases, give
    /// `Err(BadState)` and leave the state unchanged.
    pub fn load_state(&mut self, b: &[u8]) -> Result<(), ModelError> {
        let bad = |e: &dyn std::fmt::Display| ModelError::BadState(format!("reduced state: {e}"));
        let mut r = codec::open(b, Content::RomState, ROM_STATE_VERSION).map_err(|e| bad(&e))?;
        let mut read = || -> Result<SavedState, CodecError> {
            let (k, kp) = (r.u64()? as usize, r.u64()? as usize);
            let (q, pi, d, bc_mm) = (r.vec()?, r.vec()?, r.f64()?, r.f64()?);
            let dt = r.f64()?;
            let levels = [r.vec()?, r.vec()?, r.vec()?];
            let nm = r.u64()? as usize;
            let mut memory = Vec::with_capacity(nm.min(1 << 20));
            for _ in 0..nm {
                let some = r.flag()?;
                let v = r.f64()?;
                memory.push(Memory(some.then_some(v)));
            }
            let (activation, theta) = (r.vec()?, r.vec()?);
            let (reaction, reaction_var) = (r.f64()?, r.f64()?);
            let lambda = r.vec()?;
            let factor = if r.flag()? {
                let lu = r.vec()?;
                let piv = r.vec()?.into_iter().map(|p| p as usize).collect();
                let g = r.vec()?;
                let some = r.flag()?;
                let dt = r.f64()?;
                let k = r.vec()?;
                let c = r.f64()?;
                let built = r.flag()?;
                let built_dt = r.f64()?;
                Some(Factor {
                    lu,
                    piv,
                    g,
                    dt: some.then_some(dt),
                    k,
                    c,
                    built_dt: built.then_some(built_dt),
                })
            } else {
                None
            };
            let step_counts = [r.u64()?, r.u64()?];
            let next_step = r.f64()?;
            let last_step = if r.flag()? {
                Some(read_step(&mut r)?)
            } else {
                None
            };
            let converged_r = if r.flag()? {
                Some((r.vec()?, r.f64()?, r.vec()?))
            } else {
                None
            };
            Ok(SavedState {
                k,
                kp,
                q,
                pi,
                d,
                bc_mm,
                hist: History { levels, dt },
                memory,
                activation,
                theta,
                reaction,
                reaction_var,
                lambda,
                factor,
                step_counts,
                next_step,
                last_step,
                converged_r,
            })
        };
        let st = read().map_err(|e| bad(&e))?;
        r.finish().map_err(|e| bad(&e))?;
        let (k, kp) = (self.basis.k(), self.basis.kp());
        let n = k + kp;
        let fits = st.k == k
            && st.kp == kp
            && st.q.len() == k
            && st.pi.len() == kp
            && st.hist.levels.iter().all(|l| l.len() == k + 1)
            && st.memory.len() == self.memory.len()
            && st.activation.len() == self.activation.len()
            && st.theta.len() == self.theta.len()
            && st.lambda.len() == self.system().lambda.len()
            && st.factor.as_ref().is_none_or(|f| {
                f.lu.len() == n * n
                    && f.piv.len() == n
                    && f.piv.iter().all(|&p| p < n)
                    && f.g.len() == n
                    && f.k.len() == n * n
            })
            && st.last_step.as_ref().is_none_or(|sd| {
                let nl = self.memory.len();
                sd.load.activation.len() == nl
                    && sd.load.r0.len() == nl
                    && sd.load.rate.as_ref().is_none_or(|(_, h)| h.len() == nl)
                    && sd.inertia.as_ref().is_none_or(|(_, hq, _)| hq.len() == k)
            })
            && st
                .converged_r
                .as_ref()
                .is_none_or(|(z, _, r)| z.len() == n && r.len() == n);
        if !fits {
            return Err(bad(&"the state is of other bases or another mesh"));
        }
        self.restore(st);
        Ok(())
    }

    /// Tendon force (N) of the converged state, the reduced model's output: the
    /// variationally consistent force ℓᵀ(f + M ü), the derivative of the reduced energy
    /// (and the inertia's virtual work) with respect to the tendon-end displacement, ℓ
    /// the lifting over all dofs. At an equilibrium of the full model it equals the full
    /// model's output, the x-reaction of the tendon-end elements (ℓ is 1 on the
    /// tendon-end dofs and the free residual vanishes); in the reduced space it weighs the
    /// whole residual instead of the two tendon-end elements alone, and is the more
    /// accurate of the two (docs/rom/README.md).
    pub fn tendon_force(&self) -> f64 {
        self.reaction_var
    }

    /// The x-reaction of the tendon-end elements at the converged state, evaluated as
    /// the full model evaluates its output (a diagnostic: a local stress of the reduced
    /// state, less accurate than [`Rom::tendon_force`]).
    pub fn tendon_force_reaction(&self) -> f64 {
        self.reaction
    }

    /// The step data of a static equilibrium at the converged state: the tendon end where
    /// it is, the present activation and memories, no rate, no inertia.
    fn static_step(&self) -> StepData {
        StepData {
            d: self.d,
            load: Load {
                activation: self.activation.clone(),
                r0: self.memory.iter().map(|m| m.r0()).collect(),
                rate: None,
                inertia: None,
            },
            inertia: None,
            dt: None,
        }
    }

    /// The converged state lifted to the full mesh, for the full model to take over
    /// (`Muscle::take_over`): displacements and Houbolt history ℓ d + V q, the fibre
    /// memories (of every active line, see `untracked`), the activation and the
    /// multipliers; the tendon-end displacement (mm); and in the mixed form the element
    /// pressures Φp π the full model's multipliers must reproduce.
    pub fn lifted_state(&self) -> (BodyState, f64, Option<Vec<f64>>) {
        let k = self.basis.k();
        let lift = |z: &[f64]| self.full_u(&z[..k], z[k]);
        let st = BodyState {
            u: self.full_u(&self.q, self.d),
            hist: History {
                levels: std::array::from_fn(|i| lift(&self.hist.levels[i])),
                dt: self.hist.dt,
            },
            memory: self.memory.iter().map(|m| m.0).collect(),
            lambda: self.system().lambda.clone(),
            activation: self.activation.clone(),
            next_step: 0.0,
        };
        let pressures = (self.basis.kp() > 0).then(|| self.pressures());
        (st, self.bc_mm, pressures)
    }

    /// Nodal positions (mm) of the converged state, lifted to the full mesh.
    pub fn positions(&self) -> Vec<[f64; 3]> {
        let u = self.full_u(&self.q, self.d);
        self.system()
            .mesh
            .nodes
            .iter()
            .enumerate()
            .map(|(n, p)| std::array::from_fn(|c| p[c] + u[3 * n + c]))
            .collect()
    }

    /// The full muscle the reduced model is built on (mesh, node sets, configuration).
    pub fn muscle(&self) -> &Muscle {
        &self.muscle
    }

    /// Nodal positions (mm) of the converged state at the nodes the geometry outputs
    /// read (`output_nodes`); every other entry is NaN. The same values as
    /// [`Rom::positions`] there, without lifting the whole mesh.
    pub fn output_positions(&self) -> Vec<[f64; 3]> {
        let sys = self.system();
        let mut x = vec![[f64::NAN; 3]; sys.mesh.nodes.len()];
        for &n in &self.output_nodes {
            x[n] = std::array::from_fn(|c| {
                let g = 3 * n + c;
                // Summed as in [`Rom::full_u`] (V q first), so the two agree to the bit.
                let mut vq = 0.0;
                let fi = sys.dofs.free_index[g];
                if fi != u32::MAX {
                    for (j, m) in self.basis.modes.iter().enumerate() {
                        if self.q[j] != 0.0 {
                            vq += self.q[j] * m[fi as usize];
                        }
                    }
                }
                sys.mesh.nodes[n][c] + (self.basis.lift[g] * self.d + vq)
            });
        }
        x
    }

    /// Fascicle lengths (m), superficial and deep, of the converged state.
    pub fn fascicle_lengths(&self) -> (f64, f64) {
        let x = self.output_positions();
        let mesh = &self.system().mesh;
        let geo = |name: &str| {
            mesh.chains
                .iter()
                .position(|c| c.name == name)
                .map_or(f64::NAN, |c| {
                    fascicle_geometry(mesh, &x, c).length_mm * 1e-3
                })
        };
        (geo("superficial"), geo("deep"))
    }

    /// Tendon stiffness dF/dL_MT (N/mm) of the converged state, defined as the full
    /// model's ([`Muscle::tendon_stiffness_n_per_mm`]): activation and memories held, no
    /// rate or inertia, the tendon end moved by a unit amount and the reduced coordinates
    /// following linearly (K Δz = −∂r/∂d, the static reduced tangent, pressures included
    /// in the mixed form); the central difference of [`Rom::tendon_force`] along that
    /// direction (one-sided where one side cannot be evaluated). The state is left as it
    /// was.
    pub fn tendon_stiffness_n_per_mm(&mut self) -> Result<f64, ModelError> {
        let sd = self.static_step();
        let z0: Vec<f64> = self.q.iter().chain(&self.pi).copied().collect();
        let n = z0.len();
        let kept = (self.reaction, self.reaction_var, self.theta.clone());
        let fail = |e: &dyn std::fmt::Debug| {
            ModelError::NotConverged(format!("tendon stiffness of the reduced model: {e:?}"))
        };
        let result = (|| {
            let ev = self.evaluate(&z0, &sd, true).map_err(|e| fail(&e))?;
            let (mut kt, g) = (ev.k.unwrap_or_default(), ev.g.unwrap_or_default());
            let mut piv = vec![0; n];
            if kt.len() != n * n || g.len() != n || !lu_factor(&mut kt, n, &mut piv) {
                return Err(fail(&"singular reduced tangent"));
            }
            let mut dz: Vec<f64> = g.iter().map(|v| -v).collect();
            lu_solve(&kt, n, &piv, &mut dz);
            let f0 = self.reaction_var;
            let h = STIFFNESS_STEP_MM;
            let mut force = |s: f64| {
                let z: Vec<f64> = z0.iter().zip(&dz).map(|(a, b)| a + s * b).collect();
                let sd = StepData {
                    d: self.d + s,
                    ..sd.clone()
                };
                self.evaluate(&z, &sd, false).map(|_| self.reaction_var)
            };
            let (plus, minus) = (force(h), force(-h));
            crate::model::difference(plus, minus, f0, h).map_err(|e| fail(&e))
        })();
        (self.reaction, self.reaction_var, self.theta) = kept;
        result
    }

    /// Largest |Θ − 1| over the evaluated elements at the last evaluation.
    pub fn max_volume_error(&self) -> f64 {
        self.elems
            .iter()
            .fold(0.0f64, |m, &e| m.max((self.theta[e] - 1.0).abs()))
    }

    /// Element pressures p_e: Φp π in the mixed form, λ_e + κ_e(Θ_e − 1) at the last
    /// evaluation in the penalty form.
    pub fn pressures(&self) -> Vec<f64> {
        let sys = self.system();
        if self.basis.kp() > 0 {
            (0..sys.mesh.hexes.len())
                .map(|e| {
                    self.basis
                        .pressure
                        .iter()
                        .zip(&self.pi)
                        .map(|(v, p)| v[e] * p)
                        .sum()
                })
                .collect()
        } else {
            (0..sys.mesh.hexes.len())
                .map(|e| sys.vol[e].pressure(self.theta[e], sys.lambda[e]))
                .collect()
        }
    }

    /// Whether the model holds the data of a converged step ([`Rom::full_residual_norm`]
    /// needs them).
    pub fn has_step_data(&self) -> bool {
        self.last_step.is_some()
    }

    /// A-posteriori error indicator: ‖R(u)‖₂ (N) of the full model's residual on the free
    /// dofs at the lifted converged state u = ℓ d + V q, under the last internal step's
    /// load, rate and inertia data, the element pressures being the reduced ones (Φp π
    /// with κ = 0 in the mixed form; the penalty with the reduced multipliers otherwise).
    /// One full assembly without tangent. None when no step has converged since the model
    /// was built (the initialisation's static load steps count), or if the lifted state
    /// inverts an element.
    pub fn full_residual_norm(&mut self) -> Option<f64> {
        let sd = self.last_step.clone()?;
        let u = self.full_u(&self.q, self.d);
        let mut load = sd.load.clone();
        if let Some((c, hq, hd)) = &sd.inertia {
            load.inertia = Some((*c, self.full_u(hq, *hd)));
        }
        let mixed = self.basis.kp() > 0;
        let p = if mixed { self.pressures() } else { Vec::new() };
        let sys = &mut self.muscle.simulation_mut().sys;
        let saved = (sys.lambda.clone(), sys.vol.clone());
        if mixed {
            sys.lambda.clone_from(&p);
            sys.vol.iter_mut().for_each(|v| v.kappa = 0.0);
        }
        let mut rf = vec![0.0; sys.n_free()];
        let res = sys.evaluate(&u, &load, &mut rf, false, None);
        (sys.lambda, sys.vol) = saved;
        res.ok()?;
        Some(rf.iter().map(|v| v * v).sum::<f64>().sqrt())
    }

    /// Pressure coordinates π of the mixed form (empty in the penalty form).
    pub fn pi(&self) -> &[f64] {
        &self.pi
    }

    /// Over all elements at the converged state (static load of the current activation
    /// and memories): (max |Θ_e − 1|, the volumetric share |Σ U_vol| / Σ |U| of the
    /// element strain energy), the volumetric part being V_e U(Θ_e) of the penalty form or
    /// V_e p_e (Θ_e − 1) of the mixed one.
    pub fn volume_diagnostics(&self) -> (f64, f64) {
        let sys = self.system();
        let load = self.static_step().load;
        let p = self.pressures();
        let free_vol = Volumetric { kappa: 0.0 };
        let mut f = Vec24::zeros();
        let (mut th, mut uv, mut ut) = (0.0f64, 0.0, 0.0);
        for e in 0..sys.mesh.hexes.len() {
            let x = self.element_x(e, &self.q, self.d);
            let out = if self.basis.kp() > 0 {
                element_force_vol(sys, e, &x, &load, p[e], &free_vol, &mut f, None)
            } else {
                element_force_vol(sys, e, &x, &load, sys.lambda[e], &sys.vol[e], &mut f, None)
            };
            if let Ok(o) = out {
                th = th.max((o.theta - 1.0).abs());
                uv += o.vol_energy;
                ut += (o.energy - o.vol_energy).abs() + o.vol_energy.abs();
            }
        }
        (th, uv.abs() / ut.max(1e-300))
    }

    /// Displacement q, d and the per-element multipliers (for comparisons).
    pub fn state(&self) -> (Vec<f64>, f64) {
        (self.q.clone(), self.d)
    }
}

struct RedProblem<'a> {
    rom: &'a mut Rom,
    sd: &'a StepData,
}

impl Problem for RedProblem<'_> {
    fn n(&self) -> usize {
        self.rom.basis.k() + self.rom.basis.kp()
    }
    fn residual(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        let e = self.rom.evaluate(u, self.sd, false)?;
        r.copy_from_slice(&e.r);
        Ok(())
    }
    fn residual_and_factorize(&mut self, u: &[f64], r: &mut [f64]) -> Result<(), EvalError> {
        let e = self.rom.evaluate(u, self.sd, true)?;
        r.copy_from_slice(&e.r);
        let k = r.len();
        let c = self.sd.inertia.as_ref().map_or(0.0, |x| x.0);
        let kmat = e.k.unwrap_or_default();
        debug_assert_eq!(kmat.len(), k * k);
        if let Some(f) = Factor::new(kmat, e.g.unwrap_or_default(), self.sd.dt, c) {
            self.rom.factor = Some(f);
            Ok(())
        } else {
            self.rom.factor = None;
            Err(EvalError::Singular)
        }
    }
    fn solve(&mut self, rhs: &mut [f64]) {
        match &self.rom.factor {
            Some(f) => lu_solve(&f.lu, rhs.len(), &f.piv, rhs),
            None => rhs.iter_mut().for_each(|v| *v = f64::NAN),
        }
    }
}
