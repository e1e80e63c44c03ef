//! What arithmetic a run's networks multiply with on this machine, recorded at every start and
//! resume: one config gives AMX, AVX512-BF16 or fp32 products depending on the CPU, and fp32
//! itself runs the `gemm` crate's AVX-512F or FMA kernel, whose sums differ in their last bits.
//! Results are bit-exact only between runs on the same kernels, so a run says which ran.
//!
//! Each start or resume appends one JSON line to `arithmetic.jsonl` in the run directory and
//! logs `arithmetic/*` codes to `metrics.jsonl` at the episode it starts from:
//! `arithmetic/bf16` 1 where bf16 products run, else 0; `arithmetic/bf16_kernel` 0 none,
//! 1 AVX512-BF16, 2 AMX; `arithmetic/fp32_kernel` 0 scalar, 1 FMA, 2 AVX-512F.

use crate::RunError;
use crate::config::ValidConfig;
use crate::fsio::write_atomic;
use crate::rundir::RunDir;
use coadapt_nn::{BF16_KERNEL_ENV, Bf16Kernel, Precision, bf16_choice, fp32_kernel};
use serde::{Deserialize, Serialize};

/// The file of the records, one JSON line per start or resume.
pub const FILE: &str = "arithmetic.jsonl";

/// What ran from one start or resume on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Arithmetic {
    /// The run's training episodes before this start (0 at the first).
    pub global_episode: u64,
    /// `sac.precision` as the config asks.
    pub requested: Precision,
    /// What the networks' wide products ran on: `bf16 (AMX)`, `bf16 (AVX512-BF16)` or `fp32`
    /// (products narrower than 16 are fp32 at every precision).
    pub products: String,
    /// Why a run that asked for bf16 (or `auto`) runs fp32; `None` where it asked for fp32 or
    /// got bf16.
    pub fp32_because: Option<String>,
    /// The fp32 kernel: `avx512f`, `fma` or `scalar`.
    pub fp32_kernel: String,
    /// The bf16 kernels this CPU offered, fastest first.
    pub bf16_offered: Vec<String>,
    /// Those that failed their check on first use, each with its first mismatch.
    pub bf16_rejected: Vec<String>,
}

impl Arithmetic {
    /// What `requested` runs on in this process.
    pub fn of(requested: Precision, global_episode: u64) -> Self {
        let choice = bf16_choice();
        let bf16 = match requested.resolve() {
            Precision::Bf16 => choice.chosen,
            _ => None,
        };
        let fp32_because = match (requested, bf16) {
            (Precision::F32, _) | (_, Some(_)) => None,
            (Precision::Auto, None) if choice.chosen.is_some() => Some("precision = \"auto\" runs bf16 on AMX only".into()),
            (_, None) if !choice.rejected.is_empty() => Some("every bf16 kernel this CPU offered failed its check on first use".into()),
            (_, None) if std::env::var(BF16_KERNEL_ENV).as_deref() == Ok("none") => Some(format!("{BF16_KERNEL_ENV}=none")),
            (_, None) => Some("this CPU has no bf16 kernel (AMX or AVX512-BF16), or this build has none".into()),
        };
        Self {
            global_episode,
            requested,
            products: bf16.map_or("fp32".into(), |k| format!("bf16 ({})", k.name())),
            fp32_because,
            fp32_kernel: fp32_kernel().into(),
            bf16_offered: choice.offered.iter().map(|k| k.name().to_string()).collect(),
            bf16_rejected: choice.rejected.iter().map(|(k, why)| format!("{}: {why}", k.name())).collect(),
        }
    }

    /// The `arithmetic/*` codes of `metrics.jsonl`.
    pub fn metrics(&self) -> [(&'static str, f32); 3] {
        let bf16_kernel = match self.products.as_str() {
            p if p.contains(Bf16Kernel::Amx.name()) => 2.0,
            p if p.contains(Bf16Kernel::Avx512.name()) => 1.0,
            _ => 0.0,
        };
        let fp32_kernel = match self.fp32_kernel.as_str() {
            "avx512f" => 2.0,
            "fma" => 1.0,
            _ => 0.0,
        };
        [
            ("arithmetic/bf16", f32::from(u8::from(bf16_kernel > 0.0))),
            ("arithmetic/bf16_kernel", bf16_kernel),
            ("arithmetic/fp32_kernel", fp32_kernel),
        ]
    }
}

/// Records what this start (or resume) of the run runs on, and warns once where the config
/// asked for bf16 and gets fp32.
pub(crate) fn record(dir: &mut RunDir, cfg: &ValidConfig, global_episode: u64) -> Result<(), RunError> {
    let arithmetic = Arithmetic::of(cfg.sac().precision, global_episode);
    if let (Precision::Bf16, Some(why)) = (arithmetic.requested, &arithmetic.fp32_because) {
        log::warn!("sac.precision = \"bf16\", but its products run in fp32 here: {why}");
    }
    let path = dir.path(FILE);
    let mut text = existing_text(&path)?;
    text.push_str(&serde_json::to_string(&arithmetic).expect("a record serializes"));
    text.push('\n');
    write_atomic(&path, text.as_bytes()).map_err(|e| RunError::io(&path, e))?;
    dir.log_metrics(global_episode, &arithmetic.metrics())?;
    Ok(())
}

/// The records of the run in `run_dir`, oldest first (none for a run from before they existed).
pub fn read(run_dir: &std::path::Path) -> Result<Vec<Arithmetic>, RunError> {
    let path = run_dir.join(FILE);
    existing_text(&path)?
        .lines()
        .enumerate()
        .map(|(i, line)| serde_json::from_str(line).map_err(|e| RunError::corrupt(&path, format!("line {}: {e}", i + 1))))
        .collect()
}

/// The records file's text; empty where it does not exist yet (a new run, or one from before
/// the records).
fn existing_text(path: &std::path::Path) -> Result<String, RunError> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(String::new()),
        Err(e) => Err(RunError::io(path, e)),
    }
}
