//! Fuzzing the checkpoint readers (proptest): truncations, bit flips and random bytes in each
//! file of a real checkpoint, fed to the decoders (past the checksums) and to the whole
//! reader (through them). No input may panic; a damaged checkpoint must never load as if whole.

use super::tests::read_verified;
use super::*;
use crate::Config;
use proptest::prelude::*;
use std::sync::LazyLock;

/// A small run's config and the files of its newest checkpoint, made once: two designs (a
/// preset and a PSO choice) with a checkpoint after every episode, so the buffers, the
/// history and the Adam moments all hold data.
static CHECKPOINT: LazyLock<(ValidConfig, Vec<Vec<u8>>)> = LazyLock::new(|| {
    let mut cfg = Config::load("smoke").unwrap();
    cfg.designs.total = 2;
    cfg.designs.steps_per_episode = 20;
    cfg.checkpoint.every_episodes = 1;
    let cfg = cfg.check().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut dir = RunDir::create(tmp.path()).unwrap();
    crate::run(&cfg, &mut dir, RunState::new(&cfg), &mut ()).unwrap();
    let root = dir.path("checkpoints");
    let newest = checkpoint_names(&root).unwrap().pop().unwrap();
    let files = read_verified(&root.join(newest)).unwrap();
    (cfg, files)
});

/// One way to damage a file.
#[derive(Clone, Debug)]
enum Damage {
    /// Keep the first `at` (mod len + 1) bytes.
    Truncate(usize),
    /// Flip these bits (positions mod 8·len).
    FlipBits(Vec<usize>),
    /// Overwrite from `at` (mod len) with these bytes.
    Overwrite(usize, Vec<u8>),
    /// Replace the whole file.
    Replace(Vec<u8>),
}

impl Damage {
    fn apply(&self, bytes: &[u8]) -> Vec<u8> {
        let mut out = bytes.to_vec();
        match self {
            Self::Truncate(at) => out.truncate(at % (bytes.len() + 1)),
            Self::FlipBits(bits) if !out.is_empty() => {
                for bit in bits {
                    let bit = bit % (8 * out.len());
                    out[bit / 8] ^= 1 << (bit % 8);
                }
            }
            Self::FlipBits(_) => {}
            Self::Overwrite(at, with) => {
                let at = at % (out.len() + 1);
                let end = (at + with.len()).min(out.len());
                out[at..end].copy_from_slice(&with[..end - at]);
            }
            Self::Replace(with) => out = with.clone(),
        }
        out
    }
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        any::<usize>().prop_map(Damage::Truncate),
        prop::collection::vec(any::<usize>(), 1..16).prop_map(Damage::FlipBits),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..64)).prop_map(|(at, b)| Damage::Overwrite(at, b)),
        prop::collection::vec(any::<u8>(), 0..512).prop_map(Damage::Replace),
    ]
}

/// Writes `files` (in [`FILES`] order) and `manifest` into a fresh checkpoint folder.
fn write_folder(files: &[Vec<u8>], manifest: &[u8]) -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    for (name, bytes) in FILES.iter().zip(files) {
        fs::write(tmp.path().join(name), bytes).unwrap();
    }
    fs::write(tmp.path().join("manifest.json"), manifest).unwrap();
    tmp
}

fn manifest_of(files: &[Vec<u8>]) -> Vec<u8> {
    let manifest: Manifest = FILES.iter().zip(files).map(|(n, b)| (n.to_string(), (b.len() as u64, crc32c(b)))).collect();
    serde_json::to_vec_pretty(&manifest).unwrap()
}

/// A JSON value to put in place of a state.json leaf.
fn json_leaf() -> impl Strategy<Value = serde_json::Value> {
    use serde_json::{Value, json};
    prop_oneof![
        any::<i64>().prop_map(Value::from),
        any::<u64>().prop_map(Value::from),
        any::<f64>().prop_map(|v| json!(v)),
        Just(json!(usize::MAX)),
        Just(json!(0)),
        Just(Value::Null),
        ".{0,8}".prop_map(Value::from),
        prop::collection::vec(any::<f32>(), 0..8).prop_map(|v| json!(v)),
    ]
}

fn leaves(value: &serde_json::Value) -> usize {
    match value {
        serde_json::Value::Array(items) => items.iter().map(leaves).sum(),
        serde_json::Value::Object(map) => map.values().map(leaves).sum(),
        _ => 1,
    }
}

/// `value` with its `pick`-th leaf (mod the number of leaves, depth first) replaced.
fn replace_leaf(value: &mut serde_json::Value, pick: &mut usize, with: &serde_json::Value) -> bool {
    use serde_json::Value;
    let children: Vec<&mut Value> = match value {
        Value::Array(items) => items.iter_mut().collect(),
        Value::Object(map) => map.values_mut().collect(),
        leaf => {
            if *pick == 0 {
                *leaf = with.clone();
                return true;
            }
            *pick -= 1;
            return false;
        }
    };
    children.into_iter().any(|child| replace_leaf(child, pick, with))
}

#[test]
fn the_undamaged_checkpoint_decodes() {
    let (cfg, files) = &*CHECKPOINT;
    let (state, _) = decode(Path::new("ckpt"), files, cfg).unwrap();
    assert!(!state.buffers.population().is_empty() && state.history.len() == 2);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    /// A state.json that parses, with one value changed to anything: a clear error or a state,
    /// never a panic (the checks on design vectors and counters see these first).
    #[test]
    fn a_state_json_with_any_value_changed_never_panics(pick in any::<usize>(), with in json_leaf()) {
        let (cfg, files) = &*CHECKPOINT;
        let mut state: serde_json::Value = serde_json::from_slice(&files[0]).unwrap();
        let mut pick = pick % leaves(&state);
        replace_leaf(&mut state, &mut pick, &with);
        let mut files = files.clone();
        files[0] = serde_json::to_vec(&state).unwrap();
        let _ = decode(Path::new("ckpt"), &files, cfg);
    }

    /// Past the checksum (as if the damage had happened before it was computed): each decoder
    /// rejects or accepts the bytes, and never panics.
    #[test]
    fn decoding_damaged_files_never_panics(file in 0..FILES.len(), damage in damage()) {
        let (cfg, files) = &*CHECKPOINT;
        let mut files = files.clone();
        files[file] = damage.apply(&files[file]);
        let _ = decode(Path::new("ckpt"), &files, cfg);
    }

    /// Through the checksums: any damage to a file or to the manifest is caught, so a
    /// damaged checkpoint never loads, and a manifest that still parses never lets a file
    /// through that is not the one written.
    #[test]
    fn a_damaged_checkpoint_never_reads_as_whole(file in 0..=FILES.len(), damage in damage()) {
        let (_, files) = &*CHECKPOINT;
        let manifest = manifest_of(files);
        let mut damaged = files.clone();
        let mut damaged_manifest = manifest.clone();
        if file < FILES.len() {
            damaged[file] = damage.apply(&files[file]);
        } else {
            damaged_manifest = damage.apply(&manifest);
        }
        let folder = write_folder(&damaged, &damaged_manifest);
        match read_verified(folder.path()) {
            Ok(read) => prop_assert!(read == *files && damaged == *files, "a damaged file passed its checksum"),
            Err(e) => prop_assert!(matches!(e, RunError::Corrupt { .. } | RunError::Io { .. }), "{e}"),
        }
    }
}
