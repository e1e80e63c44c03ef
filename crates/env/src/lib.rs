//! coadapt-env: design-parametrised MuJoCo bodies for co-adaptation.
//!
//! - [`DesignSpace`]: names and bounds of the limb scale factors ξ.
//! - [`Env`]: Gymnasium-style `reset`/`step`/`set_design`, observations ending with ξ.
//! - [`HalfCheetah`] (the seed's joint ranges), [`HalfCheetahGym`] (Gymnasium's), [`Walker2d`]: MuJoCo
//!   models rebuilt from a templated MJCF per design.
//! - [`VecEnv`]: N envs stepped together, in parallel.
//! - [`rollout`]: run a policy closure and keep frames and returns; [`render`] draws them as
//!   SVG, animated SVG, GIF or PNG without OpenGL.
//!
//! Timing (both bodies): one step = 4 MuJoCo substeps of 0.004125 s = 0.0165 s, episodes of
//! 1000 steps. Observation (17 + 6): 6 joint angles scaled to [-1, 1] between their limits,
//! 6 joint speeds × 0.1, torso x-velocity, pitch rate, torso z-velocity, pitch, torso height,
//! then ξ. Reward: max(torso x-velocity / 10, 0) (the walker: only while healthy).
//!
//! Reset (seeded, deterministic): the cheetah's joint angles are uniform in (−0.5, 0.5) rad and
//! the body is put at rest on the ground as a rigid whole (see [`HalfCheetah`]'s `init_state`);
//! the walker starts standing with Gymnasium's ±0.005 noise and terminates when its torso
//! height or pitch leave Gymnasium's healthy range, the height range scaled by the standing
//! height of the design ([`walker2d::healthy_z`]). A design change recompiles the model from
//! its MJCF template (well under a millisecond) and requires a reset.
#![warn(missing_docs)]

mod design;
mod env;
mod error;
pub mod half_cheetah;
mod kind;
pub mod planar;
pub mod render;
mod rollout;
mod team;
mod vec_env;
pub mod walker2d;

pub use design::DesignSpace;
pub use env::{Capsule, Env, Frame, Step, Transition};
pub use error::EnvError;
pub use half_cheetah::{HalfCheetah, HalfCheetahGym};
pub use kind::EnvKind;
pub use planar::PlanarEnv;
pub use rollout::{Rollout, random_policy, rollout};
pub use vec_env::VecEnv;
pub use walker2d::Walker2d;

/// Routes MuJoCo's own messages (such as "Nan, Inf or huge value in QACC") to the [`log`]
/// crate, instead of stdout and a `MUJOCO_LOG.TXT` in the working directory. Call it once at
/// the start of the program; later calls do nothing.
///
/// # Safety
/// No other thread may use MuJoCo while the first call runs (MuJoCo's handler is global).
pub unsafe fn route_mujoco_log_to_log_crate() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    // SAFETY: forwarded to the caller; `Once` keeps it to a single installation.
    ONCE.call_once(|| unsafe { mujoco_rs::logging::install_logging_hook() });
}
