//! Body specs: a user's spec loads, inherits from a base and rewrites exactly the attributes it
//! scales; every file of the malformed corpus (`tests/malformed/`) is rejected with one line
//! naming its field.

use coadapt_env::{Env, EnvKind};
use mujoco_rs::prelude::*;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn here(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Every malformed spec, sorted.
fn corpus() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(here("tests/malformed"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

/// The `# expect: …` first line of a corpus file.
fn expectation(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .next()
        .and_then(|l| l.strip_prefix("# expect: "))
        .unwrap_or_else(|| panic!("{}: no `# expect:` line", path.display()))
        .to_string()
}

#[test]
fn every_malformed_spec_is_rejected_naming_its_field() {
    let files = corpus();
    assert!(files.len() >= 30, "the corpus has {} files", files.len());
    let mut failures = Vec::new();
    for path in &files {
        let expected = expectation(path);
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        match catch_unwind(AssertUnwindSafe(|| EnvKind::from_spec(path).map(|_| ()))) {
            Err(_) => failures.push(format!("{name}: PANICKED")),
            Ok(Ok(())) => failures.push(format!("{name}: accepted (expected `{expected}`)")),
            Ok(Err(e)) => {
                let message = e.to_string();
                if !message.contains(&expected) || message.contains('\n') || !message.contains(&name) {
                    failures.push(format!("{name}: `{message}` (expected one line with the file and `{expected}`)"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} of {} files:\n{}", failures.len(), files.len(), failures.join("\n"));
}

/// A spec in a user's folder: `base` on a shipped file by path, `model.set`, its own bounds.
#[test]
fn a_user_spec_inherits_its_base_and_sets_model_attributes() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("user-spec");
    std::fs::create_dir_all(&dir).unwrap();
    let spec = dir.join("stiff-hopper.toml");
    let base = here("../../bodies/hopper.toml");
    std::fs::write(
        &spec,
        format!(
            "base = {:?}\nname = \"stiff-hopper\"\n\n[model]\nfile = {:?}\nset = [{{ joint = \"leg_joint\", attr = \"range\", value = \"-100 0\" }}]\n\n[terminate]\nz = [0.6, inf]\n",
            base.display().to_string(),
            here("../../bodies/hopper.xml").display().to_string()
        ),
    )
    .unwrap();
    let kind = EnvKind::from_spec(&spec).unwrap();
    assert_eq!(kind.name(), "stiff-hopper");
    assert_eq!(kind.source(), std::path::absolute(&spec).unwrap().display().to_string());
    assert_eq!(kind.design_space(), EnvKind::Hopper.design_space(), "the design comes from the base");
    let body = kind.body();
    assert_eq!(body.spec.terminate.z, Some([0.6, f64::INFINITY]), "tables merge key by key");
    assert_eq!(body.spec.terminate.pitch, Some([-0.2, 0.2]), "the base's other keys stay");
    let env = coadapt_env::BodyEnv::new(body, &[1.0; 4]).unwrap();
    let leg = env.model().name_to_id(MjtObjBase::mjOBJ_JOINT, "leg_joint").unwrap();
    assert!((env.model().jnt_range()[leg][0] - (-100f64).to_radians()).abs() < 1e-12);
    // As a config or CLI value it round-trips through its path.
    assert_eq!(kind.source().parse::<EnvKind>().unwrap(), kind);
    let json = serde_json::to_string(&kind).unwrap();
    assert_eq!(serde_json::from_str::<EnvKind>(&json).unwrap(), kind);
}

/// The exported MJCF of a design compiles to the env's own model, and a design rewrites only
/// the numbers it scales: the rest of the file is the template's text.
#[test]
fn exported_mjcf_is_the_env_model_and_only_scaled_numbers_change() {
    for kind in EnvKind::SHIPPED {
        let space = kind.design_space();
        let xi = space.upper().to_vec();
        let text = kind.mjcf(&xi).unwrap();
        let exported = MjModel::from_xml_string(&text).unwrap();
        let env = coadapt_env::BodyEnv::new(kind.body(), &xi).unwrap();
        let model = env.model();
        assert_eq!(exported.geom_size(), model.geom_size(), "{kind}");
        assert_eq!(exported.geom_pos(), model.geom_pos(), "{kind}");
        assert_eq!(exported.body_pos(), model.body_pos(), "{kind}");
        assert_eq!(exported.body_mass(), model.body_mass(), "{kind}");
        let default = kind.mjcf(space.default_design()).unwrap();
        assert_eq!(text.lines().count(), default.lines().count(), "{kind}: same lines");
        let changed = text.lines().zip(default.lines()).filter(|(a, b)| a != b).count();
        assert!(changed >= space.dim(), "{kind}: every design value changes a line");
        assert!(kind.mjcf(&vec![9.0; space.dim()]).is_err(), "{kind}: out-of-bounds export is an error");
    }
}

/// `env check` tries the default, the centre and every corner, and the shipped bodies pass.
#[test]
fn env_check_covers_the_box_and_the_shipped_bodies_pass() {
    for kind in [EnvKind::HalfCheetah, EnvKind::Hopper] {
        let results = coadapt_env::check::check(&kind, 0).unwrap();
        assert_eq!(results.len(), 2 + (1 << kind.design_space().dim()), "{kind}");
        assert_eq!(results[0].label, "default");
        assert!(results.iter().all(|r| r.instabilities == 0 && r.total_reward.is_finite()), "{kind}: {results:?}");
    }
    let ant = coadapt_env::check::designs(&EnvKind::Ant);
    assert_eq!(ant.len(), 2 + 256);
}

/// The hopper and the ant start as Gymnasium's do: the hopper's torso at 1.25 m with its foot
/// 4 cm above the ground, the ant's at 0.75 m.
#[test]
fn hopper_and_ant_start_where_gymnasium_starts_them() {
    let mut env = coadapt_env::BodyEnv::new(EnvKind::Hopper.body(), &[1.0; 4]).unwrap();
    assert!((env.standing_height() - 1.25).abs() < 1e-9, "hopper {}", env.standing_height());
    let obs = env.reset(0);
    assert!((obs[10] as f64 - 1.25).abs() < 0.01, "hopper height in the observation: {}", obs[10]);
    let ant = coadapt_env::BodyEnv::new(EnvKind::Ant.body(), &[1.0; 8]).unwrap();
    assert!((ant.standing_height() - 0.75).abs() < 1e-3, "ant {}", ant.standing_height());
}
