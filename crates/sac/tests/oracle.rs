//! ORACLE: SAC updates compared with the same updates written in candle and differentiated by
//! candle's autograd in float64, following rlkit's `SoftActorCritic.train_from_torch` line by
//! line (same initial weights, batches and reparameterisation noise). Adam is the torch formula,
//! written out here independently of coadapt-nn's.
//!
//! Why float64: the policy gradient at rlkit's init (outputs ±1e-3) sums many nearly cancelling
//! terms; candle in float32, which computes log N(u; m, s) from (u − m)/s as rlkit does, is then
//! off by up to 7e-3 (relative to the tensor's largest entry) in the policy's hidden layers,
//! while coadapt-sac's closed form (−ε²/2 − log s) agrees with float64 to 6e-7. The float64
//! oracle is the truth both are measured against.

use coadapt_params::Check;
use std::collections::BTreeMap;

use candle_core::{DType, Device, Tensor, Var};
use coadapt_nn::{Grads, Matrix, Mlp};
use coadapt_sac::{Batch, Noise, PolicySample, Sac, SacParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

type Res<T> = candle_core::Result<T>;

const OBS: usize = 23;
const ACT: usize = 6;
const ROWS: usize = 256;

fn tensor(data: &[f32], shape: (usize, usize)) -> Res<Tensor> {
    Tensor::from_slice(data, shape, &Device::Cpu)?.to_dtype(DType::F64)
}

fn matrix(m: &Matrix) -> Res<Tensor> {
    tensor(&m.data, (m.rows, m.cols))
}

fn column(v: &[f32]) -> Res<Tensor> {
    tensor(v, (v.len(), 1))
}

fn values(t: &Tensor) -> Res<Vec<f64>> {
    t.flatten_all()?.to_vec1::<f64>()
}

/// A net as float64 candle variables, named as the checkpoint keys.
struct Net {
    prefix: String,
    layers: Vec<(Var, Var)>,
}

impl Net {
    fn from(prefix: &str, mlp: &Mlp) -> Res<Self> {
        let layers = mlp
            .layers()
            .iter()
            .map(|l| {
                let w = tensor(&l.weight.data, (l.weight.rows, l.weight.cols))?;
                let b = Tensor::from_slice(&l.bias, l.bias.len(), &Device::Cpu)?.to_dtype(DType::F64)?;
                Ok((Var::from_tensor(&w)?, Var::from_tensor(&b)?))
            })
            .collect::<Res<_>>()?;
        Ok(Self { prefix: prefix.into(), layers })
    }

    /// rlkit's `Mlp.forward`: ReLU hidden layers, linear output.
    fn forward(&self, x: &Tensor) -> Res<Tensor> {
        let mut h = x.clone();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            h = h.matmul(&w.as_tensor().t()?)?.broadcast_add(b.as_tensor())?;
            if i + 1 < self.layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    /// `(name, variable)` for every parameter, in checkpoint order and names.
    fn params(&self) -> Vec<(String, &Var)> {
        let n = self.layers.len();
        let mut out = Vec::new();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let layer = if i + 1 == n { "last_fc".to_string() } else { format!("fc{i}") };
            out.push((format!("{}.{layer}.weight", self.prefix), w));
            out.push((format!("{}.{layer}.bias", self.prefix), b));
        }
        out
    }
}

/// rlkit's `TanhGaussianPolicy.forward(obs, reparameterize=True, return_log_prob=True)` with
/// the given standard-normal noise: (action, log_prob).
fn policy_sample(policy: &Net, obs: &Tensor, eps: &Tensor) -> Res<(Tensor, Tensor)> {
    let out = policy.forward(obs)?;
    let mean = out.narrow(1, 0, ACT)?;
    let log_std = out.narrow(1, ACT, ACT)?.clamp(-20f64, 2f64)?;
    let std = log_std.exp()?;
    let pre_tanh = (&mean + (&std * eps)?)?;
    let action = pre_tanh.tanh()?;
    // TanhNormal.log_prob: Normal(mean, std).log_prob(pre_tanh) − log(1 − tanh² + 1e-6).
    let z = ((&pre_tanh - &mean)? / &std)?;
    let normal = ((z.sqr()? * -0.5)? - &log_std)?.affine(1.0, -0.5 * (2.0 * std::f64::consts::PI).ln())?;
    let correction = (action.sqr()?.affine(-1.0, 1.0)? + 1e-6)?.log()?;
    let log_prob = (normal - correction)?.sum_keepdim(1)?;
    Ok((action, log_prob))
}

fn q_value(q: &Net, obs: &Tensor, act: &Tensor) -> Res<Tensor> {
    q.forward(&Tensor::cat(&[obs, act], 1)?)
}

/// torch.optim.Adam's moments of one parameter.
struct Moments {
    m: Vec<f64>,
    v: Vec<f64>,
}

/// The whole rlkit SAC state in candle.
struct Oracle {
    q1: Net,
    q2: Net,
    q1_target: Net,
    q2_target: Net,
    policy: Net,
    adam: BTreeMap<String, Moments>,
    t: i32,
    params: SacParams,
}

impl Oracle {
    fn new(sac: &Sac) -> Res<Self> {
        Ok(Self {
            q1: Net::from("q1", &sac.q1.net)?,
            q2: Net::from("q2", &sac.q2.net)?,
            q1_target: Net::from("q1_target", &sac.q1.target)?,
            q2_target: Net::from("q2_target", &sac.q2.target)?,
            policy: Net::from("policy", &sac.policy.net)?,
            adam: BTreeMap::new(),
            t: 0,
            params: sac.params().clone(),
        })
    }

    /// One `train_from_torch` step; returns (q1 loss, q2 loss, policy loss).
    fn update(&mut self, batch: &Batch, noise: &Noise) -> Res<[f64; 3]> {
        let p = self.params.clone();
        let (alpha, discount, reward_scale) = (f64::from(p.alpha), f64::from(p.discount), f64::from(p.reward_scale));
        let (obs, actions, next_obs) = (matrix(&batch.obs)?, matrix(&batch.actions)?, matrix(&batch.next_obs)?);
        let (rewards, terminals) = (column(&batch.rewards)?, column(&batch.terminals)?);

        // Policy loss.
        let (new_actions, log_pi) = policy_sample(&self.policy, &obs, &matrix(&noise.obs)?)?;
        let q_new = q_value(&self.q1, &obs, &new_actions)?.minimum(&q_value(&self.q2, &obs, &new_actions)?)?;
        let policy_loss = ((log_pi * alpha)? - q_new)?.mean_all()?;

        // Q losses against a detached target.
        let q1_pred = q_value(&self.q1, &obs, &actions)?;
        let q2_pred = q_value(&self.q2, &obs, &actions)?;
        let (next_actions, next_log_pi) = policy_sample(&self.policy, &next_obs, &matrix(&noise.next_obs)?)?;
        let target_q = q_value(&self.q1_target, &next_obs, &next_actions)?.minimum(&q_value(&self.q2_target, &next_obs, &next_actions)?)?;
        let target_q = (target_q - (next_log_pi * alpha)?)?;
        let not_done = terminals.affine(-1.0, 1.0)?;
        let q_target = ((rewards * reward_scale)? + ((not_done * discount)? * target_q)?)?.detach();
        let q1_loss = (q1_pred - &q_target)?.sqr()?.mean_all()?;
        let q2_loss = (q2_pred - &q_target)?.sqr()?.mean_all()?;

        // Each optimiser sees only its own net's gradient of its own loss.
        let g_policy = policy_loss.backward()?;
        let g_q1 = q1_loss.backward()?;
        let g_q2 = q2_loss.backward()?;
        self.t += 1;
        for (net, grads) in [(&self.policy, &g_policy), (&self.q1, &g_q1), (&self.q2, &g_q2)] {
            let lr = f64::from(if net.prefix == "policy" { p.policy_lr } else { p.q_lr });
            for (name, var) in net.params() {
                let g = values(grads.get(var.as_tensor()).expect("every parameter has a gradient"))?;
                let limit = f64::from(p.grad_clamp);
                let g: Vec<f64> = g.iter().map(|g| g.clamp(-limit, limit)).collect();
                adam_step(&mut self.adam, &name, var, &g, lr, self.t)?;
            }
        }
        // Soft target updates from the stepped critics.
        let tau = f64::from(p.tau);
        for (net, target) in [(&self.q1, &self.q1_target), (&self.q2, &self.q2_target)] {
            for ((_, v), (_, tv)) in net.params().into_iter().zip(target.params()) {
                tv.set(&((tv.as_tensor() * (1.0 - tau))? + (v.as_tensor() * tau)?)?)?;
            }
        }
        Ok([q1_loss.to_scalar()?, q2_loss.to_scalar()?, policy_loss.to_scalar()?])
    }

    /// Restarts from `sac`'s state (parameters, moments, step count), so that one update is
    /// compared from identical inputs: the policy gradient is ill-conditioned at rlkit's init,
    /// and the float32 rounding of the state would otherwise be amplified in later steps.
    fn sync_from(&mut self, sac: &Sac) -> Res<()> {
        let ours: BTreeMap<String, Vec<f64>> =
            sac.named_tensors().into_iter().map(|t| (t.name, t.data.iter().map(|&v| f64::from(v)).collect())).collect();
        for net in [&self.q1, &self.q2, &self.q1_target, &self.q2_target, &self.policy] {
            for (name, var) in net.params() {
                var.set(&Tensor::from_vec(ours[&name].clone(), var.as_tensor().shape(), &Device::Cpu)?)?;
            }
        }
        for (name, moments) in self.adam.iter_mut() {
            let (net, rest) = name.split_once('.').unwrap();
            moments.m.clone_from(&ours[&format!("adam.{net}.exp_avg.{rest}")]);
            moments.v.clone_from(&ours[&format!("adam.{net}.exp_avg_sq.{rest}")]);
        }
        self.t = i32::try_from(sac.updates()).unwrap();
        Ok(())
    }

    /// Every parameter and Adam moment, under the checkpoint keys of `Sac::named_tensors`.
    fn tensors(&self) -> Res<BTreeMap<String, Vec<f64>>> {
        let mut out = BTreeMap::new();
        for net in [&self.q1, &self.q2, &self.q1_target, &self.q2_target, &self.policy] {
            for (name, var) in net.params() {
                out.insert(name, values(var.as_tensor())?);
            }
        }
        for (name, moments) in &self.adam {
            let (net, rest) = name.split_once('.').unwrap();
            out.insert(format!("adam.{net}.exp_avg.{rest}"), moments.m.clone());
            out.insert(format!("adam.{net}.exp_avg_sq.{rest}"), moments.v.clone());
        }
        Ok(out)
    }
}

/// Adam as torch documents it: m ← β1 m + (1−β1) g, v ← β2 v + (1−β2) g²,
/// p ← p − lr · (m / (1−β1^t)) / (sqrt(v / (1−β2^t)) + ε).
fn adam_step(all: &mut BTreeMap<String, Moments>, name: &str, var: &Var, g: &[f64], lr: f64, t: i32) -> Res<()> {
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
    let s = all.entry(name.into()).or_insert_with(|| Moments { m: vec![0.0; g.len()], v: vec![0.0; g.len()] });
    let mut p = values(var.as_tensor())?;
    for i in 0..g.len() {
        s.m[i] = b1 * s.m[i] + (1.0 - b1) * g[i];
        s.v[i] = b2 * s.v[i] + (1.0 - b2) * g[i] * g[i];
        let (m_hat, v_hat) = (s.m[i] / (1.0 - b1.powi(t)), s.v[i] / (1.0 - b2.powi(t)));
        p[i] -= lr * m_hat / (v_hat.sqrt() + eps);
    }
    var.set(&Tensor::from_vec(p, var.as_tensor().shape(), &Device::Cpu)?)
}

/// A batch with every term of the loss active: rewards large enough that some gradients are
/// clamped, and a third of the transitions terminal.
fn random_batch(rng: &mut ChaCha8Rng) -> Batch {
    let mut normal = |rows: usize, cols: usize, scale: f32| {
        let data = (0..rows * cols).map(|_| scale * rng.sample::<f32, _>(StandardNormal)).collect();
        Matrix::from_vec(rows, cols, data)
    };
    let obs = normal(ROWS, OBS, 1.0);
    let next_obs = normal(ROWS, OBS, 1.0);
    let actions = normal(ROWS, ACT, 0.5);
    let rewards = normal(ROWS, 1, 3.0).data.iter().map(|r| r + 5.0).collect();
    let terminals = (0..ROWS).map(|i| f32::from(i % 3 == 0)).collect();
    Batch { obs, actions, rewards, next_obs, terminals }
}

/// rlkit's nets and init, with non-default α, reward scale and discount, so that each appears.
fn sac_under_test() -> Sac {
    let params = SacParams { alpha: 0.2, reward_scale: 1.5, discount: 0.95, ..SacParams::default() };
    Sac::new(&params.check().unwrap(), OBS, ACT, &mut ChaCha8Rng::seed_from_u64(11))
}

/// Largest |ours − theirs| over a tensor, relative to the tensor's largest |theirs|.
fn rel_err(ours: &[f32], theirs: &[f64]) -> f64 {
    assert_eq!(ours.len(), theirs.len());
    let scale = theirs.iter().fold(0f64, |m, v| m.max(v.abs())).max(1e-30);
    ours.iter().zip(theirs).map(|(&a, b)| (f64::from(a) - b).abs()).fold(0f64, f64::max) / scale
}

/// Every parameter of `sac` within 1e-5 of the oracle's; with `moments`, every Adam moment too.
fn compare_state(sac: &Sac, oracle: &Oracle, step: usize, moments: bool) -> Res<()> {
    let theirs = oracle.tensors()?;
    let ours: BTreeMap<String, Vec<f32>> =
        sac.named_tensors().into_iter().filter(|t| !t.name.ends_with(".step")).map(|t| (t.name, t.data.to_vec())).collect();
    assert_eq!(ours.keys().collect::<Vec<_>>(), theirs.keys().collect::<Vec<_>>(), "same tensors, same names");
    for (name, theirs) in &theirs {
        let ours = &ours[name];
        let (err, tol) = if !name.starts_with("adam.") {
            (ours.iter().zip(theirs).map(|(&a, b)| (f64::from(a) - b).abs()).fold(0f64, f64::max), 1e-5)
        } else if !moments {
            continue;
        } else if name.contains(".exp_avg_sq.") {
            // coadapt-nn's Adam takes 1 − β2 from β2 as f32 (0.999f32): 1.29e-5 below torch's
            // 1 − 0.999 (nn keeps Adam's betas in f32; see the issue-3 closing note).
            (rel_err(ours, theirs), 3e-5)
        } else {
            // exp_avg holds the (clamped) gradients: relative to the tensor's scale.
            (rel_err(ours, theirs), 1e-5)
        };
        assert!(err < tol, "after update {step}: {name} differs by {err:e}");
    }
    Ok(())
}

fn assert_losses(ours: &coadapt_sac::Losses, theirs: [f64; 3], step: usize) {
    for (what, a, b) in [("q1", ours.q1, theirs[0]), ("q2", ours.q2, theirs[1]), ("policy", ours.policy, theirs[2])] {
        assert!((f64::from(a) - b).abs() <= 1e-5 * b.abs().max(1.0), "update {step}: {what} loss {a} vs {b}");
    }
}

/// Three updates (Adam's bias corrections change with the step). `free` runs on its own: losses
/// and all weights must stay within 1e-5. `stepwise` restarts from our state before each update:
/// then the gradients (Adam's first moments) must agree to 1e-5 of their scale as well.
#[test]
fn three_updates_match_candle_autograd() -> Res<()> {
    let mut sac = sac_under_test();
    let mut free = Oracle::new(&sac)?;
    let mut stepwise = Oracle::new(&sac)?;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for step in 1..=3 {
        let batch = random_batch(&mut rng);
        let mut noise = Noise::default();
        noise.fill(ROWS, ACT, &mut rng);
        stepwise.sync_from(&sac)?;
        let ours = sac.update_with_noise(&batch, &noise);
        assert_losses(&ours, free.update(&batch, &noise)?, step);
        assert_losses(&ours, stepwise.update(&batch, &noise)?, step);
        compare_state(&sac, &free, step, false)?;
        compare_state(&sac, &stepwise, step, true)?;
        if step == 1 {
            // exp_avg after the first step is 0.1 · clamped gradient: the clamp must have acted.
            let t = stepwise.tensors()?;
            let clamped = t.iter().filter(|(k, _)| k.contains(".exp_avg.")).flat_map(|(_, v)| v).filter(|m| m.abs() > 0.1 - 1e-9);
            assert!(clamped.count() > 0, "the batch should push some gradients beyond the clamp");
        }
    }
    Ok(())
}

/// The policy's backward alone, with log-stds pushed beyond both clamp bounds (zero gradient
/// there; below −20 rlkit's (u − m)/s needs float64, which the oracle has): d/dθ of
/// Σ g_a · a + Σ g_l · log π for random g_a, g_l; and the actions and log-probs themselves.
#[test]
fn policy_sample_and_backward_match_candle() -> Res<()> {
    let mut sac = sac_under_test();
    let last = sac.policy.net.layers_mut().last_mut().unwrap();
    last.bias[ACT] = 2.5;
    last.bias[ACT + 1] = -20.5;
    let oracle = Oracle::new(&sac)?;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let batch = random_batch(&mut rng);
    let mut noise = Noise::default();
    noise.fill(ROWS, ACT, &mut rng);
    // Small noise on the clamped-high log-std (σ = e² ≈ 7.4), so that its tanh does not saturate:
    // 1 − tanh² of a saturated f32 tanh is rounding noise, in any float32 implementation.
    (0..ROWS).for_each(|i| noise.obs.row_mut(i)[0] *= 0.1);
    let grad_actions = random_batch(&mut rng).actions;
    let grad_log_prob = random_batch(&mut rng).rewards;

    let mut sample = PolicySample::default();
    sac.policy.sample(&batch.obs, &noise.obs, &mut sample);
    let mut grads = Grads::zeros_like(&sac.policy.net);
    sac.policy.backward(&mut sample, &grad_actions, &grad_log_prob, &mut grads);

    let (actions, log_prob) = policy_sample(&oracle.policy, &matrix(&batch.obs)?, &matrix(&noise.obs)?)?;
    assert!(rel_err(&sample.actions.data, &values(&actions)?) < 1e-6, "actions");
    assert!(rel_err(&sample.log_prob, &values(&log_prob)?) < 1e-6, "log-probs");
    let objective = ((actions * matrix(&grad_actions)?)?.sum_all()? + (log_prob * column(&grad_log_prob)?)?.sum_all()?)?;
    let g = objective.backward()?;
    let ours = grads.layers.iter().flat_map(|l| [&l.weight.data, &l.bias]);
    for ((name, var), ours) in oracle.policy.params().into_iter().zip(ours) {
        let err = rel_err(ours, &values(g.get(var.as_tensor()).unwrap())?);
        assert!(err < 1e-5, "{name}: gradient differs by {err:e}");
    }
    let log_std_bias = &grads.layers.last().unwrap().bias[ACT..ACT + 2];
    assert_eq!(log_std_bias, [0.0, 0.0], "no gradient through a clamped log-std");
    Ok(())
}
