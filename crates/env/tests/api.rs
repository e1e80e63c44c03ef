//! Clear errors for bad designs and actions, clipping, registry names and presets.

use coadapt_env::{BodyEnv, DesignSpace, Env, EnvError, EnvKind, VecEnv};
use rand::SeedableRng;

fn cheetah(xi: &[f32]) -> Result<BodyEnv, EnvError> {
    BodyEnv::new(EnvKind::HalfCheetah.body(), xi)
}

#[test]
fn bad_designs_name_the_limb_and_the_bound() {
    let mut env = cheetah(&[1.0; 6]).unwrap();
    let err = env.set_design(&[1.0, 1.0, 2.5, 1.0, 1.0, 1.0]).unwrap_err();
    assert_eq!(err, EnvError::DesignOutOfBounds { limb: "bfoot".into(), value: 2.5, lower: 0.8, upper: 2.0 });
    assert_eq!(err.to_string(), "design value `bfoot` = 2.5 is outside its bounds [0.8, 2]");
    let err = env.set_design(&[0.5, 1.0, 1.0, 1.0, 1.0, 1.0]).unwrap_err();
    assert!(err.to_string().contains("`bthigh` = 0.5") && err.to_string().contains("[0.8, 2]"));
    assert!(
        matches!(env.set_design(&[1.0, 1.0, 1.0, 1.0, 1.0, f32::NAN]), Err(EnvError::DesignOutOfBounds { limb, .. }) if limb == "ffoot")
    );
    let err = env.set_design(&[1.0; 5]).unwrap_err();
    assert_eq!(err.to_string(), "design has 5 values, expected 6 (bthigh,bshin,bfoot,fthigh,fshin,ffoot)");
    assert!(cheetah(&[2.1; 6]).is_err());
    let walker = EnvKind::Walker2d.design_space();
    assert!(walker.parse("1,1,1,1,1,1.6").unwrap_err().to_string().contains("`foot_left` = 1.6"));
    assert!(walker.parse("1,1,x,1,1,1").unwrap_err().to_string().contains("(`foot`) is not a number"));
    assert_eq!(walker.parse(" 1, 0.5,1.5,1,1,1").unwrap(), [1.0, 0.5, 1.5, 1.0, 1.0, 1.0]);
}

#[test]
fn design_space_checks_its_own_definition() {
    assert!(
        matches!(DesignSpace::new(&["a", "b"], &[0.0, 1.0], &[1.0, 1.0], &[0.5, 1.0]), Err(EnvError::InvalidSpace { field, .. }) if field.contains("`b`"))
    );
    assert!(matches!(DesignSpace::new(&["a"], &[0.0, 1.0], &[1.0], &[0.5]), Err(EnvError::InvalidSpace { field, .. }) if field == "lower"));
    assert!(DesignSpace::uniform(&["a"], 0.0, 1.0, 2.0).is_err());
    let space = DesignSpace::uniform(&["a", "b", "c"], 0.8, 2.0, 1.0).unwrap();
    let corners = space.corner_sample(8, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
    assert_eq!(corners.len(), 8);
    assert_eq!(corners[5], (Some(5), vec![2.0, 0.8, 2.0]), "mask 0b101: a and c at their upper bounds");
    // A body of 30 values has 2^30 corners, and one of 70 more than a mask holds: a sample of
    // them is drawn without enumerating them, each value at one of its bounds, all distinct.
    for dim in [30, 70] {
        let space = DesignSpace::uniform(&vec!["v"; dim], 0.5, 1.5, 1.0).unwrap();
        let sample = space.corner_sample(1024, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        assert_eq!(sample.len(), 1024);
        assert!(sample.iter().all(|(mask, xi)| mask.is_some() == (dim < 64) && xi.iter().all(|&v| v == 0.5 || v == 1.5)));
        let distinct: std::collections::BTreeSet<Vec<u32>> =
            sample.iter().map(|(_, xi)| xi.iter().map(|v| v.to_bits()).collect()).collect();
        assert_eq!(distinct.len(), 1024, "{dim} values");
    }
    let mut xi = vec![0.0, 1.0, 9.0];
    space.clip(&mut xi);
    assert_eq!(xi, [0.8, 1.0, 2.0]);
}

#[test]
fn bad_actions_are_errors_and_large_ones_are_clipped() {
    let mut env = cheetah(&[1.0; 6]).unwrap();
    assert_eq!(env.step(&[0.0; 6]).unwrap_err(), EnvError::NeedsReset);
    env.reset(0);
    assert_eq!(env.step(&[0.0; 5]).unwrap_err(), EnvError::ActionLength { expected: 6, got: 5 });
    let err = env.step(&[0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0]).unwrap_err();
    assert_eq!(err.to_string(), "action value 2 is NaN; actions must be finite (values outside [-1, 1] are clipped)");
    assert!(env.step(&[f32::INFINITY; 6]).is_err());
    let mut obs = vec![0.0; 22];
    assert_eq!(env.step_into(&[0.0; 6], &mut obs).unwrap_err(), EnvError::ObsLength { expected: 23, got: 22 });
    // Errors leave the episode untouched: compare a clipped run with an in-range one.
    let run = |action: [f32; 6]| {
        let mut env = cheetah(&[1.0; 6]).unwrap();
        env.reset(0);
        (0..20).map(|_| env.step(&action).unwrap().obs).collect::<Vec<_>>()
    };
    assert_eq!(run([5.0, -3.0, 1.0, -1.0, 100.0, -7.0]), run([1.0, -1.0, 1.0, -1.0, 1.0, -1.0]));
    assert_ne!(run([0.5; 6]), run([1.0; 6]));
}

#[test]
fn env_kinds_have_kebab_case_names_and_valid_presets() {
    assert_eq!(serde_json::to_string(&EnvKind::HalfCheetah).unwrap(), "\"half-cheetah\"");
    assert_eq!(serde_json::from_str::<EnvKind>("\"walker2d\"").unwrap(), EnvKind::Walker2d);
    assert_eq!("half-cheetah".parse::<EnvKind>().unwrap(), EnvKind::HalfCheetah);
    assert!(
        "hopper2"
            .parse::<EnvKind>()
            .unwrap_err()
            .to_string()
            .contains("half-cheetah, half-cheetah-gym, walker2d, walker2d-luck, hopper, ant")
    );
    for kind in EnvKind::SHIPPED {
        assert_eq!(kind.to_string().parse::<EnvKind>().unwrap(), kind);
        let presets = kind.presets();
        let dim = kind.design_space().dim();
        assert_eq!(presets.len(), 5);
        assert_eq!(presets[0], vec![1.0; dim]);
        let env = kind.build();
        assert_eq!(env.design(), kind.design_space().default_design());
        // Planar bodies: 2 values per hinge, 5 for the root; the ant: 2 per hinge, 11 for its free root.
        let (obs, actions) = match kind {
            EnvKind::Hopper => (11 + 4, 3),
            EnvKind::Ant => (27 + 8, 8),
            _ => (23, 6),
        };
        assert_eq!((env.obs_dim(), env.action_dim(), env.max_episode_steps()), (obs, actions, 1000));
        for xi in &presets {
            env.design_space().check(xi).unwrap();
        }
    }
    assert_eq!(EnvKind::HalfCheetah.design_space().lower(), [0.8; 6]);
    assert_eq!(EnvKind::Walker2d.design_space().upper(), [1.5; 6]);
}

#[test]
fn vec_env_rejects_mismatched_inputs() {
    let mut v = VecEnv::with_designs(&EnvKind::HalfCheetah, &[vec![1.0; 6], vec![2.0; 6]]).unwrap();
    let mut obs = vec![0.0; 46];
    assert!(matches!(v.reset(&[1], &mut obs), Err(EnvError::VecEnvCount { envs: 2, got: 1, .. })));
    v.reset(&[1, 2], &mut obs).unwrap();
    assert!(matches!(v.step(&[0.0; 6], &mut obs), Err(EnvError::ActionLength { expected: 12, got: 6 })));
    assert!(VecEnv::new(vec![]).is_err());
    assert!(VecEnv::with_designs(&EnvKind::Walker2d, &[vec![1.0; 6], vec![1.7; 6]]).is_err());
}
