//! A bf16 run on a CPU without a bf16 kernel warns once at its start and records fp32 as what
//! ran (issue 29). `COADAPT_NN_BF16_KERNEL=none` makes any CPU one without a kernel.

use std::path::Path;
use std::process::Command;

#[test]
fn a_bf16_run_without_a_kernel_warns_and_records_fp32() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("arithmetic-none");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let config = root.join("bf16.toml");
    std::fs::write(&config, "base = \"smoke\"\n[sac]\nprecision = \"bf16\"\n").unwrap();
    let run = root.join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_coadapt"))
        .args(["run", "--config", config.to_str().unwrap(), "--no-report", "--out", run.to_str().unwrap()])
        .env("COADAPT_NN_BF16_KERNEL", "none")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let warnings: Vec<&str> = stderr.lines().filter(|l| l.contains("sac.precision = \"bf16\", but its products run in fp32")).collect();
    assert_eq!(warnings.len(), 1, "one warning at the start: {stderr}");
    assert!(warnings[0].contains("COADAPT_NN_BF16_KERNEL=none"), "{stderr}");
    let record: serde_json::Value =
        serde_json::from_str(std::fs::read_to_string(run.join("arithmetic.jsonl")).unwrap().lines().next().unwrap()).unwrap();
    assert_eq!(record["requested"], "bf16");
    assert_eq!(record["products"], "fp32");
    assert_eq!(record["fp32_because"], "COADAPT_NN_BF16_KERNEL=none");
    assert_eq!(record["bf16_offered"], serde_json::json!([]));
}
