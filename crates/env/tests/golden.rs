//! The shipped body specs reproduce, bit for bit, the bodies that were written in Rust before
//! them (issue 30), over seeded rollouts with seeded random actions.
//!
//! `tests/data/golden-rollouts.json` was recorded from the Rust bodies at commit 75e1bd8 by this
//! file's `case`. Each case is a body, a design (its presets and its two extreme corners) and a
//! seed; it holds a 64-bit FNV-1a digest of every observation, reward and flag of 2000 steps
//! (episodes restarted with another seed when they end) and the number of terminations. The
//! walker is compared with `walker2d-luck`, the spec that keeps its old reward.

use coadapt_env::{Env, EnvKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::collections::BTreeMap;

const STEPS: usize = 2000;
const SEEDS: [u64; 2] = [0, 7];

/// One rollout's record.
#[derive(Debug, Deserialize, PartialEq)]
struct Case {
    design: Vec<f32>,
    seed: u64,
    /// FNV-1a over the bits of every observation, reward, terminated and truncated flag.
    digest: String,
    /// Episodes that ended in a terminal state.
    terminations: usize,
}

struct Fnv(u64);

impl Fnv {
    fn add(&mut self, bits: u32) {
        for byte in bits.to_le_bytes() {
            self.0 = (self.0 ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

fn case(env: &mut dyn Env, design: &[f32], seed: u64) -> Case {
    env.set_design(design).unwrap();
    let mut actions = ChaCha8Rng::seed_from_u64(1000 + seed);
    let mut hash = Fnv(0xcbf2_9ce4_8422_2325);
    let mut obs = env.reset(seed);
    let (mut terminations, mut episode_seed) = (0, seed);
    let mut action = vec![0.0; env.action_dim()];
    for _ in 0..STEPS {
        action.iter_mut().for_each(|a| *a = actions.random_range(-1.0..1.0));
        let t = env.step_into(&action, &mut obs).unwrap();
        obs.iter().for_each(|o| hash.add(o.to_bits()));
        hash.add(t.reward.to_bits());
        hash.add(t.terminated as u32 | (t.truncated as u32) << 1);
        terminations += t.terminated as usize;
        if t.done() {
            episode_seed += 100;
            obs = env.reset(episode_seed);
        }
    }
    Case { design: design.to_vec(), seed, digest: format!("{:016x}", hash.0), terminations }
}

/// The designs of a body's cases: its presets and its two extreme corners.
fn designs(kind: &EnvKind) -> Vec<Vec<f32>> {
    let space = kind.design_space();
    let mut designs = kind.presets();
    designs.push(space.lower().to_vec());
    designs.push(space.upper().to_vec());
    designs
}

/// The recorded Rust bodies' names and the shipped spec that replaces each.
const REPLACED_BY: [(&str, EnvKind); 3] =
    [("half-cheetah", EnvKind::HalfCheetah), ("half-cheetah-gym", EnvKind::HalfCheetahGym), ("walker2d", EnvKind::Walker2dLuck)];

#[test]
fn shipped_specs_reproduce_the_rust_bodies_bit_for_bit() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/golden-rollouts.json");
    let golden: BTreeMap<String, Vec<Case>> = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for (old, kind) in REPLACED_BY {
        let mut env = kind.build();
        let now: Vec<Case> = designs(&kind).iter().flat_map(|xi| SEEDS.map(|seed| case(env.as_mut(), xi, seed))).collect();
        assert_eq!(now, golden[old], "{kind} against the Rust {old}");
    }
}
