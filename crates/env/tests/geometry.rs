//! The compiled MuJoCo models have the geometry and mass the design asks for.

use coadapt_env::{BodyEnv, Env, EnvKind};
use mujoco_rs::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn env(kind: EnvKind, xi: &[f32]) -> BodyEnv {
    BodyEnv::new(kind.body(), xi).unwrap()
}

fn id(model: &MjModel, kind: MjtObjBase, name: &str) -> usize {
    model.name_to_id(kind, name).unwrap_or_else(|| panic!("{name} not in model"))
}

/// Corners of the box, plus random interior designs.
fn designs(lower: f32, upper: f32) -> Vec<Vec<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let space = coadapt_env::DesignSpace::uniform(&["a"; 6], lower, upper, lower).unwrap();
    let mut all: Vec<Vec<f32>> = space.corner_sample(64, &mut rng).into_iter().map(|(_, xi)| xi).collect();
    all.extend((0..20).map(|_| space.sample(&mut rng)));
    all
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

#[test]
fn cheetah_limbs_are_base_times_xi() {
    // Base geometry of MuJoCo's half_cheetah.xml, as listed in the issue.
    let half = [0.145, 0.15, 0.094, 0.133, 0.106, 0.07];
    let geom_pos = [[0.1, -0.13], [-0.14, -0.07], [0.03, -0.097], [-0.07, -0.12], [0.065, -0.09], [0.045, -0.07]];
    let children = [("bshin", 0, [0.16, -0.25]), ("bfoot", 1, [-0.28, -0.14]), ("fshin", 3, [-0.14, -0.24]), ("ffoot", 4, [0.13, -0.18])];
    for xi in designs(0.8, 2.0) {
        let e = env(EnvKind::HalfCheetah, &xi);
        let m = e.model();
        for (i, name) in ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"].iter().enumerate() {
            let g = id(m, MjtObjBase::mjOBJ_GEOM, name);
            let s = xi[i] as f64;
            assert!(close(m.geom_size()[g][1], half[i] * s), "{name} half-length at {xi:?}");
            assert!(close(m.geom_size()[g][0], 0.046), "{name} radius");
            assert!(close(m.geom_pos()[g][0], geom_pos[i][0] * s) && close(m.geom_pos()[g][2], geom_pos[i][1] * s), "{name} pos");
        }
        for (name, parent, pos) in children {
            let b = id(m, MjtObjBase::mjOBJ_BODY, name);
            let s = xi[parent] as f64;
            assert!(close(m.body_pos()[b][0], pos[0] * s) && close(m.body_pos()[b][2], pos[1] * s), "{name} body pos at {xi:?}");
        }
        // Torso and head stay fixed.
        let torso = id(m, MjtObjBase::mjOBJ_GEOM, "torso");
        let head = id(m, MjtObjBase::mjOBJ_GEOM, "head");
        assert!(close(m.geom_size()[torso][1], 0.5) && close(m.geom_size()[head][1], 0.15));
    }
}

#[test]
fn walker_limbs_are_base_times_xi() {
    let half = [0.225, 0.25, 0.1];
    for xi in designs(0.5, 1.5) {
        let e = env(EnvKind::Walker2d, &xi);
        let m = e.model();
        for (side, suffix) in ["", "_left"].iter().enumerate() {
            let s: [f64; 3] = std::array::from_fn(|k| xi[3 * side + k] as f64);
            for (k, limb) in ["thigh", "leg", "foot"].iter().enumerate() {
                let g = id(m, MjtObjBase::mjOBJ_GEOM, &format!("{limb}{suffix}_geom"));
                assert!(close(m.geom_size()[g][1], half[k] * s[k]), "{limb}{suffix} half-length at {xi:?}");
                // Thigh and leg hang straight down from their joint, the foot points forward.
                let along = if k == 2 { m.geom_pos()[g][0] } else { -m.geom_pos()[g][2] };
                assert!(close(along, half[k] * s[k]), "{limb}{suffix} geom pos");
            }
            let leg = id(m, MjtObjBase::mjOBJ_BODY, &format!("leg{suffix}"));
            let foot = id(m, MjtObjBase::mjOBJ_BODY, &format!("foot{suffix}"));
            assert!(close(m.body_pos()[leg][2], -0.45 * s[0]), "knee at {xi:?}");
            assert!(close(m.body_pos()[foot][2], -0.5 * s[1]), "ankle at {xi:?}");
        }
        let torso = id(m, MjtObjBase::mjOBJ_GEOM, "torso_geom");
        assert!(close(m.geom_size()[torso][1], 0.2));
    }
}

#[test]
fn cheetah_masses_match_the_reference() {
    // Reference totals: 21.2 kg at ξ = 1, 19.3 at 0.8, 30.5 at 2 (density 1000, capsule volumes).
    for (x, kg) in [(1.0, 21.2), (0.8, 19.3), (2.0, 30.5)] {
        let m = env(EnvKind::HalfCheetah, &[x; 6]).total_mass();
        assert!((m - kg).abs() < 0.05, "ξ = {x}: {m} kg, reference {kg}");
    }
}

#[test]
fn mass_grows_with_every_limb() {
    let check = |lower: f32, upper: f32, mass: &dyn Fn(&[f32]) -> f64| {
        let base = vec![lower; 6];
        for i in 0..6 {
            let mut bigger = base.clone();
            bigger[i] = upper;
            assert!(mass(&bigger) > mass(&base) + 0.1, "limb {i}");
        }
    };
    check(0.8, 2.0, &|xi| env(EnvKind::HalfCheetah, xi).total_mass());
    check(0.5, 1.5, &|xi| env(EnvKind::Walker2d, xi).total_mass());
}

#[test]
fn torques_and_joint_limits_are_the_specified_ones() {
    // Gymnasium's limits, now the `half-cheetah-gym` variant's (the seed's are checked below).
    let e = env(EnvKind::HalfCheetahGym, &[1.0; 6]);
    let gear: Vec<f64> = e.model().actuator_gear().iter().map(|g| g[0]).collect();
    assert_eq!(gear, [108.0, 81.0, 54.0, 81.0, 54.0, 27.0]);
    assert_eq!(e.joint_ranges(), [[-0.52, 1.05], [-0.785, 0.785], [-0.4, 0.785], [-1.0, 0.7], [-1.2, 0.87], [-0.5, 0.5]]);
    let walker = env(EnvKind::Walker2d, &[1.0; 6]);
    let gear: Vec<f64> = walker.model().actuator_gear().iter().map(|g| g[0]).collect();
    assert_eq!(gear, [90.0, 45.0, 18.0, 90.0, 45.0, 18.0]);
    assert!((walker.dt() - 0.0165).abs() < 1e-7 && (e.dt() - 0.0165).abs() < 1e-7);
}

/// Regression: `half-cheetah` had Gymnasium's joint ranges, not those of Luck et al.'s
/// `half_cheetah.xml` that the seed trains (its front thigh swung forward to 0.7 rad instead of
/// stopping at 0.007: another gait). The seed's ranges are now the default body's, and
/// Gymnasium's are the named variant `half-cheetah-gym`; both compile into the model as given.
#[test]
fn cheetah_joint_ranges_are_the_seeds_and_gymnasiums_in_the_variant() {
    let seed = [[-0.52, 1.05], [-0.87, 0.87], [-0.87, 0.87], [-1.0, 0.007], [-1.22, 0.87], [-0.488, 0.488]];
    let gym = [[-0.52, 1.05], [-0.785, 0.785], [-0.4, 0.785], [-1.0, 0.7], [-1.2, 0.87], [-0.5, 0.5]];
    for xi in designs(0.8, 2.0) {
        assert_eq!(env(EnvKind::HalfCheetah, &xi).joint_ranges(), seed, "half-cheetah at {xi:?}");
        assert_eq!(env(EnvKind::HalfCheetahGym, &xi).joint_ranges(), gym, "half-cheetah-gym at {xi:?}");
    }
    let kind: coadapt_env::EnvKind = "half-cheetah-gym".parse().unwrap();
    assert_eq!(kind, coadapt_env::EnvKind::HalfCheetahGym);
    assert_eq!(kind.presets(), coadapt_env::EnvKind::HalfCheetah.presets(), "one body, the same presets");
}
