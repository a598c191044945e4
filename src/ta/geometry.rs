//! Parametric bipennate tibialis anterior mesh (SPEC §2).
//!
//! Coordinates (mm): x along the line of action, from the proximal origin (x ≈ 0) to the
//! distal tendon end (+x); y depth, +y anterior / superficial, −y posterior / deep; z
//! mediolateral, the belly spanning z ∈ [−W/2, W/2].
//!
//! The belly is a structured block in parametric coordinates (s along, depth layers, z)
//! sheared so that the mesh lines of constant s follow the fascicles. With d ∈ [0, h] the
//! depth below the fascicle origin (superficial aponeurosis or bone), a muscle node sits at
//! x = s + d·cot α₀:
//!
//! ```text
//!  y = t_ca/2 + h + t_sa  ────────────────  superficial aponeurosis (x = s)
//!  y = t_ca/2 + h         \  \  \  \  \      superficial half: d = t_ca/2 + h − y
//!                          \  \  \  \  \     fascicle: (s, t_ca/2 + h) → (s + h cot α₀, t_ca/2)
//!  y = ±t_ca/2             ══════════════════════  central aponeurosis → free tendon
//!                          /  /  /  /  /     deep half: d = y + t_ca/2 + h
//!  y = −t_ca/2 − h        /  /  /  /  /      bone / interosseous membrane (fixed)
//! ```
//!
//! Each half is therefore a sheared slab whose s-constant lines are fascicles of reference
//! length L₀ = h / sin α₀ at pennation α₀ against the central aponeurosis (the x axis).
//! The halves share L₀ but not α₀: the deep half is the more pennate and so the thicker
//! ([`TaParams::deep_pennation_excess_deg`]); its h, α₀ replace the superficial half's in
//! the lower half of the sketch, and its slab is shifted proximally so that both halves'
//! fascicles end on the same central-aponeurosis nodes.
//! The central aponeurosis (one element layer, thickness t_ca, its mid-plane at y = 0)
//! continues distally beyond s = S as the free tendon of the same band section t_ca × W,
//! straight along +x up to x = L_MT,ref.

use serde::{Deserialize, Serialize};

use super::{ankle, TaError};
use crate::mesh::{Chain, Hex, LineElement, LineKind, Mesh, Tissue};

/// `ModelConfig::geometry` (`geometry.*`): geometric and architectural parameters of the
/// TA model, one level of the parameter hierarchy described in `crate::params`. Lengths
/// in mm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TaParams {
    /// Ankle angle of the stress-free reference configuration (deg). −15° is the shortest
    /// MTU length of the SPEC §2 table (292.6 mm), so the whole table range stretches the
    /// MTU from its reference and nothing starts in compression.
    pub theta_ref_deg: f64,
    /// Passive calibration target: resting fascicle length at `rest_theta_deg`
    /// (Ito et al. 1998: 90 ± 7 mm at 20° plantarflexion).
    pub rest_fascicle_mm: f64,
    /// Passive calibration target: resting pennation at `rest_theta_deg`
    /// (Ito et al. 1998: 10 ± 1° at 20° plantarflexion).
    pub rest_pennation_deg: f64,
    /// Ankle angle of the calibration data (deg).
    pub rest_theta_deg: f64,
    /// Reference fascicle length L₀ at `theta_ref_deg`: the passive calibration. The
    /// closed form [`passive_calibration`] (fascicle thickness h kept while the central
    /// aponeurosis slides distally by the full MTU stretch d = 25.1 mm) gives the first
    /// guess 65.4 mm, 13.8°; the finite-element passive state slides less (tendon,
    /// aponeurosis and matrix shear take part of d), so the default is the FE-calibrated
    /// value for which the level-1 passive state at +20° has the rest architecture
    /// (mean of both halves 90.0 mm, 10.0°): `cargo run --release --example
    /// calibrate_passive` reproduces it.
    pub l0_mm: f64,
    /// Reference pennation α₀ (deg) at `theta_ref_deg`, calibrated with `l0_mm`: the mean
    /// of the two halves.
    pub alpha0_deg: f64,
    /// Resting pennation of the deep half minus that of the superficial half at
    /// `rest_theta_deg` (deg), with the same fascicle length in both. Martin-Rodriguez et
    /// al. (2023, J Anat, doi:10.1111/joa.13864; ultrasound of the TA in 109 adults): the
    /// deep region is more pennate by 1.1° (men) and 2.2° (women) with similar fascicle
    /// lengths; 1.65°, the mean of the two. The deep half is then thicker at rest by
    /// about L sin Δα ≈ 2.6 mm (a prediction: measured +1.9 mm men, +3.4 mm women). The
    /// reference pennations are α₀ ∓ Δα₀/2, Δα₀ the reference-state difference that the
    /// closed form [`passive_calibration`] maps onto this resting one
    /// ([`TaParams::half_alpha0_deg`]). 0 makes the halves mirror images.
    pub deep_pennation_excess_deg: f64,
    /// Mediolateral width W of the belly and tendon band. 22 mm: the order of the TA
    /// belly width; with h and the Ward et al. (2009) volume it sets the belly length S.
    pub width_mm: f64,
    /// Muscle mass (g), Ward et al. (2009): 80.1 g.
    pub muscle_mass_g: f64,
    /// Muscle density (g/cm³), 1.06 (Ward et al. 2009). Volume V = mass / density
    /// ≈ 75 566 mm³ = 2·S·h·W for the two halves, which fixes S.
    pub muscle_density_g_cm3: f64,
    /// Free tendon cross-section A_t (mm²). 21.2 mm²: the in-vivo TA tendon of Maganaris
    /// & Paul (1999, J Physiol 521:307), whose 530 N at maximal load gave 25 MPa. The
    /// central-aponeurosis / tendon band thickness is t_ca = A_t / W ≈ 0.96 mm (the band
    /// continues as one sheet; no separate imaging value of the TA central aponeurosis
    /// thickness is used).
    pub tendon_csa_mm2: f64,
    /// Thickness t_sa of the superficial aponeurosis layer. 1 mm: a modelling choice (a
    /// thin stiff sheet; its in-plane stiffness is what matters, μ = 15 MPa).
    pub superficial_apo_thickness_mm: f64,
    /// Physiological cross-sectional area (mm²), Ward et al. (2009): 10.9 cm². The active
    /// line elements' areas add up to it over the cross-section.
    pub pcsa_mm2: f64,
    /// Fascicle optimal length L_opt (mm), in the same measure as the model's fascicles
    /// (ultrasound fascicle length, which the passive geometry is calibrated on): the
    /// passive fascicle length at the ankle angle where the TA's fixed-end MVC force
    /// peaks, `opt_theta_deg`. The memory law makes the force–length relation one of
    /// the length at activation onset, the way fixed-end torque–angle curves are
    /// measured, so the optimum angle fixes L_opt. Ward et al.'s (2009) 68.3 ± 7.9 mm is a
    /// cadaveric fibre length normalised to 2.7 µm sarcomeres: shorter than in-vivo
    /// ultrasound fascicles (90 ± 7 mm at rest at +20°, Ito et al. 1998), so not the
    /// same quantity. `cargo run --release --example calibrate_passive` computes it.
    pub l_opt_mm: f64,
    /// Ankle angle of the peak fixed-end MVC force of the TA (deg): 10–15° plantar
    /// flexion (Raiteri et al. 2023, PeerJ 11:e15693, 16 young adults); the middle,
    /// 12.5°. `myofem convergence --lopt` shows F_AB over the 10–15° range.
    pub opt_theta_deg: f64,
    /// Collagen cross-section A_ca (mm²) along the central aponeurosis, carrying the
    /// tendon fibre law (toe region) there too; 0 leaves the aponeurosis to its matrix.
    /// 8.16 mm²: with the fibre force building up linearly along the aponeurosis (fibres
    /// inserting all along it) the mean aponeurosis strain at 530 N is then 7 %, the
    /// in-vivo TA central-aponeurosis strain at maximal load (Maganaris & Paul 2000, J Exp
    /// Biol 203:751; tendon 2.5 %, aponeurosis 7 %). The tendon-plus-aponeurosis
    /// elongation at MVC is then a prediction to compare with Ito et al. (1998): 15 ± 2 mm
    /// at +20°.
    pub apo_collagen_csa_mm2: f64,
    /// What holds the belly besides its origins (bone face, proximal face of the
    /// superficial aponeurosis): the walls of the anterior compartment as frictionless
    /// sliding contacts (see [`Confinement`]). Default `fascia`: the superficial face
    /// slides on the crural fascia. The TA lies in the closed osteofascial anterior
    /// compartment and arises in part from the deep surface of the crural fascia, which
    /// does not let its superficial aponeurosis sink towards the bone; with nothing there
    /// (`none`) the active superficial fascicles pull it down, the deep half thins faster
    /// than its fascicles shorten and deep pennation falls at MVC (level 1, +30°: −1.4°),
    /// against the rise in both halves that ultrasound shows (Ito et al. 1998).
    /// Sensitivity (level 1, `myofem paper`): F_AB 244.5 N (fascia) against 246.4 N
    /// (none) and 301.9 N (compartment: also the sides held, which breaks F_nl < 0);
    /// docs/convergence/ has the study of the default.
    pub confinement: Confinement,
    /// Whether the free tendon's deep face slides on its bed (a frictionless, bilateral
    /// wall holding its depth y), a model of the tendon's course: the TA tendon runs in
    /// its synovial sheath over the distal tibia and the ankle, held to them by the
    /// superior and inferior extensor retinacula (Gray's Anatomy), so it cannot bow away
    /// from the bones.
    /// Default `true`. Without it (`false`) the free tendon, a band t_ca ≈ 0.96 mm thick,
    /// is an unsupported strut: once the MTU is shorter than its reference length
    /// (292.6 mm) the slack tendon is in compression and buckles in depth (passive
    /// `fast` at 285 mm: 1.9 mm, against 0.009 mm on the bed), and the slack muscle has
    /// more than one passive equilibrium, whose near-singular tangent made releases there
    /// the dearest steps of the stability map (`myofem envelope`; README, "Stability
    /// envelope"). Sensitivity (level 1, `myofem paper`): MVC at +30° 253.57 N (`false`)
    /// against 253.56 N, F_A 166.75 against 166.65 N, every pennation within 0.05°; in
    /// tension the band is straight either way.
    pub tendon_bed: bool,
}

/// Sliding (frictionless, bilateral) walls around the belly, a model of the osteofascial
/// anterior compartment the TA lies in (crural fascia over the superficial aponeurosis,
/// intermuscular septum and neighbours at the sides). Each wall holds one displacement
/// component of the belly's face nodes at zero; the free tendon is not confined.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Confinement {
    /// Only the origins are held (the superficial aponeurosis can sink towards the bone,
    /// the sides bulge freely).
    None,
    /// The superficial face slides on the crural fascia (its depth y is held): the
    /// default (see [`TaParams::confinement`]).
    #[default]
    Fascia,
    /// The superficial face and both sides (y and z held on those faces).
    Compartment,
}

/// Reference fascicle (L₀, α₀ in deg) such that moving its aponeurosis end by `stretch_mm`
/// along the line of action at constant thickness h gives the resting fascicle
/// (`rest_len_mm`, `rest_pennation_deg`): h = L sin α, L₀ cos α₀ = L cos α − d.
pub fn passive_calibration(
    rest_len_mm: f64,
    rest_pennation_deg: f64,
    stretch_mm: f64,
) -> (f64, f64) {
    let a = rest_pennation_deg.to_radians();
    let h = rest_len_mm * a.sin();
    let c = rest_len_mm * a.cos() - stretch_mm;
    (c.hypot(h), h.atan2(c).to_degrees())
}

/// Fascicle (length mm, pennation deg) after its aponeurosis end has moved `stretch_mm`
/// distally at constant thickness: L = √((L₀ cos α₀ + d)² + h²), h = L₀ sin α₀.
pub fn passive_fascicle(l0_mm: f64, alpha0_deg: f64, stretch_mm: f64) -> (f64, f64) {
    let a = alpha0_deg.to_radians();
    let h = l0_mm * a.sin();
    let c = l0_mm * a.cos() + stretch_mm;
    (c.hypot(h), h.atan2(c).to_degrees())
}

impl Default for TaParams {
    fn default() -> Self {
        let theta_ref_deg = -15.0;
        let (rest_fascicle_mm, rest_pennation_deg, rest_theta_deg) = (90.0, 10.0, 20.0);
        // FE passive calibration (examples/calibrate_passive.rs, level 1).
        let (l0_mm, alpha0_deg) = (69.2174, 13.0634);
        // Passive fascicle length at opt_theta_deg (same calibration run).
        let l_opt_mm = 85.59;
        TaParams {
            theta_ref_deg,
            rest_fascicle_mm,
            rest_pennation_deg,
            rest_theta_deg,
            l0_mm,
            alpha0_deg,
            deep_pennation_excess_deg: 1.65,
            width_mm: 22.0,
            muscle_mass_g: 80.1,
            muscle_density_g_cm3: 1.06,
            tendon_csa_mm2: 21.2,
            superficial_apo_thickness_mm: 1.0,
            pcsa_mm2: 1090.0,
            l_opt_mm,
            opt_theta_deg: 12.5,
            apo_collagen_csa_mm2: 8.16,
            confinement: Confinement::Fascia,
            tendon_bed: true,
        }
    }
}

impl TaParams {
    /// Muscle volume V = mass / density (mm³).
    pub fn muscle_volume_mm3(&self) -> f64 {
        self.muscle_mass_g / self.muscle_density_g_cm3 * 1000.0
    }
    /// Reference pennation α₀ of the superficial (`deep` false) or deep half (deg):
    /// α₀ ∓ Δα₀/2, where Δα₀ is the difference of the closed-form reference pennations
    /// ([`passive_calibration`] over the MTU stretch from `theta_ref_deg` to
    /// `rest_theta_deg`) of resting pennations `rest_pennation_deg` ± Δα/2, Δα =
    /// `deep_pennation_excess_deg`.
    pub fn half_alpha0_deg(&self, deep: bool) -> f64 {
        let d =
            ankle::mtu_length_mm(self.rest_theta_deg) - ankle::mtu_length_mm(self.theta_ref_deg);
        let half = 0.5 * self.deep_pennation_excess_deg;
        let (l, a) = (self.rest_fascicle_mm, self.rest_pennation_deg);
        let delta0 = passive_calibration(l, a + half, d).1 - passive_calibration(l, a - half, d).1;
        self.alpha0_deg + if deep { 0.5 * delta0 } else { -0.5 * delta0 }
    }
    /// Thickness h = L₀ sin α₀ of the superficial (`deep` false) or deep half (mm).
    pub fn half_depth_mm(&self, deep: bool) -> f64 {
        self.l0_mm * self.half_alpha0_deg(deep).to_radians().sin()
    }
    /// Mean thickness of the two halves (mm).
    pub fn mean_half_thickness_mm(&self) -> f64 {
        0.5 * (self.half_depth_mm(false) + self.half_depth_mm(true))
    }
    /// Belly length S along s from V = S·(h_sup + h_deep)·W (mm).
    pub fn belly_length_mm(&self) -> f64 {
        self.muscle_volume_mm3() / (2.0 * self.mean_half_thickness_mm() * self.width_mm)
    }
    /// x of the distal end of the central aponeurosis in the reference state (mm):
    /// S + L₀ cos α₀ of the superficial half.
    pub fn apo_end_mm(&self) -> f64 {
        let a = self.half_alpha0_deg(false).to_radians();
        self.belly_length_mm() + self.l0_mm * a.cos()
    }
    /// Central aponeurosis / tendon band thickness t_ca = tendon CSA / W (mm).
    pub fn central_apo_thickness_mm(&self) -> f64 {
        self.tendon_csa_mm2 / self.width_mm
    }
    /// MTU length of the reference configuration (mm).
    pub fn l_mt_ref_mm(&self) -> f64 {
        ankle::mtu_length_mm(self.theta_ref_deg)
    }

    fn validate(&self) -> Result<(), TaError> {
        let pos = [
            ("l0_mm", self.l0_mm),
            ("width_mm", self.width_mm),
            ("muscle_mass_g", self.muscle_mass_g),
            ("muscle_density_g_cm3", self.muscle_density_g_cm3),
            ("tendon_csa_mm2", self.tendon_csa_mm2),
            (
                "superficial_apo_thickness_mm",
                self.superficial_apo_thickness_mm,
            ),
            ("pcsa_mm2", self.pcsa_mm2),
            ("l_opt_mm", self.l_opt_mm),
        ];
        if !(self.apo_collagen_csa_mm2.is_finite() && self.apo_collagen_csa_mm2 >= 0.0) {
            return Err(TaError::Parameter {
                name: "apo_collagen_csa_mm2",
                value: self.apo_collagen_csa_mm2,
                must: "be finite and ≥ 0",
            });
        }
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                let must = "be finite and > 0";
                return Err(TaError::Parameter {
                    name,
                    value: v,
                    must,
                });
            }
        }
        let (value, name) = (self.alpha0_deg, "alpha0_deg");
        if !(value.is_finite() && value > 0.5 && value < 60.0) {
            let must = "lie in (0.5, 60)";
            return Err(TaError::Parameter { name, value, must });
        }
        let (value, name) = (self.theta_ref_deg, "theta_ref_deg");
        if !value.is_finite() {
            let must = "be finite";
            return Err(TaError::Parameter { name, value, must });
        }
        let (value, name) = (self.deep_pennation_excess_deg, "deep_pennation_excess_deg");
        if !(value.is_finite() && value.abs() <= 10.0) {
            let must = "lie in [−10, 10]";
            return Err(TaError::Parameter { name, value, must });
        }
        for deep in [false, true] {
            let value = self.half_alpha0_deg(deep);
            if !(value.is_finite() && value > 0.5 && value < 60.0) {
                let (name, must) = ("alpha0_deg ∓ deep_pennation_excess", "lie in (0.5, 60)");
                return Err(TaError::Parameter { name, value, must });
            }
        }
        let apo_end = self.apo_end_mm();
        if apo_end >= self.l_mt_ref_mm() - 1.0 {
            return Err(TaError::NoFreeTendon {
                apo_end_mm: apo_end,
                l_mt_ref_mm: self.l_mt_ref_mm(),
            });
        }
        Ok(())
    }
}

/// Element divisions of one mesh level.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Divisions {
    /// Elements along s (belly).
    pub n_s: usize,
    /// Muscle element layers per half (through the depth, along the fascicles).
    pub n_y: usize,
    /// Elements across z (even, so that z = 0 is a node plane).
    pub n_z: usize,
    /// Elements along the free tendon.
    pub n_t: usize,
}

impl Divisions {
    /// Divisions of mesh level 0 (coarse, 230 hex8), 1 (default, 824), 2 (1612) or 3
    /// (finest, 6368).
    ///
    /// The levels refine mainly along the fascicles (`n_y`): the passive stretch varies
    /// strongly along each fascicle (low next to the bone and the aponeuroses, whose width
    /// cannot contract, high in the middle, with singular corners where an attachment
    /// ends), while it hardly varies across the width. With the earlier levels (2, 3, 4
    /// and 6 layers) the MVC force fell by 10 % per level; refining `n_z` from 2 to 8 at
    /// level-1 depth changes it by 0.5 %, refining `n_y` from 3 to 24 by 20 %. A trilinear
    /// hex cannot vary the stretch along its own fibre line (∂x/∂ξ_y does not depend on
    /// ξ_y), so only more layers resolve the profile: the default level has 16 of them,
    /// about twice the paper's 390 elements (`myofem convergence`, docs/convergence/).
    pub fn of_level(level: u32) -> Result<Divisions, TaError> {
        let (n_s, n_y, n_z, n_t) = match level {
            0 => (8, 6, 2, 3),
            1 => (12, 16, 2, 4),
            2 => (16, 24, 2, 6),
            3 => (24, 32, 4, 8),
            _ => return Err(TaError::Level(level)),
        };
        Ok(Divisions { n_s, n_y, n_z, n_t })
    }

    /// Checks that the divisions make a valid mesh: at least one element everywhere, and
    /// even `n_s` and `n_z` so that the representative fascicles lie on the node line at
    /// mid-belly and mid-width.
    pub fn validate(&self) -> Result<(), TaError> {
        let Divisions { n_s, n_y, n_z, n_t } = *self;
        if n_s < 2 || n_y < 1 || n_z < 2 || n_t < 1 || n_s % 2 != 0 || n_z % 2 != 0 {
            return Err(TaError::Divisions(*self));
        }
        Ok(())
    }

    /// Number of hexahedra: two muscle halves, the central and superficial aponeuroses, the tendon.
    pub fn hex_count(&self) -> usize {
        2 * self.n_s * self.n_y * self.n_z + 2 * self.n_s * self.n_z + self.n_t * self.n_z
    }
}

/// The generated TA: mesh plus the reference quantities the model needs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TaModel {
    pub mesh: Mesh,
    pub params: TaParams,
    pub divisions: Divisions,
    /// MTU length of the reference configuration (mm) = x of the distal tendon end.
    pub l_mt_ref_mm: f64,
    /// Ankle angle of the reference configuration (deg).
    pub theta_ref_deg: f64,
    /// Unit line of action (the distal tendon end moves along it), +x.
    pub line_of_action: [f64; 3],
    /// Sum of the active line elements' areas over the cross-section (mm²).
    pub pcsa_mm2: f64,
    /// Muscle volume (mm³), both halves.
    pub muscle_volume_mm3: f64,
    /// Belly length S along s (mm).
    pub belly_length_mm: f64,
    /// Depth h of the superficial unipennate half (mm).
    pub superficial_thickness_mm: f64,
    /// Depth h of the deep unipennate half (mm).
    pub deep_thickness_mm: f64,
    pub width_mm: f64,
    pub central_apo_thickness_mm: f64,
    pub superficial_apo_thickness_mm: f64,
    /// Free tendon cross-section t_ca × W (mm²).
    pub tendon_csa_mm2: f64,
    /// x of the distal end of the central aponeurosis = start of the free tendon (mm).
    pub apo_end_x_mm: f64,
    /// Reference fascicle length L₀ (mm) and pennation α₀ (deg): the mean of the halves.
    pub l0_mm: f64,
    pub alpha0_deg: f64,
    /// Reference pennation of the superficial and the deep half (deg).
    pub half_alpha0_deg: [f64; 2],
}

// The hex8 shape functions, corner coordinates and Gauss points of the element kernel.
pub use crate::element::hex8::{
    gauss_points as gauss8, shape as hex8_shape, shape_grad as hex8_grad, NODE_XI as HEX8_CORNERS,
};

/// Point of `hex` at natural coordinates `xi`, with nodal positions `x`.
pub fn hex_point(x: &[[f64; 3]], hex: &Hex, xi: [f64; 3]) -> [f64; 3] {
    let n = hex8_shape(xi);
    let mut p = [0.0; 3];
    for a in 0..8 {
        for i in 0..3 {
            p[i] += n[a] * x[hex.nodes[a]][i];
        }
    }
    p
}

/// det(∂x/∂ξ) of `hex` at `xi`, with nodal positions `x`.
pub fn hex_jacobian_det(x: &[[f64; 3]], hex: &Hex, xi: [f64; 3]) -> f64 {
    let g = hex8_grad(xi);
    let mut j = [[0.0; 3]; 3];
    for a in 0..8 {
        let p = x[hex.nodes[a]];
        for r in 0..3 {
            for c in 0..3 {
                j[r][c] += p[r] * g[a][c];
            }
        }
    }
    j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1])
        - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
        + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0])
}

/// Volume of `hex` (2×2×2 Gauss, exact for the trilinear map).
pub fn hex_volume(x: &[[f64; 3]], hex: &Hex) -> f64 {
    gauss8().iter().map(|&q| hex_jacobian_det(x, hex, q)).sum()
}

/// End points of line element `l` with nodal positions `x`.
pub fn line_endpoints(mesh: &Mesh, x: &[[f64; 3]], l: &LineElement) -> ([f64; 3], [f64; 3]) {
    let h = &mesh.hexes[l.host];
    (hex_point(x, h, l.xi_a), hex_point(x, h, l.xi_b))
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Geometry of a representative fascicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FascicleGeometry {
    /// Arc length of the fascicle's node line (mm).
    pub length_mm: f64,
    /// Angle between the fascicle chord (origin node → insertion node) and the
    /// central-aponeurosis chord of the chain's `apo_nodes`, both projected on the
    /// mid-sagittal (x, y) plane, as ultrasound measures it (rad, in [0, π/2]).
    pub pennation_rad: f64,
}

/// Fascicle length and pennation of `mesh.chains[chain]` at nodal positions `x`
/// (the reference `mesh.nodes` or a deformed configuration).
///
/// The representative fascicle is the material line of nodes at mid-belly (s = S/2) and
/// mid-width (z = 0) from its origin to the central aponeurosis: the same material line
/// on every mesh level, so that its length converges with the mesh.
pub fn fascicle_geometry(mesh: &Mesh, x: &[[f64; 3]], chain: usize) -> FascicleGeometry {
    let c = &mesh.chains[chain];
    let length_mm = c
        .nodes
        .windows(2)
        .map(|w| norm(sub(x[w[1]], x[w[0]])))
        .sum();
    let (first, last) = match (c.nodes.first(), c.nodes.last()) {
        (Some(&a), Some(&b)) => (x[a], x[b]),
        _ => ([0.0; 3], [0.0; 3]),
    };
    let f = sub(last, first);
    let ap = sub(x[c.apo_nodes[1]], x[c.apo_nodes[0]]);
    let (fx, fy) = (f[0], f[1]);
    let (ax, ay) = (ap[0], ap[1]);
    let cross = ax * fy - ay * fx;
    let dot = ax * fx + ay * fy;
    FascicleGeometry {
        length_mm,
        pennation_rad: cross.abs().atan2(dot.abs()),
    }
}

/// Builds the TA mesh of refinement `level` (0–3); `three_heads` splits the compartments
/// into the paper's heads A (superficial half), B (deep half, z < 0), C (deep half, z > 0)
/// instead of "superficial" / "deep".
pub fn build_ta(level: u32, three_heads: bool, p: &TaParams) -> Result<TaModel, TaError> {
    build_ta_with(Divisions::of_level(level)?, three_heads, p)
}

/// [`build_ta`] with explicit element divisions (for convergence studies that refine
/// one direction at a time).
pub fn build_ta_with(dv: Divisions, three_heads: bool, p: &TaParams) -> Result<TaModel, TaError> {
    p.validate()?;
    dv.validate()?;
    let Divisions { n_s, n_y, n_z, n_t } = dv;

    // Superficial (h, cot) and deep (h_d, cot_d) halves; the deep slab is shifted
    // proximally by `shift` so that its fascicles end where the superficial ones do.
    let h = p.half_depth_mm(false);
    let h_d = p.half_depth_mm(true);
    let s_len = p.belly_length_mm();
    let w = p.width_mm;
    let t_ca = p.central_apo_thickness_mm();
    let t_sa = p.superficial_apo_thickness_mm;
    let cot = 1.0 / p.half_alpha0_deg(false).to_radians().tan();
    let cot_d = 1.0 / p.half_alpha0_deg(true).to_radians().tan();
    let shift = h_d * cot_d - h * cot;
    let l_ref = p.l_mt_ref_mm();
    let apo_end = p.apo_end_mm();

    // Belly node layers j (bottom → top): 0..=n_y deep muscle (j = 0 bone, j = n_y deep face
    // of the central aponeurosis), n_y+1..=2n_y+1 superficial muscle (n_y+1 superficial face
    // of the central aponeurosis, 2n_y+1 under the superficial aponeurosis), 2n_y+2 top.
    let nj = 2 * n_y + 3;
    let ni = n_s + 1;
    let nk = n_z + 1;
    let bnode = |i: usize, j: usize, k: usize| i + ni * (j + nj * k);
    let mut mesh = Mesh::default();
    for k in 0..nk {
        let z = -0.5 * w + w * k as f64 / n_z as f64;
        for j in 0..nj {
            for i in 0..ni {
                let s = s_len * i as f64 / n_s as f64;
                let (x, y) = if j <= n_y {
                    // Deep half: d = h_d at the bone (j = 0), 0 at the central aponeurosis.
                    let d = h_d * (n_y - j) as f64 / n_y as f64;
                    (s + (h_d - d) * cot_d - shift, -0.5 * t_ca - d)
                } else if j <= 2 * n_y + 1 {
                    let d = h * (2 * n_y + 1 - j) as f64 / n_y as f64;
                    (s + d * cot, 0.5 * t_ca + h - d)
                } else {
                    (s, 0.5 * t_ca + h + t_sa)
                };
                mesh.nodes.push([x, y, z]);
            }
        }
    }
    let tbase = mesh.nodes.len();
    // Tendon node columns it = 1..=n_t; column 0 is the belly's distal central-apo nodes.
    let tnode = |it: usize, jj: usize, k: usize| {
        if it == 0 {
            bnode(n_s, n_y + jj, k)
        } else {
            tbase + (it - 1) + n_t * (jj + 2 * k)
        }
    };
    for k in 0..nk {
        let z = -0.5 * w + w * k as f64 / n_z as f64;
        for jj in 0..2 {
            let y = if jj == 0 { -0.5 * t_ca } else { 0.5 * t_ca };
            for it in 1..=n_t {
                let x = apo_end + (l_ref - apo_end) * it as f64 / n_t as f64;
                mesh.nodes.push([x, y, z]);
            }
        }
    }

    mesh.compartments = if three_heads {
        vec!["A".into(), "B".into(), "C".into()]
    } else {
        vec!["superficial".into(), "deep".into()]
    };
    let deep_compartment = |k: usize| {
        if three_heads {
            if k < n_z / 2 {
                1
            } else {
                2
            }
        } else {
            1
        }
    };

    let hex_of = crate::mesh::structured_hex;
    let passive = |nodes: [usize; 8], tissue: Tissue| Hex {
        nodes,
        tissue,
        fibre: [1.0, 0.0, 0.0],
        l_opt: 0.0,
        compartment: None,
    };
    // Muscle hexes indexed [half][i][k] → list of hex ids from origin to insertion.
    // half 0 = superficial, 1 = deep.
    let mut columns: Vec<Vec<usize>> = vec![Vec::new(); 2 * n_s * n_z];
    let mut apo_hexes = Vec::new();
    let col = |half: usize, i: usize, k: usize| (half * n_s + i) * n_z + k;
    let bn = |i: usize, j: usize, k: usize| bnode(i, j, k);
    for k in 0..n_z {
        for j in 0..nj - 1 {
            for i in 0..n_s {
                let nodes = hex_of(&bn, i, j, k);
                let id = mesh.hexes.len();
                if j < n_y {
                    columns[col(1, i, k)].push(id);
                    mesh.hexes.push(Hex {
                        compartment: Some(deep_compartment(k)),
                        ..passive(nodes, Tissue::Muscle)
                    });
                } else if j == n_y {
                    apo_hexes.push(id);
                    mesh.hexes.push(passive(nodes, Tissue::CentralAponeurosis));
                } else if j <= 2 * n_y {
                    columns[col(0, i, k)].push(id);
                    mesh.hexes.push(Hex {
                        compartment: Some(0),
                        ..passive(nodes, Tissue::Muscle)
                    });
                } else {
                    mesh.hexes
                        .push(passive(nodes, Tissue::SuperficialAponeurosis));
                }
            }
        }
    }
    // Superficial columns were pushed bottom → top: reverse to run origin → insertion.
    for i in 0..n_s {
        for k in 0..n_z {
            columns[col(0, i, k)].reverse();
        }
    }
    let tn = |i: usize, j: usize, k: usize| tnode(i, j, k);
    let mut tendon_hexes = Vec::new();
    for k in 0..n_z {
        for it in 0..n_t {
            tendon_hexes.push(mesh.hexes.len());
            mesh.hexes
                .push(passive(hex_of(&tn, it, 0, k), Tissue::Tendon));
        }
    }

    // Active segments: origin-side face centre → aponeurosis-side face centre.
    let (i_mid, k_mid) = (n_s / 2, n_z / 2);
    let chain_of = |half: usize, i: usize, k: usize| (i == i_mid && k == k_mid).then_some(half);
    mesh.chains = vec![
        Chain {
            name: "superficial".into(),
            segments: Vec::new(),
            nodes: (n_y + 1..=2 * n_y + 1)
                .rev()
                .map(|j| bnode(i_mid, j, k_mid))
                .collect(),
            apo_nodes: [
                bnode(i_mid - 1, n_y + 1, k_mid),
                bnode(i_mid + 1, n_y + 1, k_mid),
            ],
        },
        Chain {
            name: "deep".into(),
            segments: Vec::new(),
            nodes: (0..=n_y).map(|j| bnode(i_mid, j, k_mid)).collect(),
            apo_nodes: [bnode(i_mid - 1, n_y, k_mid), bnode(i_mid + 1, n_y, k_mid)],
        },
    ];
    let col_vol: Vec<f64> = columns
        .iter()
        .map(|c| {
            c.iter()
                .map(|&e| hex_volume(&mesh.nodes, &mesh.hexes[e]))
                .sum()
        })
        .collect();
    let mut col_len = vec![0.0; columns.len()];
    let mut total_w = 0.0;
    for (ci, c) in columns.iter().enumerate() {
        let half = ci / (n_s * n_z);
        let (xa, xb) = if half == 0 { (1.0, -1.0) } else { (-1.0, 1.0) };
        for &e in c {
            let hx = &mesh.hexes[e];
            let a = hex_point(&mesh.nodes, hx, [0.0, xa, 0.0]);
            let b = hex_point(&mesh.nodes, hx, [0.0, xb, 0.0]);
            col_len[ci] += norm(sub(b, a));
        }
        total_w += col_vol[ci] / col_len[ci];
    }
    for half in 0..2 {
        let (xa, xb) = if half == 0 { (1.0, -1.0) } else { (-1.0, 1.0) };
        for i in 0..n_s {
            for k in 0..n_z {
                let ci = col(half, i, k);
                let area = p.pcsa_mm2 * (col_vol[ci] / col_len[ci]) / total_w;
                let chain = chain_of(half, i, k);
                for &e in &columns[ci] {
                    let hx = &mesh.hexes[e];
                    let a = hex_point(&mesh.nodes, hx, [0.0, xa, 0.0]);
                    let b = hex_point(&mesh.nodes, hx, [0.0, xb, 0.0]);
                    let d = sub(b, a);
                    let len = norm(d);
                    let compartment = hx.compartment.expect("muscle hex has a compartment");
                    mesh.hexes[e].fibre = [d[0] / len, d[1] / len, d[2] / len];
                    mesh.hexes[e].l_opt = p.l_opt_mm;
                    if let Some(c) = chain {
                        mesh.chains[c].segments.push(mesh.lines.len());
                    }
                    mesh.lines.push(LineElement {
                        host: e,
                        xi_a: [0.0, xa, 0.0],
                        xi_b: [0.0, xb, 0.0],
                        kind: LineKind::Active {
                            area,
                            l_opt: len * p.l_opt_mm / col_len[ci],
                            compartment,
                        },
                        chain,
                    });
                }
            }
        }
    }
    // One tendon line element along ξ through each host hex.
    let tendon_line = |host: usize, area: f64| LineElement {
        host,
        xi_a: [-1.0, 0.0, 0.0],
        xi_b: [1.0, 0.0, 0.0],
        kind: LineKind::Tendon { area },
        chain: None,
    };
    let tendon_area = p.tendon_csa_mm2 / n_z as f64;
    mesh.lines
        .extend(tendon_hexes.iter().map(|&e| tendon_line(e, tendon_area)));
    // The central aponeurosis is the intramuscular continuation of the tendon: its
    // collagen carries the same fibre law, with its own (measured) section.
    if p.apo_collagen_csa_mm2 > 0.0 {
        let area = p.apo_collagen_csa_mm2 / n_z as f64;
        mesh.lines
            .extend(apo_hexes.iter().map(|&e| tendon_line(e, area)));
    }

    let mut proximal: Vec<usize> = Vec::new();
    let mut bone: Vec<usize> = Vec::new();
    for k in 0..nk {
        for j in 0..nj {
            proximal.push(bnode(0, j, k));
        }
        for i in 0..ni {
            bone.push(bnode(i, 0, k));
        }
    }
    let mut fixed: Vec<usize> = proximal.iter().chain(bone.iter()).copied().collect();
    fixed.sort_unstable();
    fixed.dedup();
    proximal.sort_unstable();
    bone.sort_unstable();
    let mut tendon_end: Vec<usize> = (0..nk)
        .flat_map(|k| (0..2).map(move |jj| (jj, k)))
        .map(|(jj, k)| tnode(n_t, jj, k))
        .collect();
    tendon_end.sort_unstable();
    // The central aponeurosis' proximal end is part of "proximal_end" / "fixed"; a model that
    // lets the aponeurosis slide proximally can subtract this set.
    let apo_proximal: Vec<usize> = (0..nk)
        .flat_map(|k| [bnode(0, n_y, k), bnode(0, n_y + 1, k)])
        .collect();
    let apo_mid: Vec<usize> = (0..ni).map(|i| bnode(i, n_y + 1, k_mid)).collect();
    let apo_mid_deep: Vec<usize> = (0..ni).map(|i| bnode(i, n_y, k_mid)).collect();
    let ns = &mut mesh.node_sets;
    ns.insert("proximal_end".into(), proximal);
    ns.insert("bone".into(), bone);
    ns.insert("fixed".into(), fixed);
    ns.insert("tendon_end".into(), tendon_end);
    ns.insert("central_apo_mid".into(), apo_mid);
    ns.insert("central_apo_proximal".into(), apo_proximal);
    ns.insert("central_apo_mid_deep".into(), apo_mid_deep);

    Ok(TaModel {
        mesh,
        params: p.clone(),
        divisions: dv,
        l_mt_ref_mm: l_ref,
        theta_ref_deg: p.theta_ref_deg,
        line_of_action: [1.0, 0.0, 0.0],
        pcsa_mm2: p.pcsa_mm2,
        muscle_volume_mm3: s_len * (h + h_d) * w,
        belly_length_mm: s_len,
        superficial_thickness_mm: h,
        deep_thickness_mm: h_d,
        width_mm: w,
        central_apo_thickness_mm: t_ca,
        superficial_apo_thickness_mm: t_sa,
        tendon_csa_mm2: t_ca * w,
        apo_end_x_mm: apo_end,
        l0_mm: p.l0_mm,
        alpha0_deg: p.alpha0_deg,
        half_alpha0_deg: [p.half_alpha0_deg(false), p.half_alpha0_deg(true)],
    })
}
