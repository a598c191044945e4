//! Global assembly: dof numbering, the sparse pattern and per-element slots (computed
//! once per mesh), and the residual / tangent of the whole mesh, refilled each iteration.
//!
//! The matrix is stored as the lower triangle (row ≥ column) of the free-free block in
//! compressed sparse columns, which is what the sparse Cholesky factorisation reads.

#![allow(non_snake_case)]

use rayon::prelude::*;

use crate::element::hex8::{
    hex8_with_geometric_pressure, Formulation, Hex8Ref, KernelError, Mat24, Vec24,
};
use crate::element::line::LineGeom;
use crate::material::active::{force_velocity, ActiveLaw};
use crate::material::mooney_rivlin::{MooneyRivlin, Volumetric};
use crate::material::tendon::TendonLaw;
use crate::mesh::{LineKind, Mesh, Tissue};
use crate::params::Materials;

const NONE: u32 = u32::MAX;

/// Which global dofs (3·node + component) are free, and their index among the free ones.
#[derive(Clone, Debug)]
pub struct DofMap {
    pub free_index: Vec<u32>,
    pub free_dofs: Vec<usize>,
}

impl DofMap {
    /// `prescribed[d]` marks a global dof whose displacement is given.
    pub fn new(prescribed: &[bool]) -> Self {
        let mut free_index = vec![NONE; prescribed.len()];
        let mut free_dofs = Vec::new();
        for (d, &p) in prescribed.iter().enumerate() {
            if !p {
                free_index[d] = free_dofs.len() as u32;
                free_dofs.push(d);
            }
        }
        DofMap {
            free_index,
            free_dofs,
        }
    }
    /// The prescribed global dofs, ascending.
    pub fn prescribed_dofs(&self) -> impl Iterator<Item = usize> + '_ {
        self.free_index
            .iter()
            .enumerate()
            .filter(|(_, &i)| i == NONE)
            .map(|(d, _)| d)
    }
    pub fn n_free(&self) -> usize {
        self.free_dofs.len()
    }
}

/// Lower-triangular CSC pattern of the free-free block and each element's slots.
#[derive(Clone, Debug)]
pub struct Pattern {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    /// For element e, `slots[576 e + 24 a + b]` is the value index of local entry (a, b),
    /// or `NONE` when it falls on a prescribed dof or above the diagonal.
    pub slots: Vec<u32>,
}

impl Pattern {
    /// The pattern of the free-free block of `elem_dofs` (dofs `3 node + c`, as
    /// [`FeSystem`] numbers them), built node by node: the rows of a column are the free
    /// dofs of the nodes that share an element with its node, at or below the diagonal,
    /// so each column comes out sorted without a sort, and each element slot is found
    /// from a per-column position table instead of a search.
    pub fn new(elem_dofs: &[[usize; 24]], dofs: &DofMap) -> Self {
        let n = dofs.n_free();
        let nn = dofs.free_index.len().div_ceil(3);
        let node = |ed: &[usize; 24], a: usize| ed[3 * a] / 3;
        debug_assert!(elem_dofs
            .iter()
            .all(|ed| (0..24).all(|i| ed[i] == 3 * (ed[3 * (i / 3)] / 3) + i % 3)));
        // Elements (and local node) at each node, in CSR form.
        let mut start = vec![0usize; nn + 1];
        for ed in elem_dofs {
            for a in 0..8 {
                start[node(ed, a) + 1] += 1;
            }
        }
        for i in 0..nn {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut at = vec![(0u32, 0u8); start[nn]];
        for (e, ed) in elem_dofs.iter().enumerate() {
            for a in 0..8 {
                let m = node(ed, a);
                at[fill[m]] = (e as u32, a as u8);
                fill[m] += 1;
            }
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut slots = vec![NONE; 576 * elem_dofs.len()];
        let mut pos = vec![NONE; n];
        let mut adj: Vec<usize> = Vec::with_capacity(64);
        col_ptr.push(0);
        for nb in 0..nn {
            adj.clear();
            for &(e, _) in &at[start[nb]..start[nb + 1]] {
                let ed = &elem_dofs[e as usize];
                adj.extend((0..8).map(|a| node(ed, a)).filter(|&m| m >= nb));
            }
            adj.sort_unstable();
            adj.dedup();
            for cb in 0..3 {
                let ib = match dofs.free_index.get(3 * nb + cb) {
                    Some(&i) if i != NONE => i,
                    _ => continue,
                };
                for &m in &adj {
                    for cm in 0..3 {
                        let ia = dofs.free_index[3 * m + cm];
                        if ia != NONE && ia >= ib {
                            pos[ia as usize] = row_idx.len() as u32;
                            row_idx.push(ia as usize);
                        }
                    }
                }
                col_ptr.push(row_idx.len());
                for &(e, lb) in &at[start[nb]..start[nb + 1]] {
                    let (e, b) = (e as usize, 3 * lb as usize + cb);
                    let ed = &elem_dofs[e];
                    for a in 0..24 {
                        let ia = dofs.free_index[ed[a]];
                        if ia != NONE && ia >= ib {
                            slots[576 * e + 24 * a + b] = pos[ia as usize];
                        }
                    }
                }
            }
        }
        Pattern {
            n,
            col_ptr,
            row_idx,
            slots,
        }
    }
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }
}

/// Terms the residual needs besides the displacement: activation, memory, the rate
/// formula for fibre velocities and the inertia of the time integrator.
#[derive(Clone, Debug, Default)]
pub struct Load {
    /// Activation of each line element (ignored for tendon fibres).
    pub activation: Vec<f64>,
    /// Length memory r₀ of each line element (None: not active).
    pub r0: Vec<Option<f64>>,
    /// Fibre rate ℓ̇ = c0 ℓ + hist[line] (None: static, fv = 1).
    pub rate: Option<(f64, Vec<f64>)>,
    /// Inertia M ü with ü = c_acc u + hist[global dof] (None: quasi-static).
    pub inertia: Option<(f64, Vec<f64>)>,
}

/// Per-element results of the last evaluation.
#[derive(Clone, Copy, Debug, Default)]
pub struct ElemState {
    pub theta: f64,
    pub pressure: f64,
}

/// Result of one evaluation of the global system.
#[derive(Clone, Copy, Debug, Default)]
pub struct EvalInfo {
    pub energy: f64,
    pub max_volume_error: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AssemblyError {
    /// An element has det F ≤ 0 at a Gauss point.
    Inverted { element: usize },
    /// The residual contains NaN or infinity.
    NonFinite,
}

impl std::fmt::Display for AssemblyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AssemblyError::Inverted { element } => write!(f, "element {element} inverted"),
            AssemblyError::NonFinite => write!(f, "non-finite residual"),
        }
    }
}

impl std::error::Error for AssemblyError {}

/// Why a mesh and its constraints cannot make a finite-element system.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SystemError {
    /// The prescribed-dof mask does not have 3 entries per node.
    MaskLength { expected: usize, got: usize },
    /// A hexahedron is degenerate or inverted in the reference configuration.
    DegenerateElement { element: usize },
    /// A line element names a host hexahedron the mesh does not have.
    MissingHost { line: usize, host: usize },
    /// A line element has zero reference length.
    ZeroLengthLine { line: usize },
}

impl std::fmt::Display for SystemError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SystemError::MaskLength { expected, got } => write!(
                f,
                "prescribed mask has the wrong length ({got}, the mesh has {expected} dofs)"
            ),
            SystemError::DegenerateElement { element } => {
                write!(f, "element {element} is degenerate or inverted")
            }
            SystemError::MissingHost { line, host } => {
                write!(f, "line {line} has no host hex {host}")
            }
            SystemError::ZeroLengthLine { line } => write!(f, "line {line} has zero length"),
        }
    }
}

impl std::error::Error for SystemError {}

/// Static data of the finite-element system for one mesh.
#[derive(Clone)]
pub struct FeSystem {
    pub mesh: Mesh,
    pub refs: Vec<Hex8Ref>,
    pub mr: Vec<MooneyRivlin>,
    pub vol: Vec<Volumetric>,
    pub lines: Vec<LineGeom>,
    pub line_len0: Vec<f64>,
    /// Lines hosted by each hex.
    pub hosted: Vec<Vec<usize>>,
    pub elem_dofs: Vec<[usize; 24]>,
    pub dofs: DofMap,
    pub pattern: Pattern,
    /// Lumped nodal mass (t).
    pub mass: Vec<f64>,
    pub tendon: TendonLaw,
    pub active: ActiveLaw,
    /// Assemble element kernels on the rayon pool (result bit-identical to serial).
    pub parallel: bool,
    /// Volumetric integration (Q1/P0 by default).
    pub formulation: Formulation,
    /// Augmented-Lagrangian multipliers λ_e (pressure estimates), MPa.
    pub lambda: Vec<f64>,
    pub elem_state: Vec<ElemState>,
    /// Global internal force of the last evaluation (all dofs: reactions on prescribed ones).
    pub f_int: Vec<f64>,
    /// Matrix values in `pattern` order.
    pub values: Vec<f64>,
    /// `K_fp Δu_p` on the free dofs (coupling to a prescribed increment), filled by
    /// [`FeSystem::evaluate`] when it is given one.
    pub kfp_du: Vec<f64>,
    local: Vec<(Vec24, Mat24)>,
    /// Evaluations so far (with or without tangent), for work accounting.
    pub evaluations: u64,
    /// Per-element pressure of the tangent's initial-stress term `p ∂²v`
    /// ([`hex8_with_geometric_pressure`]); `None`: each element's current pressure (the
    /// consistent tangent). Set by [`FeSystem::freeze_geometric_pressure`] for the
    /// iterations of one nonlinear solve: on a trial point far from the start the
    /// element pressure κ(Θ − 1) carries the second-order volume error of the step
    /// (κ = 2·10⁴ μ, 3·10⁵ MPa in the superficial aponeurosis: 10⁻⁴ of it is 30 MPa), and
    /// its indefinite initial-stress term then sends Newton's next direction millimetres
    /// along soft modes (`Simulation::solve_from`).
    pub geometric_pressure: Option<Vec<f64>>,
}

impl FeSystem {
    /// Builds the system; `prescribed[d]` marks dofs with given displacement.
    pub fn new(mesh: Mesh, mat: &Materials, prescribed: &[bool]) -> Result<Self, SystemError> {
        let nn = mesh.nodes.len();
        if prescribed.len() != 3 * nn {
            return Err(SystemError::MaskLength {
                expected: 3 * nn,
                got: prescribed.len(),
            });
        }
        let mut refs = Vec::with_capacity(mesh.hexes.len());
        let mut mr = Vec::new();
        let mut vol = Vec::new();
        let mut mass = vec![0.0; nn];
        let mut elem_dofs = Vec::new();
        for (e, h) in mesh.hexes.iter().enumerate() {
            let X: [[f64; 3]; 8] = std::array::from_fn(|a| mesh.nodes[h.nodes[a]]);
            let r = Hex8Ref::new(&X).map_err(|_| SystemError::DegenerateElement { element: e })?;
            let mu = match h.tissue {
                Tissue::Muscle => mat.mu_muscle,
                Tissue::SuperficialAponeurosis => mat.mu_superficial_aponeurosis,
                Tissue::CentralAponeurosis => mat.mu_central_aponeurosis,
                Tissue::Tendon => mat.mu_tendon,
            };
            mr.push(MooneyRivlin::from_mu(mu, mat.mr_beta));
            vol.push(Volumetric {
                kappa: mat.kappa_over_mu * mu,
            });
            for &n in &h.nodes {
                mass[n] += mat.density * r.volume / 8.0;
            }
            elem_dofs.push(std::array::from_fn(|i| 3 * h.nodes[i / 3] + i % 3));
            refs.push(r);
        }
        let mut lines = Vec::new();
        let mut line_len0 = Vec::new();
        let mut hosted = vec![Vec::new(); mesh.hexes.len()];
        for (i, l) in mesh.lines.iter().enumerate() {
            if l.host >= mesh.hexes.len() {
                return Err(SystemError::MissingHost {
                    line: i,
                    host: l.host,
                });
            }
            let g = LineGeom::new(l.xi_a, l.xi_b);
            let X: [[f64; 3]; 8] = std::array::from_fn(|a| mesh.nodes[mesh.hexes[l.host].nodes[a]]);
            let l0 = g.length(&X);
            if l0 <= 0.0 {
                return Err(SystemError::ZeroLengthLine { line: i });
            }
            lines.push(g);
            line_len0.push(l0);
            hosted[l.host].push(i);
        }
        let dofs = DofMap::new(prescribed);
        let dofs_n_free = dofs.n_free();
        let pattern = Pattern::new(&elem_dofs, &dofs);
        let ne = mesh.hexes.len();
        Ok(FeSystem {
            refs,
            mr,
            vol,
            lines,
            line_len0,
            hosted,
            values: vec![0.0; pattern.nnz()],
            elem_dofs,
            dofs,
            pattern,
            mass,
            tendon: TendonLaw {
                e: mat.tendon_e,
                alpha: mat.tendon_alpha,
                w: mat.tendon_w,
            },
            active: ActiveLaw {
                k_min: mat.k_min,
                v0_per_lopt: mat.v0_per_lopt,
                damping: mat.fibre_damping,
            },
            parallel: false,
            formulation: Formulation::Mixed,
            lambda: vec![0.0; ne],
            elem_state: vec![ElemState::default(); ne],
            f_int: vec![0.0; 3 * nn],
            kfp_du: vec![0.0; dofs_n_free],
            // One buffer; the parallel path grows it to one per element on first use.
            local: vec![(Vec24::zeros(), Mat24::zeros()); 1],
            evaluations: 0,
            geometric_pressure: None,
            mesh,
        })
    }

    pub fn n_free(&self) -> usize {
        self.dofs.n_free()
    }

    /// The lumped mass of each free dof (its node's mass), in free-dof order.
    pub fn free_mass(&self) -> Vec<f64> {
        self.dofs
            .free_dofs
            .iter()
            .map(|&g| self.mass[g / 3])
            .collect()
    }

    /// Current nodal positions of element e.
    pub fn element_x(&self, e: usize, u: &[f64]) -> [[f64; 3]; 8] {
        let h = &self.mesh.hexes[e];
        std::array::from_fn(|a| {
            let n = h.nodes[a];
            let X = self.mesh.nodes[n];
            [X[0] + u[3 * n], X[1] + u[3 * n + 1], X[2] + u[3 * n + 2]]
        })
    }

    /// Freezes the pressure of the tangent's initial-stress term at its value in the
    /// displacement `u` (all dofs), `p_e = λ_e + κ_e (Θ_e(u) − 1)`, for the evaluations
    /// until [`FeSystem::release_geometric_pressure`]. At `u` itself the tangent is the
    /// consistent one; residuals and energies never change. An element inverted at `u`
    /// keeps its own pressure (its evaluation fails anyway).
    pub fn freeze_geometric_pressure(&mut self, u: &[f64]) {
        let p = (0..self.mesh.hexes.len())
            .map(|e| {
                let theta = self.refs[e].volume_ratio(&self.element_x(e, u));
                self.vol[e].pressure(theta, self.lambda[e])
            })
            .collect();
        self.geometric_pressure = Some(p);
    }

    /// Sets the pressure of the tangent's initial-stress term to each element's pressure
    /// at `to` as the linearisation at `from` predicts it (all dofs),
    ///
    /// ```text
    /// p_e = λ_e + κ_e (Θ_e(from) + Θ_e′(from)·(to − from) − 1),
    /// ```
    ///
    /// for the evaluations until [`FeSystem::release_geometric_pressure`]: the pressure at
    /// `to` without the second-order part of the volume change from `from` (see
    /// `Simulation::solve_from`). With `to = from` it is the consistent pressure at `from`;
    /// it differs from the pressure at `to` by O(‖to − from‖²). An element whose
    /// deformation gradient is singular at `from` takes its pressure at `to`.
    pub fn linearise_geometric_pressure(&mut self, from: &[f64], to: &[f64]) {
        let p = (0..self.mesh.hexes.len())
            .map(|e| {
                let x = self.element_x(e, from);
                let y = self.element_x(e, to);
                let dx: [[f64; 3]; 8] =
                    std::array::from_fn(|a| std::array::from_fn(|i| y[a][i] - x[a][i]));
                let theta = match self.refs[e].volume_ratio_and_derivative(&x, &dx) {
                    Some((t, dt)) => t + dt,
                    None => self.refs[e].volume_ratio(&y),
                };
                self.vol[e].pressure(theta, self.lambda[e])
            })
            .collect();
        self.geometric_pressure = Some(p);
    }

    /// Back to the consistent tangent (each element's current pressure).
    pub fn release_geometric_pressure(&mut self) {
        self.geometric_pressure = None;
    }

    /// Current length of line element i.
    pub fn line_length(&self, i: usize, u: &[f64]) -> f64 {
        self.lines[i].length(&self.element_x(self.mesh.lines[i].host, u))
    }

    /// Axial force N(ℓ) and dN/dℓ of line i at length `l`.
    pub fn line_force(&self, i: usize, l: f64, load: &Load) -> (f64, f64) {
        match self.mesh.lines[i].kind {
            LineKind::Tendon { area } => {
                let l0 = self.line_len0[i];
                let eps = l / l0 - 1.0;
                (
                    self.tendon.stress(eps) * area,
                    self.tendon.modulus(eps) * area / l0,
                )
            }
            LineKind::Active { area, l_opt, .. } => {
                // Fibre rate ℓ̇ and dℓ̇/dℓ (steps with rates only).
                let rate = load.rate.as_ref().map(|(c0, hist)| (c0 * l + hist[i], *c0));
                // The passive damper acts whatever the activation.
                let damper = match rate {
                    Some((ldot, c0)) if self.active.damping > 0.0 => {
                        let (s, ds) = self.active.damping_stress(ldot, l_opt);
                        (s * area, ds * c0 * area)
                    }
                    _ => (0.0, 0.0),
                };
                let a = load.activation.get(i).copied().unwrap_or(0.0);
                let Some(r0) = load.r0.get(i).copied().flatten() else {
                    return damper;
                };
                if a <= 0.0 {
                    return damper;
                }
                let r = l / l_opt;
                // Shortening speed over v₀ and its derivative with respect to ℓ.
                let (fv, dfv_dl) = match rate {
                    Some((ldot, c0)) => {
                        let v0 = self.active.v0_per_lopt * l_opt;
                        let (fv, dfv) = force_velocity(-ldot / v0);
                        (fv, dfv * (-c0 / v0))
                    }
                    None => (1.0, 0.0),
                };
                let (s, ds_dr) = self.active.stress(a, r, r0, 1.0);
                (
                    s * fv * area + damper.0,
                    (ds_dr / l_opt * fv + s * dfv_dl) * area + damper.1,
                )
            }
        }
    }

    fn element_local(
        &self,
        e: usize,
        u: &[f64],
        load: &Load,
        f: &mut Vec24,
        k: Option<&mut Mat24>,
    ) -> Result<(f64, ElemState), KernelError> {
        let x = self.element_x(e, u);
        let mut k = k;
        let out = hex8_with_geometric_pressure(
            &self.refs[e],
            &x,
            &self.mr[e],
            &self.vol[e],
            self.lambda[e],
            self.formulation,
            self.geometric_pressure.as_ref().map(|p| p[e]),
            f,
            k.as_deref_mut(),
        )?;
        for &i in &self.hosted[e] {
            let l = self.lines[i].length(&x);
            let (n, dn) = self.line_force(i, l, load);
            if n != 0.0 || dn != 0.0 {
                self.lines[i].add_force(&x, n, dn, f, k.as_deref_mut());
            }
        }
        Ok((
            out.energy,
            ElemState {
                theta: out.theta,
                pressure: out.pressure,
            },
        ))
    }

    /// Adds one element's force (and matrix, with `tangent`) to the global arrays.
    #[allow(clippy::too_many_arguments)]
    fn scatter_element(
        &mut self,
        e: usize,
        res: Result<(f64, ElemState), KernelError>,
        f: &Vec24,
        k: &Mat24,
        tangent: bool,
        presc_du: Option<&[f64]>,
        info: &mut EvalInfo,
        err: &mut Option<AssemblyError>,
    ) {
        match res {
            Ok((en, st)) => {
                info.energy += en;
                info.max_volume_error = info.max_volume_error.max((st.theta - 1.0).abs());
                self.elem_state[e] = st;
            }
            Err(_) => {
                err.get_or_insert(AssemblyError::Inverted { element: e });
                return;
            }
        }
        let ed = &self.elem_dofs[e];
        for a in 0..24 {
            self.f_int[ed[a]] += f[a];
        }
        if !tangent {
            return;
        }
        let slots = &self.pattern.slots[576 * e..576 * (e + 1)];
        for a in 0..24 {
            for b in 0..24 {
                let s = slots[24 * a + b];
                if s != NONE {
                    self.values[s as usize] += k[(a, b)];
                }
            }
        }
        if let Some(du) = presc_du {
            for a in 0..24 {
                let ia = self.dofs.free_index[ed[a]];
                if ia == NONE {
                    continue;
                }
                for b in 0..24 {
                    if self.dofs.free_index[ed[b]] == NONE && du[ed[b]] != 0.0 {
                        self.kfp_du[ia as usize] += k[(a, b)] * du[ed[b]];
                    }
                }
            }
        }
    }

    /// Evaluates the residual on the free dofs, `r = f_int + M ü` (restricted), and with
    /// `tangent` the matrix values `K + c_acc M`. `u` holds all dofs (prescribed ones
    /// set to their given values). Also stores `f_int` (reactions) and element states.
    /// With `tangent` and `presc_du` (a full-length vector of prescribed increments),
    /// also forms `kfp_du = K_fp Δu_p` from the element matrices.
    pub fn evaluate(
        &mut self,
        u: &[f64],
        load: &Load,
        r: &mut [f64],
        tangent: bool,
        presc_du: Option<&[f64]>,
    ) -> Result<EvalInfo, AssemblyError> {
        self.evaluations += 1;
        let ne = self.mesh.hexes.len();
        let mut local = std::mem::take(&mut self.local);
        self.f_int.iter_mut().for_each(|v| *v = 0.0);
        if tangent {
            self.values.iter_mut().for_each(|v| *v = 0.0);
        }
        self.kfp_du.iter_mut().for_each(|v| *v = 0.0);
        let mut info = EvalInfo::default();
        let mut err = None;
        if self.parallel {
            if local.len() < ne {
                local.resize(ne, (Vec24::zeros(), Mat24::zeros()));
            }
            // Kernels on the pool into per-element buffers, then one serial scatter in
            // element order (bit-identical to the serial path).
            let mut results: Vec<Result<(f64, ElemState), KernelError>> = Vec::with_capacity(ne);
            local
                .par_iter_mut()
                .enumerate()
                .map(|(e, (f, k))| {
                    self.element_local(e, u, load, f, if tangent { Some(k) } else { None })
                })
                .collect_into_vec(&mut results);
            for (e, res) in results.into_iter().enumerate() {
                let (f, k) = &local[e];
                self.scatter_element(e, res, f, k, tangent, presc_du, &mut info, &mut err);
            }
        } else {
            // One buffer, scattered right away (stays in cache).
            let (f, k) = &mut local[0];
            for e in 0..ne {
                let res = self.element_local(e, u, load, f, if tangent { Some(k) } else { None });
                self.scatter_element(e, res, f, k, tangent, presc_du, &mut info, &mut err);
            }
        }
        self.local = local;
        if let Some(e) = err {
            return Err(e);
        }
        for (i, &d) in self.dofs.free_dofs.iter().enumerate() {
            r[i] = self.f_int[d];
        }
        if let Some((c_acc, hist)) = &load.inertia {
            for (i, &d) in self.dofs.free_dofs.iter().enumerate() {
                let m = self.mass[d / 3];
                r[i] += m * (c_acc * u[d] + hist[d]);
            }
            if tangent {
                for (i, _) in self.dofs.free_dofs.iter().enumerate() {
                    // Diagonal entry: first of its column in a lower-triangular CSC.
                    let s = self.pattern.col_ptr[i];
                    debug_assert_eq!(self.pattern.row_idx[s], i);
                    self.values[s] += self.mass[self.dofs.free_dofs[i] / 3] * c_acc;
                }
            }
        }
        if r.iter().any(|v| !v.is_finite()) {
            return Err(AssemblyError::NonFinite);
        }
        Ok(info)
    }

    /// Where a residual over the free dofs sits (a diagnostic line for solver traces):
    /// its norm per tissue (a node counts for every tissue of its elements) and the three
    /// nodes with the largest residual, with their positions and tissues.
    pub fn residual_location(&self, r_free: &[f64]) -> String {
        let nn = self.mesh.nodes.len();
        let mut node_r = vec![0.0f64; nn];
        for (i, &d) in self.dofs.free_dofs.iter().enumerate() {
            node_r[d / 3] += r_free[i] * r_free[i];
        }
        let mut tissues = vec![0u8; nn];
        for h in &self.mesh.hexes {
            let bit = 1u8 << Tissue::ALL.iter().position(|t| *t == h.tissue).unwrap_or(0);
            for &n in &h.nodes {
                tissues[n] |= bit;
            }
        }
        let names = |bits: u8| -> String {
            Tissue::ALL
                .iter()
                .enumerate()
                .filter(|(i, _)| bits & (1 << i) != 0)
                .map(|(_, t)| format!("{t:?}"))
                .collect::<Vec<_>>()
                .join("+")
        };
        let per: Vec<String> = Tissue::ALL
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let s: f64 = (0..nn)
                    .filter(|&n| tissues[n] & (1 << i) != 0)
                    .fold(0.0, |s, n| s + node_r[n]);
                format!("{t:?} {:.2e}", s.sqrt())
            })
            .collect();
        let mut order: Vec<usize> = (0..nn).collect();
        order.sort_by(|&a, &b| node_r[b].total_cmp(&node_r[a]));
        let top: Vec<String> = order
            .iter()
            .take(3)
            .map(|&n| {
                let x = self.mesh.nodes[n];
                format!(
                    "node {n} ({:.1}, {:.1}, {:.1}) {} |R| {:.2e}",
                    x[0],
                    x[1],
                    x[2],
                    names(tissues[n]),
                    node_r[n].sqrt()
                )
            })
            .collect();
        format!(
            "|R| per tissue: {}; largest: {}",
            per.join(", "),
            top.join("; ")
        )
    }

    /// Sum of the internal forces on a node set along `dir` (the reaction a support or
    /// an imposed displacement must supply), N.
    pub fn reaction(&self, nodes: &[usize], dir: [f64; 3]) -> f64 {
        nodes
            .iter()
            .map(|&n| (0..3).map(|i| self.f_int[3 * n + i] * dir[i]).sum::<f64>())
            .sum()
    }
}
