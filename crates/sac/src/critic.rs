//! One extra critic with its target net and Adam: the building block of Q′ and the ensemble.
//! These critics only learn from the population batches; nothing in [`crate::Sac`] reads them.

use coadapt_nn::{Adam, Grads, Mlp, MlpSpec, NamedTensor, Precision, TensorMap};
use rand::Rng;

use crate::{SacError, SacParams};

/// The shape and init of SAC's Q nets (`obs ++ action → 1`), which the extra critics share.
pub(crate) fn q_spec(sac: &SacParams, obs_dim: usize, act_dim: usize) -> MlpSpec {
    MlpSpec {
        input: obs_dim + act_dim,
        hidden: sac.q_hidden.clone(),
        output: 1,
        hidden_bias: sac.hidden_bias_init,
        last_init: sac.q_last_init,
    }
}

/// A Q net, its target and its optimiser. The target starts as an exact copy of the net.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Critic {
    pub net: Mlp,
    pub target: Mlp,
    pub adam: Adam,
}

impl Critic {
    pub fn new(spec: &MlpSpec, lr: f32, precision: Precision, rng: &mut impl Rng) -> Self {
        let net = Mlp::new(spec, rng).with_precision(precision);
        let adam = Adam::new(&net, lr);
        Self {
            target: net.clone(),
            net,
            adam,
        }
    }

    /// Clamps `grads` elementwise to `±clamp` and takes one Adam step.
    pub fn step(&mut self, grads: &mut Grads, clamp: f32) {
        grads.clamp(clamp);
        self.adam.step(&mut self.net, grads);
    }

    /// `"{name}.*"`, `"{name}_target.*"` and `"adam.{name}.*"`.
    pub fn named_tensors(&self, name: &str) -> Vec<NamedTensor<'_>> {
        let mut t = self.net.named_tensors(name);
        t.extend(self.target.named_tensors(&format!("{name}_target")));
        t.extend(self.adam.named_tensors(&format!("adam.{name}")));
        t
    }

    /// Loads what [`Critic::named_tensors`] wrote, all or nothing.
    pub fn load_named(&mut self, name: &str, tensors: &TensorMap) -> Result<(), SacError> {
        let mut loaded = self.clone();
        loaded.net.load_named(name, tensors)?;
        loaded
            .target
            .load_named(&format!("{name}_target"), tensors)?;
        loaded.adam.load_named(&format!("adam.{name}"), tensors)?;
        *self = loaded;
        Ok(())
    }
}
