//! The one error type of the env crate.

use thiserror::Error;

/// Everything that can go wrong when building, configuring or stepping an env.
///
/// Every variant names what was wrong and what was allowed, so that a CLI or config loader can
/// show it to the user as is.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EnvError {
    /// A design vector of the wrong length.
    #[error("design has {got} values, expected {expected} ({names})")]
    DesignLength {
        /// Dimension of the design space.
        expected: usize,
        /// Length of the vector given.
        got: usize,
        /// Comma-separated limb names, in order.
        names: String,
    },
    /// A design value outside its bounds (or not finite).
    #[error("design value `{limb}` = {value} is outside its bounds [{lower}, {upper}]")]
    DesignOutOfBounds {
        /// Limb the value scales.
        limb: String,
        /// The offending value.
        value: f32,
        /// Lower bound of that limb.
        lower: f32,
        /// Upper bound of that limb.
        upper: f32,
    },
    /// A design string (e.g. from the command line) that does not parse as numbers.
    #[error("design value {index} (`{limb}`) is not a number: {text:?}")]
    DesignParse {
        /// 0-based position in the list.
        index: usize,
        /// Limb name at that position.
        limb: String,
        /// The text that failed to parse.
        text: String,
    },
    /// An invalid design space definition.
    #[error("invalid design space: {field}: {reason}")]
    InvalidSpace {
        /// Which part of the space is wrong.
        field: String,
        /// What is allowed.
        reason: String,
    },
    /// An action of the wrong length.
    #[error("action has {got} values, expected {expected}")]
    ActionLength {
        /// `action_dim()` of the env.
        expected: usize,
        /// Length of the action given.
        got: usize,
    },
    /// An action with a NaN or infinite entry.
    #[error("action value {index} is {value}; actions must be finite (values outside [-1, 1] are clipped)")]
    ActionNotFinite {
        /// Position of the bad value.
        index: usize,
        /// The bad value.
        value: f32,
    },
    /// An output buffer of the wrong length.
    #[error("observation buffer has {got} values, expected {expected}")]
    ObsLength {
        /// `obs_dim()` (times the number of envs for a `VecEnv`).
        expected: usize,
        /// Length of the buffer given.
        got: usize,
    },
    /// `step` before the first `reset`, after a design change, or after the episode ended.
    #[error("the episode has ended or the design changed: call reset() before step()")]
    NeedsReset,
    /// MuJoCo refused the generated model.
    #[error("MuJoCo could not compile the model: {0}")]
    Compile(String),
    /// A vector env over envs that do not share observation and action sizes.
    #[error("env {index} has obs/action dims {got:?}, the first env has {expected:?}")]
    VecEnvMismatch {
        /// Index of the mismatching env.
        index: usize,
        /// (obs_dim, action_dim) of env 0.
        expected: (usize, usize),
        /// (obs_dim, action_dim) of env `index`.
        got: (usize, usize),
    },
    /// A vector env call with the wrong number of seeds/designs, or an empty vector env.
    #[error("vector env has {envs} envs, got {got} {what}")]
    VecEnvCount {
        /// Number of envs.
        envs: usize,
        /// Number of items given.
        got: usize,
        /// What was given (seeds, designs, actions).
        what: &'static str,
    },
    /// An unknown env name.
    #[error(
        "unknown env {0:?}; expected a shipped body (half-cheetah, half-cheetah-gym, walker2d, walker2d-luck, hopper, ant) or a path to a body spec ending in .toml"
    )]
    UnknownEnv(String),
    /// A body spec file that cannot be read.
    #[error("cannot read body spec {file}: {reason}")]
    SpecRead {
        /// The spec file.
        file: String,
        /// Why (the operating system's error).
        reason: String,
    },
    /// A body spec with a bad field.
    #[error("body spec {file}: `{field}`: {reason}")]
    Spec {
        /// The spec file (or shipped body) it is about.
        file: String,
        /// The field, as a TOML path (`design[0].bounds`).
        field: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
}
