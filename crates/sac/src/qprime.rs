//! Q′ (the seed's Alg. 4, Eq. 3.2–3.3): an extra population critic with Monte-Carlo dropout,
//! trained on the same batches as SAC's Q_pop, whose dropout posterior gives the design search a
//! σ(ξ). Nothing bootstraps from Q′: SAC's Q_pop and π_pop never read it.
//!
//! Q′ lives with the population networks only and has no test mode: every pass through it,
//! in training and in the design search, draws dropout masks from [`QPrimeCritic::dropout`].
//! The pop→ind copy ([`crate::Sac::copy_from`]) does not know it exists, so it cannot switch
//! its dropout off (the trap of the reference implementation).
//!
//! With `concrete` set (Gal, Hron & Kendall 2017, the seed's future work), the rate of each
//! dropped layer is learned: the U loss passes use concrete dropout's relaxed masks, the loss
//! adds its regulariser, and Adam also steps the logits. Every other pass (the target passes
//! and the design search) draws Bernoulli masks with the learned rates ([`QPrimeCritic::dropout`]).

use coadapt_nn::{
    ConcreteDropout, ConcreteSpec, DropoutMasks, DropoutRates, DropoutSpec, FlatAdam, Grads, Matrix, Mlp, NamedTensor, RelaxedMasks,
    TensorMap,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::buffer::Batch;
use crate::critic::{Critic, TargetUpdate, q_spec};
use crate::loss::{q_input, soft_targets};
use crate::mc::{LossScratch, PassScratch, Redrawn, Relaxed, loss_passes, mean_prediction};
use crate::policy::{Policy, PolicySample, fill_normal};
use crate::{SacError, SacParams};
use coadapt_params::{Check, Invalid, Valid, require};

/// Q′ settings. Its widths, init, learning rate, gradient clamp, discount, reward scale and α
/// are SAC's ([`SacParams`]), so Q′ regresses to the same soft Bellman target as Q_pop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QPrimeParams {
    /// Dropout probability p of the hidden units, in [0, 1). p = 0 is the control run: every
    /// pass is the same net, so σ ≡ 0 exactly. With `concrete`, the initial rate of every dropped
    /// layer, in (0, 1).
    pub p: f32,
    /// Whether the last hidden layer has dropout too (`false` keeps it dropout-free).
    pub last_hidden_dropout: bool,
    /// U: stochastic passes of Q′ on (s, a) per update, each regressed to the same targets;
    /// their gradients are averaged. At least 1.
    pub loss_passes: usize,
    /// T: stochastic passes of the Q′ target net on (s′, a′) averaged into the target value.
    /// At least 1.
    pub target_passes: usize,
    /// How the Q′ target net follows Q′.
    pub target_update: TargetUpdate,
    /// Concrete dropout: learn each dropped layer's rate, from `p`, through relaxed masks and
    /// the paper's regulariser. Absent: `p` stays fixed. In TOML:
    /// `concrete = { temperature = 0.1, weight_regularizer = 1e-6, dropout_regularizer = 1e-5 }`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub concrete: Option<ConcreteSpec>,
}

impl Default for QPrimeParams {
    fn default() -> Self {
        Self {
            p: 0.2,
            last_hidden_dropout: true,
            loss_passes: 1,
            target_passes: 1,
            target_update: TargetUpdate::Soft { tau: 0.005 },
            concrete: None,
        }
    }
}

impl QPrimeParams {
    /// The dropout of every Q′ pass.
    pub fn dropout(&self) -> DropoutSpec {
        DropoutSpec { p: self.p, last_hidden: self.last_hidden_dropout }
    }
}

impl Check for QPrimeParams {
    /// Checks every field; the error names the first field out of range.
    fn validate(&self) -> Result<(), Invalid> {
        require((0.0..1.0).contains(&self.p), "p", self.p, "in [0, 1)")?;
        require(self.loss_passes >= 1, "loss_passes", self.loss_passes, "at least 1")?;
        require(self.target_passes >= 1, "target_passes", self.target_passes, "at least 1")?;
        self.target_update.validate()?;
        if let Some(spec) = &self.concrete {
            require(self.p > 0.0, "p", self.p, "in (0, 1) with concrete dropout (the initial rate)")?;
            spec.validate()?;
        }
        Ok(())
    }
}

/// Concrete dropout's state: the logits, their optimiser, and the scratch of the loss passes.
#[derive(Clone, Debug)]
struct Concrete {
    dropout: ConcreteDropout,
    adam: FlatAdam,
    grad_logits: Vec<f32>,
    masks: RelaxedMasks,
}

impl Concrete {
    /// Clamps the logits' gradients as the weights' and takes one Adam step.
    fn step(&mut self, clamp: f32) {
        let grads = &mut self.grad_logits;
        grads.iter_mut().for_each(|g| *g = g.clamp(-clamp, clamp));
        self.adam.step(self.dropout.logits_mut(), grads);
    }
}

/// Checkpoint prefix of the logits' Adam moments.
const LOGIT_ADAM: &str = "adam.q_prime.dropout_logit";

/// Scratch of an update, kept so that steady state allocates nothing.
#[derive(Clone, Debug, Default)]
struct Workspace {
    noise: Matrix,
    pi_next: PolicySample,
    q_in: Matrix,
    q_in_next: Matrix,
    masks: Option<DropoutMasks>,
    target_scratch: PassScratch,
    next_value: Matrix,
    targets: Vec<f32>,
    loss: LossScratch,
    grads: Option<Grads>,
}

/// The Q′ network, its target net and its Adam. Checkpoint names: `q_prime.*`,
/// `q_prime_target.*`, `adam.q_prime.*`; with concrete dropout also the logits
/// `q_prime.fc{l}.dropout_logit` (hidden layer `l`'s output is dropped) and their Adam
/// `adam.q_prime.dropout_logit.*`.
#[derive(Clone, Debug)]
pub struct QPrimeCritic {
    params: QPrimeParams,
    sac: SacParams,
    critic: Critic,
    concrete: Option<Concrete>,
    /// The rates of the Bernoulli passes: `p`, or the learned ones.
    rates: DropoutRates,
    ws: Workspace,
}

impl QPrimeCritic {
    /// A fresh Q′ for `obs_dim` observations and `act_dim` actions, shaped as SAC's Q nets; its
    /// target starts as an exact copy.
    pub fn new(params: &Valid<QPrimeParams>, sac: &Valid<SacParams>, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let critic = Critic::new(&q_spec(sac, obs_dim, act_dim), sac.q_lr, sac.precision, rng);
        let mut rates = DropoutRates::Uniform(params.dropout());
        let concrete = params.concrete.map(|spec| {
            let dropout =
                ConcreteDropout::new(spec, &critic.net, params.p, params.last_hidden_dropout).expect("checked by QPrimeParams::check");
            dropout.write_rates(&mut rates);
            Concrete {
                adam: FlatAdam::new(dropout.logits().len(), sac.q_lr),
                grad_logits: vec![0.0; dropout.logits().len()],
                masks: RelaxedMasks::new(),
                dropout,
            }
        });
        Self { params: (**params).clone(), sac: (**sac).clone(), critic, concrete, rates, ws: Workspace::default() }
    }

    /// The Q′ network.
    pub fn net(&self) -> &Mlp {
        &self.critic.net
    }

    /// The dropout of every Bernoulli pass through Q′ (never switched off): `p` on every
    /// dropped layer, or the learned rates with concrete dropout.
    pub fn dropout(&self) -> DropoutRates {
        self.rates.clone()
    }

    /// `(hidden layer, p)` of each dropped layer as concrete dropout has learned them; `None`
    /// when the rate is fixed.
    pub fn rates(&self) -> Option<Vec<(usize, f32)>> {
        self.concrete.as_ref().map(|c| c.dropout.rates())
    }

    /// Sets the learning rate to `scale` × SAC's `q_lr` (the divergence guard's smaller step).
    pub fn set_lr_scale(&mut self, scale: f32) {
        self.critic.adam.lr = self.sac.q_lr * scale;
        // The dropout logits' optimiser too: a rollback that left it at full rate would keep
        // stepping the rates as fast as the step that diverged.
        if let Some(c) = &mut self.concrete {
            c.adam.lr = self.sac.q_lr * scale;
        }
    }

    /// Updates done.
    pub fn updates(&self) -> u64 {
        self.critic.adam.step_count()
    }

    /// One Q′ update on `batch` (Eq. 3.2), after SAC's own update on the same batch:
    ///
    /// - a′ ~ π_pop(·|s′), noise from `rng`;
    /// - V̄(s′, a′) = mean of T passes of the Q′ target net, each with per-sample masks;
    /// - y = reward_scale·r + (1 − terminal)·γ·(V̄ − α log π(a′|s′)) (SAC's [`soft_targets`]);
    /// - U passes of Q′ on (s, a), each with fresh per-sample masks, loss `mean((Q′ − y)²)`;
    ///   the gradients of the U losses are averaged, clamped and stepped with Adam;
    /// - with concrete dropout the U masks are relaxed ones, the regulariser is added to the
    ///   loss once, and the logits are stepped too; the target passes use the learned rates;
    /// - then the target update.
    ///
    /// Returns the mean loss of the U passes (`losses/q_prime`; without the regulariser).
    ///
    /// # Panics
    /// When the batch or policy is shaped for other dimensions.
    pub fn update(&mut self, batch: &Batch, policy: &Policy, rng: &mut impl Rng) -> f32 {
        let (p, sac, ws, rates) = (&self.params, &self.sac, &mut self.ws, &self.rates);
        let Critic { net, target, .. } = &mut self.critic;
        let mut concrete = self.concrete.as_mut();
        let rows = batch.len();
        fill_normal(&mut ws.noise, rows, policy.act_dim(), rng);
        policy.sample_no_grad(&batch.next_obs, &ws.noise, &mut ws.pi_next);
        q_input(&batch.next_obs, &ws.pi_next.actions, &mut ws.q_in_next);
        q_input(&batch.obs, &batch.actions, &mut ws.q_in);

        // Allocated from a fixed stream, so that `rng` sees the same draws on the first update
        // of a fresh or a just-loaded Q′ (exact resume); every pass redraws the masks from `rng`.
        let masks = ws.masks.get_or_insert_with(|| DropoutMasks::sample_rates(rates, net, rows, &mut ChaCha8Rng::seed_from_u64(0)));
        let mut bernoulli = Redrawn { masks, rates, rng };
        mean_prediction(target, &ws.q_in_next, p.target_passes, &mut bernoulli, &mut ws.next_value, &mut ws.target_scratch);
        soft_targets(
            &batch.rewards,
            &batch.terminals,
            &ws.next_value.data,
            &ws.pi_next.log_prob,
            sac.discount,
            sac.alpha,
            sac.reward_scale,
            &mut ws.targets,
        );

        let grads = ws.grads.get_or_insert_with(|| Grads::zeros_like(net));
        grads.zero();
        let (x, targets, u) = (&ws.q_in, &ws.targets, p.loss_passes);
        let (loss, _) = match concrete.as_deref_mut() {
            Some(Concrete { dropout, masks, grad_logits, .. }) => {
                grad_logits.fill(0.0);
                let mut relaxed = Relaxed { dropout, masks, grad_logits, rng: bernoulli.rng };
                loss_passes(net, x, targets, u, &mut relaxed, &mut ws.loss, grads)
            }
            None => loss_passes(net, x, targets, u, &mut bernoulli, &mut ws.loss, grads),
        };
        if let Some(c) = concrete {
            c.dropout.regularizer(net, grads, &mut c.grad_logits);
            c.step(sac.grad_clamp);
            c.dropout.write_rates(&mut self.rates);
        }
        self.critic.step(grads, sac.grad_clamp, p.target_update);
        loss
    }

    /// Every network and optimiser tensor, for checkpoints.
    pub fn named_tensors(&self) -> Vec<NamedTensor<'_>> {
        let mut t = self.critic.named_tensors("q_prime");
        if let Some(c) = &self.concrete {
            t.extend(c.dropout.named_tensors("q_prime"));
            t.extend(c.adam.named_tensors(LOGIT_ADAM));
        }
        t
    }

    /// Loads what [`QPrimeCritic::named_tensors`] wrote, all or nothing.
    pub fn load_named(&mut self, tensors: &TensorMap) -> Result<(), SacError> {
        let mut concrete = self.concrete.clone();
        if let Some(c) = &mut concrete {
            c.dropout.load_named("q_prime", tensors)?;
            c.adam.load_named(LOGIT_ADAM, tensors)?;
        }
        self.critic.load_named("q_prime", tensors)?;
        if let Some(c) = &concrete {
            c.dropout.write_rates(&mut self.rates);
        }
        self.concrete = concrete;
        Ok(())
    }
}
