//! Real physics: limits, stability at the design bounds, determinism, reward and observation
//! checked against MuJoCo's own quantities, resting pose, falling walker.

use coadapt_env::{BodyEnv, Env, EnvKind, Transition, VecEnv, random_policy, rollout};
use mujoco_rs::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The cheetah (Luck et al.'s ranges) with design `xi`.
fn cheetah(xi: &[f32]) -> BodyEnv {
    BodyEnv::new(EnvKind::HalfCheetah.body(), xi).unwrap()
}

/// Every corner of a box of up to 6 dimensions, else 16 of them drawn from `rng`.
fn corners(space: &coadapt_env::DesignSpace, rng: &mut ChaCha8Rng) -> Vec<Vec<f32>> {
    let k = if space.dim() <= 6 { 64 } else { 16 };
    space.corner_sample(k, rng).into_iter().map(|(_, xi)| xi).collect()
}

/// Runs `steps` random-action steps (resetting after each episode), calling `check` after each.
fn run_random(env: &mut dyn Env, seed: u64, steps: usize, mut check: impl FnMut(&dyn Env, &[f32])) {
    let mut policy = random_policy(seed);
    let mut obs = env.reset(seed);
    let mut action = vec![0.0; env.action_dim()];
    for k in 0..steps {
        policy(&obs, &mut action);
        let t = env.step_into(&action, &mut obs).unwrap();
        check(env, &obs);
        if t.done() {
            obs = env.reset(seed + k as u64 + 1);
        }
    }
}

/// Torso (x-velocity, z-velocity, pitch, height) from MuJoCo's forward pass on a copy of the
/// env's state, independent of the env's own bookkeeping.
fn torso_state(env: &BodyEnv) -> (f64, f64, f64, f64) {
    let mut d = env.model().make_data();
    d.qpos_mut().copy_from_slice(env.data().qpos());
    d.qvel_mut().copy_from_slice(env.data().qvel());
    d.forward();
    let torso = env.model().name_to_id(MjtObjBase::mjOBJ_BODY, "torso").unwrap();
    let v = d.object_velocity(MjtObjBase::mjOBJ_XBODY, torso, false);
    let r = d.xmat()[torso];
    // Rotation about y: xmat = [[c, 0, s], [0, 1, 0], [-s, 0, c]].
    (v[3], v[5], r[2].atan2(r[0]), d.xpos()[torso][2])
}

#[test]
fn joint_limits_hold_under_random_torques() {
    for xi in [[0.8f32; 6], [1.0; 6], [2.0; 6]] {
        let mut env = cheetah(&xi);
        let ranges = env.joint_ranges().to_vec();
        let mut worst = 0.0f64;
        let mut policy = random_policy(3);
        env.reset(3);
        let mut action = [0.0; 6];
        for _ in 0..1000 {
            policy(&[], &mut action);
            env.step(&action).unwrap();
            for (j, [lo, hi]) in ranges.iter().enumerate() {
                let q = env.data().qpos()[3 + j];
                worst = worst.max(q - hi).max(lo - q);
            }
        }
        // MuJoCo's limits are soft (solreflimit 0.02 s): full torque can press a few
        // hundredths of a radian past them, never more.
        assert!(worst < 0.08, "ξ = {xi:?}: a joint went {worst:.3} rad past its limit");
    }
}

#[test]
fn random_torques_at_the_design_bounds_stay_finite() {
    for kind in EnvKind::SHIPPED {
        let space = kind.design_space();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut designs = corners(&space, &mut rng);
        designs.extend((0..4).map(|_| space.sample(&mut rng)));
        for (i, xi) in designs.iter().enumerate() {
            let mut env = kind.build_with(xi).unwrap();
            run_random(env.as_mut(), i as u64, 1000, |_, obs| {
                assert!(obs.iter().all(|x| x.is_finite()), "{kind} {xi:?}: {obs:?}");
            });
            assert_eq!(env.instabilities(), 0, "{kind} {xi:?} went unstable");
        }
    }
}

#[test]
fn same_seed_and_actions_give_the_same_trajectory() {
    for kind in EnvKind::SHIPPED {
        let trajectory = |seed: u64| {
            let mut env = kind.build_with(&kind.presets()[1]).unwrap();
            let mut obs = vec![env.reset(seed)];
            run_random(env.as_mut(), seed, 300, |_, o| obs.push(o.to_vec()));
            obs
        };
        assert_eq!(trajectory(5), trajectory(5), "{kind}");
        assert_ne!(trajectory(5)[0], trajectory(6)[0], "{kind}: the seed must change the start state");
    }
}

#[test]
fn reward_is_forward_velocity_over_ten() {
    let mut env = cheetah(&[1.3; 6]);
    env.reset(1);
    let mut policy = random_policy(1);
    let (mut forward, mut backward) = (0, 0);
    let mut action = [0.0; 6];
    for _ in 0..300 {
        policy(&[], &mut action);
        let step = env.step(&action).unwrap();
        let (vx, ..) = torso_state(&env);
        assert!((step.reward as f64 - (vx / 10.0).max(0.0)).abs() < 1e-6, "reward {} vs vx {vx}", step.reward);
        if vx > 0.0 { forward += 1 } else { backward += 1 }
    }
    assert!(forward > 10 && backward > 10, "both signs of vx must be exercised");
}

#[test]
fn observation_layout_is_as_specified() {
    let xi = [1.2, 0.9, 1.7, 1.1, 1.4, 0.8];
    let mut env = cheetah(&xi);
    assert_eq!((env.obs_dim(), env.action_dim()), (23, 6));
    let ranges = env.joint_ranges().to_vec();
    run_random(&mut env, 2, 1, |_, _| {});
    let obs = env.step(&[0.3, -0.2, 0.5, -0.7, 0.1, 0.9]).unwrap().obs;
    let (qpos, qvel) = (env.data().qpos(), env.data().qvel());
    for j in 0..6 {
        let [lo, hi] = ranges[j];
        let scaled = 2.0 * (qpos[3 + j] - lo) / (hi - lo) - 1.0;
        assert!((obs[j] as f64 - scaled).abs() < 1e-6, "joint angle {j}");
        assert!((obs[6 + j] as f64 - 0.1 * qvel[3 + j]).abs() < 1e-6, "joint speed {j}");
    }
    let (vx, vz, pitch, height) = torso_state(&env);
    let expected = [vx, qvel[2], vz, pitch, height];
    for (k, e) in expected.iter().enumerate() {
        assert!((obs[12 + k] as f64 - e).abs() < 1e-5, "obs[{}] = {} vs {e}", 12 + k, obs[12 + k]);
    }
    assert_eq!(&obs[17..], &xi);
    // Angles at the joint limits map to ±1.
    assert!(obs[..6].iter().all(|a| (-1.1..=1.1).contains(a)));
}

#[test]
fn reset_rests_the_cheetah_on_the_ground() {
    for (seed, xi) in [(0, [1.0f32; 6]), (1, [2.0; 6]), (2, [0.8; 6]), (3, [1.52, 1.07, 1.11, 1.97, 1.51, 0.99])] {
        let mut env = cheetah(&xi);
        let obs = env.reset(seed);
        assert!(obs[6..15].iter().all(|&v| v == 0.0), "velocities zero after reset");
        let frame = env.frame();
        let points: Vec<(f32, f32)> =
            frame.capsules.iter().flat_map(|c| [(c.a[0], c.a[1] - c.radius), (c.b[0], c.b[1] - c.radius)]).collect();
        let lowest = points.iter().map(|p| p.1).fold(f32::INFINITY, f32::min);
        assert!(lowest.abs() < 1e-5, "lowest point {lowest} m must touch the ground");
        // At rest, the centre of mass lies over the span of the points touching the ground.
        let contacts: Vec<f32> = points.iter().filter(|p| p.1 < 0.02).map(|p| p.0).collect();
        let (lo, hi) = contacts.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        let mut d = env.model().make_data();
        d.qpos_mut().copy_from_slice(env.data().qpos());
        d.forward();
        let com_x = d.subtree_com()[0][0] as f32;
        assert!(lo - 0.01 <= com_x && com_x <= hi + 0.01, "seed {seed}: CoM x {com_x} outside support [{lo}, {hi}]");
        // Joint angles are the sampled ones, in (−0.5, 0.5) and inside the limits.
        let angles = &env.data().qpos()[3..];
        assert!(angles.iter().all(|a| a.abs() <= 0.5));
        assert!(angles.iter().zip(env.joint_ranges()).all(|(a, &[lo, hi])| lo <= *a && *a <= hi));
    }
}

#[test]
fn walker_terminates_when_it_falls() {
    let default = BodyEnv::new(EnvKind::Walker2d.body(), &[1.0; 6]).unwrap();
    for kind in [EnvKind::Walker2d, EnvKind::Walker2dLuck] {
        for xi in [[1.0f32; 6], [0.5; 6], [1.5; 6]] {
            let mut env = BodyEnv::new(kind.body(), &xi).unwrap();
            env.reset(0);
            let [zlo, _] = env.healthy_z().unwrap();
            let mut steps = 0;
            let last = loop {
                // Torque the hips forward and the knees: the walker tips and falls.
                let step = env.step(&[0.5, 0.0, 0.0, 0.5, 0.0, 0.0]).unwrap();
                steps += 1;
                if step.terminated || step.truncated {
                    break step;
                }
            };
            assert!(last.terminated && !last.truncated, "{kind} {xi:?}: fell, so terminated, not truncated");
            assert!(steps < 300, "{kind} {xi:?}: took {steps} steps to fall");
            if kind == EnvKind::Walker2dLuck {
                assert_eq!(last.reward, 0.0, "Luck's reward: nothing once unhealthy");
            }
            let (z, pitch) = (last.obs[16] as f64, last.obs[15] as f64);
            assert!(z <= zlo || pitch.abs() >= 1.0, "{kind} {xi:?}: terminated at z {z}, pitch {pitch}");
            assert!(matches!(env.step(&[0.0; 6]), Err(coadapt_env::EnvError::NeedsReset)));
        }
    }
    // Gymnasium's walker stands at 1.25 m; the healthy range scales with the standing height.
    assert!((default.standing_height() - 1.25).abs() < 1e-12, "{}", default.standing_height());
    assert_eq!(default.healthy_z(), Some([0.8, 2.0]));
    let short = BodyEnv::new(EnvKind::Walker2d.body(), &[0.5; 6]).unwrap();
    assert!((short.standing_height() - (0.2 + 0.5 * (0.45 + 0.5) + 0.1)).abs() < 1e-12);
    assert!((short.healthy_z().unwrap()[0] - 0.8 * short.standing_height() / 1.25).abs() < 1e-12);
}

/// The walker's default reward is Gymnasium's Walker2d-v5: (x after − x before) / dt + 1 while
/// healthy − 1e-3·|a|², checked against MuJoCo's root position.
#[test]
fn walker_reward_is_gymnasiums() {
    let mut env = BodyEnv::new(EnvKind::Walker2d.body(), &[1.1, 0.9, 1.2, 1.0, 1.3, 0.8]).unwrap();
    env.reset(3);
    let mut policy = random_policy(3);
    let mut action = [0.0; 6];
    let dt = env.dt() as f64;
    for _ in 0..40 {
        policy(&[], &mut action);
        let x_before = env.data().qpos()[0];
        let step = env.step(&action).unwrap();
        let ctrl: f64 = action.iter().map(|a| (*a as f64).powi(2)).sum();
        let bonus = if step.terminated { 0.0 } else { 1.0 };
        let expected = (env.data().qpos()[0] - x_before) / dt + bonus - 1e-3 * ctrl;
        assert!((step.reward as f64 - expected).abs() < 1e-5, "reward {} vs {expected}", step.reward);
        if step.terminated {
            break;
        }
    }
}

#[test]
fn cheetah_episodes_last_exactly_1000_steps() {
    let mut env = cheetah(&[1.0; 6]);
    let mut run = rollout(&mut env, 4, 2000, random_policy(4)).unwrap();
    assert_eq!(run.steps(), 1000);
    assert!(run.truncated && !run.terminated);
    assert_eq!(run.frames.len(), 1001);
    let summed: f32 = run.rewards.iter().sum();
    assert!((summed - run.episode_return).abs() < 1e-4);
    run.frames.truncate(2);
    assert!(run.distance().is_finite());
}

#[test]
fn design_change_leaves_no_trace() {
    let (a, b) = ([1.0f32; 6], [2.0f32, 0.8, 1.5, 1.9, 0.9, 1.2]);
    let trajectory = |env: &mut BodyEnv| {
        let mut obs = vec![env.reset(9)];
        run_random(env, 9, 200, |_, o| obs.push(o.to_vec()));
        obs
    };
    let mut fresh = cheetah(&a);
    let expected = trajectory(&mut fresh);
    let mut env = cheetah(&a);
    trajectory(&mut env);
    env.set_design(&b).unwrap();
    assert_eq!(env.design(), &b);
    assert!(matches!(env.step(&[0.0; 6]), Err(coadapt_env::EnvError::NeedsReset)));
    trajectory(&mut env);
    env.set_design(&a).unwrap();
    assert_eq!(trajectory(&mut env), expected);
    assert_eq!(env.instabilities(), 0);
    // A rejected design changes nothing.
    assert!(env.set_design(&[3.0; 6]).is_err());
    assert_eq!(env.design(), &a);
    assert_eq!(trajectory(&mut env), expected);
}

#[test]
fn vec_env_equals_independent_envs() {
    for kind in EnvKind::SHIPPED {
        let designs = kind.presets();
        let seeds: Vec<u64> = (0..designs.len() as u64).collect();
        let mut vec_env = VecEnv::with_designs(&kind, &designs).unwrap();
        let mut singles: Vec<Box<dyn Env>> = designs.iter().map(|xi| kind.build_with(xi).unwrap()).collect();
        let (od, ad, n) = (vec_env.obs_dim(), vec_env.action_dim(), vec_env.len());
        let mut obs = vec![0.0; n * od];
        vec_env.reset(&seeds, &mut obs).unwrap();
        for (i, env) in singles.iter_mut().enumerate() {
            assert_eq!(env.reset(seeds[i]), obs[i * od..(i + 1) * od]);
        }
        let mut policy = random_policy(1);
        let mut actions = vec![0.0; n * ad];
        let mut alive = vec![true; n];
        for _ in 0..50 {
            policy(&[], &mut actions);
            // Finished envs get a neutral action; their transitions are not compared.
            let steps: Vec<_> = (0..n).map(|i| alive[i].then(|| singles[i].step(&actions[i * ad..(i + 1) * ad]).unwrap())).collect();
            if alive.iter().any(|a| !a) {
                for (i, env) in vec_env.envs_mut().iter_mut().enumerate() {
                    if !alive[i] {
                        env.reset(0);
                    }
                }
            }
            let transitions = vec_env.step(&actions, &mut obs).unwrap().to_vec();
            for i in 0..n {
                if let Some(step) = &steps[i] {
                    assert_eq!(step.obs, obs[i * od..(i + 1) * od], "{kind} env {i}");
                    assert_eq!(
                        (step.reward, step.terminated, step.truncated),
                        (transitions[i].reward, transitions[i].terminated, transitions[i].truncated)
                    );
                    if step.terminated || step.truncated {
                        alive[i] = false;
                    }
                }
            }
        }
    }
}

/// A vector split between threads (and its threads' shares into parts) steps, resets and
/// autoresets each env exactly as that env alone, bit for bit: the split must not mix up
/// rows. The walker falls under random actions, so episodes end and
/// are autoreset at different steps.
#[test]
fn a_split_vec_env_with_autoreset_equals_independent_envs() {
    let kind = EnvKind::Walker2d;
    let n = 35;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let designs: Vec<Vec<f32>> = (0..n).map(|_| kind.design_space().sample(&mut rng)).collect();
    let mut vec_env = VecEnv::with_designs(&kind, &designs).unwrap();
    let mut singles: Vec<Box<dyn Env>> = designs.iter().map(|xi| kind.build_with(xi).unwrap()).collect();
    let (od, ad) = (vec_env.obs_dim(), vec_env.action_dim());
    let mut obs = vec![0.0; n * od];
    let seeds: Vec<u64> = (0..n as u64).map(|i| 100 + i).collect();
    vec_env.reset(&seeds, &mut obs).unwrap();
    let mut expected: Vec<Vec<f32>> = singles.iter_mut().zip(&seeds).map(|(env, &s)| env.reset(s)).collect();
    let mut ended = vec![false; n];
    let (mut policy, mut resets) = (random_policy(3), 0);
    let mut actions = vec![0.0; n * ad];
    for step in 0..300u64 {
        policy(&[], &mut actions);
        let seeds: Vec<u64> = (0..n as u64).map(|i| step * 1000 + i).collect();
        let transitions = vec_env.step_autoreset(&actions, &seeds, &mut obs).unwrap().to_vec();
        for (i, env) in singles.iter_mut().enumerate() {
            let t = if ended[i] {
                resets += 1;
                expected[i] = env.reset(seeds[i]);
                Transition::IDLE
            } else {
                env.step_into(&actions[i * ad..(i + 1) * ad], &mut expected[i]).unwrap()
            };
            ended[i] = t.done();
            assert_eq!(transitions[i], t, "env {i} at step {step}");
            assert_eq!(obs[i * od..(i + 1) * od], expected[i], "env {i} at step {step}");
        }
    }
    assert!(resets > n, "episodes ended and were autoreset ({resets} resets)");
}
