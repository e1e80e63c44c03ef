//! SAC's settings ([`SacParams`]) and their validation.

use coadapt_nn::Precision;
use serde::{Deserialize, Serialize};

use crate::critic::TargetUpdate;
use crate::dropout::CriticDropout;
use coadapt_params::{Check, Invalid, require};

/// SAC settings; the defaults are rlkit's as the reference (Luck et al. 2019) uses them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacParams {
    /// Hidden ReLU layer widths of each Q network.
    pub q_hidden: Vec<usize>,
    /// Hidden ReLU layer widths of the policy network.
    pub policy_hidden: Vec<usize>,
    /// Arithmetic of every network's matrix products: `"f32"`, `"bf16"` (bf16 operands with
    /// fp32 accumulation on AMX, or on AVX512-BF16 where the CPU has no AMX, for the products
    /// at least 16 wide; fp32 on a CPU with neither) or `"auto"` (bf16 where the CPU has AMX,
    /// else f32). Weights, Adam state, targets and
    /// checkpoints stay fp32 at every precision, so a checkpoint loads under any of them.
    pub precision: Precision,
    /// Adam learning rate of the Q networks.
    pub q_lr: f32,
    /// Adam learning rate of the policy.
    pub policy_lr: f32,
    /// Discount γ of the soft Bellman target.
    pub discount: f32,
    /// Factor on the rewards in the target.
    pub reward_scale: f32,
    /// Fixed entropy temperature α (no automatic tuning).
    pub alpha: f32,
    /// Polyak coefficient τ of the soft target update, done after every update.
    pub tau: f32,
    /// Gradients are clamped elementwise to `[-grad_clamp, grad_clamp]` before each Adam step.
    pub grad_clamp: f32,
    /// Initial value of every hidden bias (rlkit: 0.1).
    pub hidden_bias_init: f32,
    /// Q output weights and bias start uniform in `±q_last_init` (rlkit: 3e-3).
    pub q_last_init: f32,
    /// Policy output weights and bias start uniform in `±policy_last_init` (rlkit: 1e-3).
    pub policy_last_init: f32,
    /// When set, each target net becomes an exact copy of its critic every this many updates
    /// instead of the τ-average after each (the seed's hard target update; at least 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hard_target_every: Option<u64>,
    /// MC dropout inside Q1 and Q2: the probabilistic critic (`[sac.dropout]`). Absent:
    /// deterministic critics.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropout: Option<CriticDropout>,
}

/// Widest hidden layer a config may ask for.
const MAX_WIDTH: usize = 1 << 16;

impl Default for SacParams {
    fn default() -> Self {
        Self {
            q_hidden: vec![200; 3],
            policy_hidden: vec![200; 3],
            precision: Precision::F32,
            q_lr: 3e-4,
            policy_lr: 3e-4,
            discount: 0.99,
            reward_scale: 1.0,
            alpha: 0.01,
            tau: 0.005,
            grad_clamp: 1.0,
            hidden_bias_init: 0.1,
            q_last_init: 3e-3,
            policy_last_init: 1e-3,
            hard_target_every: None,
            dropout: None,
        }
    }
}

impl SacParams {
    /// How every target net of the twin critics (and of the ensemble members) follows its
    /// critic: a hard copy every `hard_target_every` updates when set, else Polyak τ.
    pub fn target_update(&self) -> TargetUpdate {
        match self.hard_target_every {
            Some(every) => TargetUpdate::Hard { every },
            None => TargetUpdate::Soft { tau: self.tau },
        }
    }
}

impl Check for SacParams {
    /// Checks every field; the error names the first field out of range.
    fn validate(&self) -> Result<(), Invalid> {
        // The upper bound turns a typo such as `[2000000000]` into an error, not an abort on
        // allocation.
        let widths_ok = |w: &[usize]| w.iter().all(|&n| (1..=MAX_WIDTH).contains(&n));
        require(widths_ok(&self.q_hidden), "q_hidden", format!("{:?}", self.q_hidden), "widths in 1..=65536")?;
        require(widths_ok(&self.policy_hidden), "policy_hidden", format!("{:?}", self.policy_hidden), "widths in 1..=65536")?;
        let positive = |v: f32| v.is_finite() && v > 0.0;
        require(positive(self.q_lr), "q_lr", self.q_lr, "finite and > 0")?;
        require(positive(self.policy_lr), "policy_lr", self.policy_lr, "finite and > 0")?;
        require((0.0..=1.0).contains(&self.discount), "discount", self.discount, "in [0, 1]")?;
        require(self.reward_scale.is_finite(), "reward_scale", self.reward_scale, "finite")?;
        require(self.alpha.is_finite() && self.alpha >= 0.0, "alpha", self.alpha, "finite and >= 0")?;
        require(self.tau > 0.0 && self.tau <= 1.0, "tau", self.tau, "in (0, 1]")?;
        require(self.grad_clamp > 0.0, "grad_clamp", self.grad_clamp, "> 0 (inf: no clamping)")?;
        require(self.hidden_bias_init.is_finite(), "hidden_bias_init", self.hidden_bias_init, "finite")?;
        let init_ok = |v: f32| v.is_finite() && v >= 0.0;
        require(init_ok(self.q_last_init), "q_last_init", self.q_last_init, "finite and >= 0")?;
        require(init_ok(self.policy_last_init), "policy_last_init", self.policy_last_init, "finite and >= 0")?;
        if let Some(every) = self.hard_target_every {
            require(every >= 1, "hard_target_every", every, "at least 1")?;
        }
        if let Some(d) = &self.dropout {
            d.validate()?;
        }
        Ok(())
    }
}
