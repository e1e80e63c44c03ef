"""Plain PyTorch SAC updates per second at coadapt's bench size, the reference for
`cargo bench -p coadapt-sac` (update-precision): batch 256, 3x200 ReLU nets, observation 23,
action 6, twin Q with Polyak targets, tanh-Gaussian policy, fixed alpha, Adam 3e-4,
elementwise gradient clamp 1 (as rlkit and coadapt). CPU, 2 threads.

    python3 scripts/torch_sac_bench.py [seconds]
"""
import sys
import time

import torch
from torch import nn

OBS, ACT, BATCH, HIDDEN = 23, 6, 256, 200


def mlp(inp, out):
    return nn.Sequential(
        nn.Linear(inp, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN), nn.ReLU(),
        nn.Linear(HIDDEN, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, out))


def main():
    torch.set_num_threads(2)
    torch.manual_seed(0)
    q1, q2, policy = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1), mlp(OBS, 2 * ACT)
    q1_t, q2_t = mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
    q1_t.load_state_dict(q1.state_dict())
    q2_t.load_state_dict(q2.state_dict())
    opt_q1 = torch.optim.Adam(q1.parameters(), 3e-4)
    opt_q2 = torch.optim.Adam(q2.parameters(), 3e-4)
    opt_pi = torch.optim.Adam(policy.parameters(), 3e-4)
    obs, next_obs = torch.rand(BATCH, OBS) * 2 - 1, torch.rand(BATCH, OBS) * 2 - 1
    act = torch.rand(BATCH, ACT) * 2 - 1
    rew, done = torch.full((BATCH, 1), 0.5), torch.zeros(BATCH, 1)
    alpha, gamma, tau = 0.01, 0.99, 0.005

    def sample(o):
        mean, log_std = policy(o).chunk(2, dim=-1)
        std = log_std.clamp(-20, 2).exp()
        pre = mean + std * torch.randn_like(mean)
        a = torch.tanh(pre)
        logp = (-0.5 * ((pre - mean) / std) ** 2 - std.log() - 0.9189385332).sum(-1, keepdim=True)
        return a, logp - torch.log(1 - a * a + 1e-6).sum(-1, keepdim=True)

    def step(opt, net, loss):
        opt.zero_grad()
        loss.backward()
        for p in net.parameters():
            p.grad.clamp_(-1, 1)
        opt.step()

    def update():
        new_a, logp = sample(obs)
        qn = torch.min(q1(torch.cat([obs, new_a], 1)), q2(torch.cat([obs, new_a], 1)))
        step(opt_pi, policy, (alpha * logp - qn).mean())
        with torch.no_grad():
            na, nlogp = sample(next_obs)
            x = torch.cat([next_obs, na], 1)
            target = rew + (1 - done) * gamma * (torch.min(q1_t(x), q2_t(x)) - alpha * nlogp)
        x = torch.cat([obs, act], 1)
        step(opt_q1, q1, ((q1(x) - target) ** 2).mean())
        step(opt_q2, q2, ((q2(x) - target) ** 2).mean())
        with torch.no_grad():
            for t, s in ((q1_t, q1), (q2_t, q2)):
                for pt, ps in zip(t.parameters(), s.parameters()):
                    pt.mul_(1 - tau).add_(ps, alpha=tau)

    for _ in range(20):
        update()
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    rates = []
    for _ in range(5):
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds / 5:
            update()
            n += 1
        rates.append(n / (time.perf_counter() - start))
    rates.sort()
    print(f"torch {torch.__version__} SAC updates/s (2 threads): median {rates[2]:.1f}, "
          f"min {rates[0]:.1f}, max {rates[4]:.1f}")


if __name__ == "__main__":
    main()
