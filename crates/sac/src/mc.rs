//! The Monte-Carlo pass loops of a critic with dropout, shared by SAC's probabilistic critic and
//! Q′: the mean of T target passes, and the U passes of one critic loss. What differs between
//! the two is only where each pass gets its masks ([`LossMasks`], [`TargetMasks`]).

use coadapt_nn::{ConcreteDropout, DropoutMasks, DropoutRates, Grads, Matrix, Mlp, RelaxedMasks, Tape};
use rand::Rng;

use crate::loss::critic_loss;

/// Where each stochastic pass of a critic's loss gets its dropout.
pub(crate) trait LossMasks {
    /// The next pass's forward of `net` on `x`, recorded on `tape`.
    fn forward<'t>(&mut self, net: &Mlp, x: &Matrix, tape: &'t mut Tape) -> &'t Matrix;

    /// The parameter gradients of the pass just recorded on `tape`, added to `grads`.
    fn backward(&mut self, net: &Mlp, tape: &Tape, grad_out: &Matrix, grads: &mut Grads) {
        net.backward(tape, grad_out, grads, None);
    }
}

/// Where each stochastic pass of a target net gets its dropout.
pub(crate) trait TargetMasks {
    /// The next pass's prediction of `net` on `x` into `out` (no gradients).
    fn predict(&mut self, net: &Mlp, x: &Matrix, out: &mut Matrix, scratch: &mut Tape);
}

/// Masks drawn ahead (SAC's [`crate::Noise`]): pass `i` uses the `i`-th, and a pass past the
/// end none (a deterministic critic's single pass).
pub(crate) struct Drawn<'a> {
    masks: &'a [DropoutMasks],
    next: usize,
}

impl<'a> Drawn<'a> {
    pub(crate) fn new(masks: &'a [DropoutMasks]) -> Self {
        Self { masks, next: 0 }
    }

    fn take(&mut self) -> Option<&'a DropoutMasks> {
        self.next += 1;
        self.masks.get(self.next - 1)
    }
}

impl LossMasks for Drawn<'_> {
    fn forward<'t>(&mut self, net: &Mlp, x: &Matrix, tape: &'t mut Tape) -> &'t Matrix {
        net.forward(x, self.take(), tape)
    }
}

impl TargetMasks for Drawn<'_> {
    fn predict(&mut self, net: &Mlp, x: &Matrix, out: &mut Matrix, scratch: &mut Tape) {
        net.predict(x, self.take(), out, scratch);
    }
}

/// Bernoulli masks at `rates`, redrawn from `rng` before every pass (Q′).
pub(crate) struct Redrawn<'a, R> {
    pub(crate) masks: &'a mut DropoutMasks,
    pub(crate) rates: &'a DropoutRates,
    pub(crate) rng: &'a mut R,
}

impl<R: Rng> Redrawn<'_, R> {
    fn draw(&mut self, net: &Mlp, rows: usize) -> &DropoutMasks {
        self.masks.resample_rates(self.rates, net, rows, self.rng);
        self.masks
    }
}

impl<R: Rng> LossMasks for Redrawn<'_, R> {
    fn forward<'t>(&mut self, net: &Mlp, x: &Matrix, tape: &'t mut Tape) -> &'t Matrix {
        let masks = self.draw(net, x.rows);
        net.forward(x, Some(masks), tape)
    }
}

impl<R: Rng> TargetMasks for Redrawn<'_, R> {
    fn predict(&mut self, net: &Mlp, x: &Matrix, out: &mut Matrix, scratch: &mut Tape) {
        let masks = self.draw(net, x.rows);
        net.predict(x, Some(masks), out, scratch);
    }
}

/// Concrete dropout's relaxed masks, redrawn from `rng` before every pass; the backward also
/// adds the gradients of the dropout logits to `grad_logits`.
pub(crate) struct Relaxed<'a, R> {
    pub(crate) dropout: &'a ConcreteDropout,
    pub(crate) masks: &'a mut RelaxedMasks,
    pub(crate) grad_logits: &'a mut [f32],
    pub(crate) rng: &'a mut R,
}

impl<R: Rng> LossMasks for Relaxed<'_, R> {
    fn forward<'t>(&mut self, net: &Mlp, x: &Matrix, tape: &'t mut Tape) -> &'t Matrix {
        self.dropout.sample(net, x.rows, self.rng, self.masks);
        self.dropout.forward(net, x, self.masks, tape)
    }

    fn backward(&mut self, net: &Mlp, tape: &Tape, grad_out: &Matrix, grads: &mut Grads) {
        self.dropout.backward(net, tape, self.masks, grad_out, grads, self.grad_logits);
    }
}

/// Scratch of [`mean_prediction`]: the output of each pass after the first.
pub(crate) type PassScratch = (Matrix, Tape);

/// V̄ = the mean of `count` passes of `net` on `x`, into `out` (the T target passes).
pub(crate) fn mean_prediction(
    net: &Mlp,
    x: &Matrix,
    count: usize,
    masks: &mut impl TargetMasks,
    out: &mut Matrix,
    (pass, scratch): &mut PassScratch,
) {
    masks.predict(net, x, out, scratch);
    for _ in 1..count {
        masks.predict(net, x, pass, scratch);
        add_into(out, pass);
    }
    scale(out, count);
}

/// Scratch of [`loss_passes`]: the tape of a pass and d loss / d Q.
#[derive(Clone, Debug, Default)]
pub(crate) struct LossScratch {
    pub(crate) tape: Tape,
    pub(crate) grad_q: Matrix,
}

/// `count` passes of `net`'s loss `mean((Q(x) − y)²)` against `targets` (the U passes): the
/// parameter gradients of their mean are added to `grads`. Returns the mean loss and the mean
/// Q(x) over the passes.
pub(crate) fn loss_passes(
    net: &Mlp,
    x: &Matrix,
    targets: &[f32],
    count: usize,
    masks: &mut impl LossMasks,
    s: &mut LossScratch,
    grads: &mut Grads,
) -> (f32, f32) {
    let (mut loss, mut q_mean) = (0.0, 0.0);
    for _ in 0..count {
        let q = masks.forward(net, x, &mut s.tape);
        q_mean += mean(&q.data);
        loss += critic_loss(s.tape.output(), targets, &mut s.grad_q);
        scale(&mut s.grad_q, count);
        masks.backward(net, &s.tape, &s.grad_q, grads);
    }
    let k = count as f32;
    (loss / k, q_mean / k)
}

/// `acc += x`, elementwise.
pub(crate) fn add_into(acc: &mut Matrix, x: &Matrix) {
    acc.data.iter_mut().zip(&x.data).for_each(|(a, b)| *a += b);
}

/// `m /= k` elementwise (nothing for k = 1).
pub(crate) fn scale(m: &mut Matrix, k: usize) {
    if k > 1 {
        let k = k as f32;
        m.data.iter_mut().for_each(|v| *v /= k);
    }
}

/// The mean of `v`.
pub(crate) fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}
