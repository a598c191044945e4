//! The muscle's dynamic state as bytes: `Muscle::save_state` / `Muscle::load_state`, in
//! the crate's one state format (`crate::codec`, content `Muscle`).

use super::{Inputs, ModelError, Muscle, Outputs};
use crate::codec::{self, CodecError, Content, Writer};
use crate::simulation::{BodyState, StepReport};

/// Layout version of the muscle state payload (`crate::codec`, content `Muscle`).
const MUSCLE_STATE_VERSION: u32 = 4;

impl Muscle {
    /// Serialises the complete dynamic state (bit-exact round trip) in the crate's state
    /// format (`crate::codec`, content `Muscle`).
    pub fn save_state(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.f64(self.time);
        w.f64(self.bc_mm);
        let st = self.sim.state();
        w.vec(&st.u);
        w.f64(st.hist.dt);
        for l in &st.hist.levels {
            w.vec(l);
        }
        w.f64(st.next_step);
        w.u64(st.memory.len() as u64);
        // A flag and a value per fibre: no NaN stands for a missing memory.
        for m in &st.memory {
            w.flag(m.is_some());
            w.f64(m.unwrap_or(0.0));
        }
        w.vec(&st.lambda);
        w.vec(&st.activation);
        // The converged state's reaction and diagnostics (they depend on the load of the
        // step that produced it, which is not part of the state).
        let basic = self.cache.clone().unwrap_or_else(|| Outputs {
            tendon_force: self.sim.sys.reaction(&self.tendon_end, [1.0, 0.0, 0.0]),
            volume_error: self.sim.max_volume_error(),
            iterations: self.last.iterations as u64,
            factorizations: self.last.factorizations as u64,
            ..Outputs::default()
        });
        w.f64(basic.tendon_force);
        w.f64(basic.volume_error);
        w.u64(basic.iterations);
        w.u64(basic.factorizations);
        w.flag(self.inputs.is_some());
        if let Some(i) = &self.inputs {
            w.f64(i.mtu_length);
            w.f64(i.mtu_velocity);
            w.f64(i.activation);
            w.vec(&i.drives);
        }
        w.seal(Content::Muscle, MUSCLE_STATE_VERSION)
    }

    /// Restores a state written by `save_state` of an instance with the same config.
    /// Corrupted or truncated bytes give `Err(BadState)` and leave the state unchanged.
    pub fn load_state(&mut self, b: &[u8]) -> Result<(), ModelError> {
        self.read_state(b)
            .map_err(|e| ModelError::BadState(e.to_string()))
    }

    fn read_state(&mut self, b: &[u8]) -> Result<(), StateReadError> {
        let mut r = codec::open(b, Content::Muscle, MUSCLE_STATE_VERSION)?;
        let (time, bc_mm) = (r.f64()?, r.f64()?);
        let u = r.vec()?;
        let dt = r.f64()?;
        let levels = [r.vec()?, r.vec()?, r.vec()?];
        let next_step = r.f64()?;
        let nm = r.u64()? as usize;
        if nm != self.sim.memory.len() {
            return Err(StateReadError::OtherMesh);
        }
        let mut memory = Vec::with_capacity(nm);
        for _ in 0..nm {
            let some = r.flag()?;
            let v = r.f64()?;
            memory.push(match some {
                false => None,
                true if v.is_finite() => Some(v),
                true => return Err(StateReadError::NonFinite),
            });
        }
        let lambda = r.vec()?;
        let activation = r.vec()?;
        let (tendon_force, volume_error) = (r.f64()?, r.f64()?);
        let (iterations, factorizations) = (r.u64()?, r.u64()?);
        let inputs = match r.flag()? {
            false => None,
            true => Some(Inputs {
                mtu_length: r.f64()?,
                mtu_velocity: r.f64()?,
                activation: r.f64()?,
                drives: r.vec()?,
            }),
        };
        r.finish()?;
        let all_finite = [time, bc_mm, dt].iter().all(|v| v.is_finite())
            && [&u, &lambda]
                .into_iter()
                .chain(&levels)
                .all(|v| v.iter().all(|x| x.is_finite()));
        if !all_finite || dt <= 0.0 || !(next_step.is_finite() && next_step >= 0.0) {
            return Err(StateReadError::NonFinite);
        }
        let st = BodyState {
            u,
            hist: crate::integrator::History { levels, dt },
            memory,
            lambda,
            activation,
            next_step,
        };
        self.sim
            .set_state(&st)
            .map_err(|e| StateReadError::Mismatch(e.to_string()))?;
        self.time = time;
        self.bc_mm = bc_mm;
        self.inputs = inputs;
        self.last = StepReport {
            iterations: iterations as usize,
            factorizations: factorizations as usize,
            ..StepReport::default()
        };
        self.cache = Some(Outputs::basic(
            tendon_force,
            volume_error,
            iterations,
            factorizations,
        ));
        Ok(())
    }
}

/// Why bytes are not a state of this muscle.
#[derive(Debug)]
enum StateReadError {
    Codec(CodecError),
    OtherMesh,
    NonFinite,
    Mismatch(String),
}

impl From<CodecError> for StateReadError {
    fn from(e: CodecError) -> Self {
        StateReadError::Codec(e)
    }
}

impl std::fmt::Display for StateReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StateReadError::Codec(e) => write!(f, "{e}"),
            StateReadError::OtherMesh => write!(f, "state belongs to a different mesh"),
            StateReadError::NonFinite => write!(f, "non-finite values"),
            StateReadError::Mismatch(e) => write!(f, "{e}"),
        }
    }
}
