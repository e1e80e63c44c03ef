//! Parameter copies, soft updates and safetensors checkpoints of nets.

mod common;

use coadapt_nn::{Mlp, MlpSpec, NnError, from_safetensors_bytes, load_safetensors, save_safetensors, to_safetensors_bytes};
use common::*;

fn q_net(seed: u64) -> Mlp {
    Mlp::new(&MlpSpec::rlkit(29, vec![200; 3], 1), &mut rng(seed))
}

#[test]
fn copy_from_is_exact() {
    let src = q_net(1);
    let mut dst = q_net(2);
    assert_ne!(dst, src);
    dst.copy_from(&src);
    assert_eq!(dst, src);
}

#[test]
fn soft_update_follows_polyak_formula() {
    let src = q_net(1);
    let mut target = q_net(2);
    let before = target.clone();
    let tau = 0.005f32;
    target.soft_update_from(&src, tau);
    for ((t, b), s) in target.layers().iter().zip(before.layers()).zip(src.layers()) {
        let vals = |l: &coadapt_nn::Linear| l.weight.data.iter().chain(&l.bias).copied().collect::<Vec<f32>>();
        for ((t, b), s) in vals(t).into_iter().zip(vals(b)).zip(vals(s)) {
            let (from_src, kept) = (f64::from(tau) * f64::from(s), (1.0 - f64::from(tau)) * f64::from(b));
            // Three f32 roundings, relative to the terms (their sum may cancel).
            let tol = 2.0 * f64::from(f32::EPSILON) * (from_src.abs() + kept.abs());
            assert!((f64::from(t) - (from_src + kept)).abs() <= tol, "{t} vs {}", from_src + kept);
        }
    }
    // tau = 1 is a hard copy, tau = 0 changes nothing.
    let mut hard = before.clone();
    hard.soft_update_from(&src, 1.0);
    assert_eq!(hard, src);
    let mut none = before.clone();
    none.soft_update_from(&src, 0.0);
    assert_eq!(none, before);
}

#[test]
fn checkpoint_names_follow_rlkit() {
    let net = q_net(3);
    let names: Vec<String> = net.named_tensors("qf1").into_iter().map(|t| t.name).collect();
    let want = [
        "qf1.fc0.weight",
        "qf1.fc0.bias",
        "qf1.fc1.weight",
        "qf1.fc1.bias",
        "qf1.fc2.weight",
        "qf1.fc2.bias",
        "qf1.last_fc.weight",
        "qf1.last_fc.bias",
    ];
    assert_eq!(names, want);
    let shapes: Vec<Vec<usize>> = net.named_tensors("qf1").into_iter().map(|t| t.shape).collect();
    assert_eq!(shapes[0], vec![200, 29]);
    assert_eq!(shapes[7], vec![1]);
}

#[test]
fn safetensors_file_round_trip_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("policy.safetensors");
    let (q, pi) = (q_net(4), Mlp::new(&MlpSpec::rlkit(23, vec![200; 3], 12), &mut rng(5)));
    let mut tensors = q.named_tensors("qf1");
    tensors.extend(pi.named_tensors("policy"));
    save_safetensors(&path, &tensors).unwrap();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "the temporary file must be gone");
    let map = load_safetensors(&path).unwrap();
    let (mut q2, mut pi2) = (q_net(6), Mlp::new(&MlpSpec::rlkit(23, vec![200; 3], 12), &mut rng(7)));
    q2.load_named("qf1", &map).unwrap();
    pi2.load_named("policy", &map).unwrap();
    let bits = |n: &Mlp| n.layers().iter().flat_map(|l| l.weight.data.iter().chain(&l.bias).map(|v| v.to_bits())).collect::<Vec<u32>>();
    assert_eq!(bits(&q2), bits(&q));
    assert_eq!(bits(&pi2), bits(&pi));
}

#[test]
fn saving_over_an_existing_file_replaces_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("net.safetensors");
    save_safetensors(&path, &q_net(1).named_tensors("q")).unwrap();
    let net = q_net(2);
    save_safetensors(&path, &net.named_tensors("q")).unwrap();
    let mut loaded = q_net(3);
    loaded.load_named("q", &load_safetensors(&path).unwrap()).unwrap();
    assert_eq!(loaded, net);
}

#[test]
fn load_rejects_wrong_shapes_and_missing_tensors_and_leaves_the_net_unchanged() {
    let small = Mlp::new(&MlpSpec::rlkit(29, vec![64; 3], 1), &mut rng(1));
    let map = from_safetensors_bytes(&to_safetensors_bytes(&small.named_tensors("qf1")).unwrap()).unwrap();
    let mut net = q_net(2);
    let before = net.clone();
    match net.load_named("qf1", &map) {
        Err(NnError::Shape { name, expected, found }) => {
            assert_eq!(name, "qf1.fc0.weight");
            assert_eq!((expected, found), (vec![200, 29], vec![64, 29]));
        }
        other => panic!("expected a shape error, got {other:?}"),
    }
    assert!(matches!(net.load_named("qf2", &map), Err(NnError::Missing { name }) if name == "qf2.fc0.weight"));
    assert_eq!(net, before);
}

#[test]
fn truncated_or_garbage_bytes_are_errors_not_panics() {
    let net = Mlp::new(&MlpSpec::rlkit(3, vec![4], 2), &mut rng(1));
    let bytes = to_safetensors_bytes(&net.named_tensors("q")).unwrap();
    for len in 0..bytes.len() {
        assert!(from_safetensors_bytes(&bytes[..len]).is_err(), "prefix of {len} bytes accepted");
    }
    let mut garbage = bytes.clone();
    garbage[8] = b'#';
    assert!(matches!(from_safetensors_bytes(&garbage), Err(NnError::Format(_))));
    assert!(matches!(from_safetensors_bytes(&[0xff; 16]), Err(NnError::Format(_))));
}

#[test]
fn non_f32_tensors_duplicates_and_bad_shapes_are_rejected() {
    let data = [0u8; 16];
    let f64_tensor = safetensors::tensor::TensorView::new(safetensors::Dtype::F64, vec![2], &data).unwrap();
    let bytes = safetensors::serialize([("w", f64_tensor)], None).unwrap();
    assert!(matches!(from_safetensors_bytes(&bytes), Err(NnError::Dtype { name, .. }) if name == "w"));

    let net = Mlp::new(&MlpSpec::rlkit(3, vec![4], 2), &mut rng(1));
    let mut twice = net.named_tensors("q");
    twice.extend(net.named_tensors("q"));
    assert!(matches!(to_safetensors_bytes(&twice), Err(NnError::Duplicate { .. })));

    let mut wrong = net.named_tensors("q");
    wrong[0].shape = vec![5, 5];
    assert!(matches!(to_safetensors_bytes(&wrong), Err(NnError::Shape { .. })));
}

#[test]
fn missing_file_is_an_io_error_naming_the_path() {
    let err = load_safetensors(std::path::Path::new("/nonexistent/net.safetensors")).unwrap_err();
    assert!(matches!(&err, NnError::Io { op: "read", .. }));
    assert!(err.to_string().contains("/nonexistent/net.safetensors"));
}
