//! What an instance steps: the full finite-element muscle or its reduced-order model
//! (`model.order`), behind one interface.

use std::path::Path;

use crate::model::{InputRates, Inputs, ModelConfig, ModelError, Muscle, OutputSet, Outputs};
use crate::params::ModelOrder;
use crate::rom::ReducedMuscle;

/// The folder of the FMU's resources that holds the trained reduced models.
pub const ROM_DIR: &str = "rom";

pub enum Body {
    Full(Box<Muscle>),
    Reduced(Box<ReducedMuscle>),
}

impl Body {
    /// The model `cfg.order` asks for; a reduced one is read from `resources/rom/`.
    pub fn build(cfg: &ModelConfig, resources: Option<&Path>) -> Result<Body, ModelError> {
        match cfg.order {
            ModelOrder::Full => Ok(Body::Full(Box::new(Muscle::new(cfg)?))),
            ModelOrder::Reduced => {
                let dir = resources.ok_or_else(|| {
                    ModelError::InvalidParameter(
                        "model.order = reduced needs the FMU's resources folder (the trained \
                         models are in resources/rom/), and the importer gave no usable \
                         fmuResourceLocation"
                            .into(),
                    )
                })?;
                let m = ReducedMuscle::from_dir(cfg, &dir.join(ROM_DIR))?;
                Ok(Body::Reduced(Box::new(m)))
            }
        }
    }

    /// One line for the log: the mesh, and for a reduced model its file and size.
    pub fn describe(&self) -> String {
        match self {
            Body::Full(m) => format!(
                "full model: mesh level {}, {} elements, compartments {:?}",
                m.config().mesh_level,
                m.simulation().sys.mesh.hexes.len(),
                m.compartment_names()
            ),
            Body::Reduced(r) => format!(
                "reduced model from resources/{ROM_DIR}/{}: {} + {} modes, {} of {} elements \
                 (mesh level {}), compartments {:?}",
                r.source(),
                r.rom().basis().k(),
                r.rom().basis().kp(),
                r.rom().sampled_elements(),
                r.muscle().simulation().sys.mesh.hexes.len(),
                r.config().mesh_level,
                r.compartment_names()
            ),
        }
    }

    pub fn config(&self) -> &ModelConfig {
        match self {
            Body::Full(m) => m.config(),
            Body::Reduced(r) => r.config(),
        }
    }

    /// Whether it assembles on the parallel pool (the full finer meshes).
    pub fn parallel(&self) -> bool {
        match self {
            Body::Full(m) => m.simulation().sys.parallel,
            Body::Reduced(_) => false,
        }
    }

    pub fn reset(&mut self) {
        match self {
            Body::Full(m) => m.reset(),
            Body::Reduced(r) => r.reset(),
        }
    }

    pub fn compartment_names(&self) -> Vec<String> {
        match self {
            Body::Full(m) => m.compartment_names(),
            Body::Reduced(r) => r.compartment_names(),
        }
    }

    pub fn initialize(&mut self, u: &Inputs) -> Result<(), ModelError> {
        match self {
            Body::Full(m) => m.initialize(u),
            Body::Reduced(r) => r.initialize(u),
        }
    }

    pub fn step_ramped(
        &mut self,
        t: f64,
        h: f64,
        u: &Inputs,
        rates: &InputRates,
    ) -> Result<(), ModelError> {
        match self {
            Body::Full(m) => m.step_ramped(t, h, u, rates),
            Body::Reduced(r) => r.step_ramped(t, h, u, rates),
        }
    }

    pub fn outputs_selected(&mut self, sel: OutputSet) -> Outputs {
        match self {
            Body::Full(m) => m.outputs_selected(sel),
            Body::Reduced(r) => r.outputs_selected(sel),
        }
    }

    /// What the last initialisation or step did that the host should hear about (the
    /// reduced model's fallback to the full one); taken once.
    pub fn take_notice(&mut self) -> Option<String> {
        match self {
            Body::Full(_) => None,
            Body::Reduced(r) => r.take_notice(),
        }
    }

    pub fn save_state(&self) -> Vec<u8> {
        match self {
            Body::Full(m) => m.save_state(),
            Body::Reduced(r) => r.save_state(),
        }
    }

    pub fn load_state(&mut self, b: &[u8]) -> Result<(), ModelError> {
        match self {
            Body::Full(m) => m.load_state(b),
            Body::Reduced(r) => r.load_state(b),
        }
    }
}
