//! coadapt-env: design-parametrised MuJoCo bodies for co-adaptation.
//!
//! A body is data ([`spec`]): a TOML spec beside an MJCF model at the default design, naming
//! the design values ξ, their bounds and the attributes each scales, the start pose, the reward
//! and the termination. The shipped bodies (`bodies/*.toml`, compiled in) and a user's own
//! spec files are both an [`EnvKind`].
//!
//! - [`DesignSpace`]: names and bounds of the limb scale factors ξ.
//! - [`Env`]: Gymnasium-style `reset`/`step`/`set_design`, observations ending with ξ.
//! - [`BodyEnv`]: any validated [`Body`], its MuJoCo model rebuilt from the template per design
//!   (well under a millisecond; a design change requires a reset).
//! - [`VecEnv`]: N envs stepped together, in parallel.
//! - [`rollout`]: run a policy closure and keep frames and returns; [`render`] draws them as
//!   SVG, animated SVG, GIF or PNG without OpenGL.
//!
//! Observation: the hinge angles scaled to [−1, 1] between their limits, the hinge speeds
//! × 0.1, the root (planar: x-velocity, pitch rate, z-velocity, pitch, height; free: linear and
//! angular velocity, orientation, height), then ξ. Resets are seeded and deterministic.
#![warn(missing_docs)]

mod body_env;
pub mod check;
mod design;
mod env;
mod error;
mod kind;
mod pose;
pub mod render;
mod rollout;
pub mod spec;
mod spec_check;
mod team;
mod template;
mod vec_env;

pub use body_env::BodyEnv;
pub use design::DesignSpace;
pub use env::{Capsule, Env, Frame, Step, Transition};
pub use error::EnvError;
pub use kind::{EnvKind, SpecFile};
pub use rollout::{Rollout, random_policy, rollout};
pub use spec::{Body, BodySpec};
pub use vec_env::VecEnv;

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
