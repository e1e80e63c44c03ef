//! Validation of a [`BodySpec`]: every field against its allowed range, then the model itself.

use crate::pose;
use crate::spec::{Body, BodySpec, Root, StartSpec};
use crate::template::{FieldError, Template};
use crate::{DesignSpace, EnvError};
use mujoco_rs::prelude::*;

/// Checks `spec` with its model's text; the error names `source`, the field and the rule.
pub(crate) fn check(spec: BodySpec, model: String, source: &str) -> Result<Body, EnvError> {
    let err = |(field, reason): FieldError| EnvError::Spec { file: source.into(), field, reason };
    check_fields(&spec).map_err(err)?;
    let template = Template::new(&model, &spec.model.set, &spec.design).map_err(err)?;
    let space = design_space(&spec).map_err(err)?;
    let presets = presets(&spec, &space).map_err(err)?;
    let default = space.default_design().to_vec();
    let compiled = MjModel::from_xml_string(&template.render(&default))
        .map_err(|e| err(("model.file".into(), format!("MuJoCo cannot compile it at the default design: {e}"))))?;
    let (root, joints) = layout(&compiled).map_err(err)?;
    check_against_model(&spec, root, &compiled).map_err(err)?;
    let timestep = compiled.ffi().opt.timestep;
    let mut data = MjData::new(Box::new(compiled));
    let default_height = pose::standing_height(&mut data, root, clearance(&spec.start));
    let actuators = data.model().ffi().nu as usize;
    Ok(Body { source: source.into(), template, space, presets, root, joints, actuators, timestep, default_height, spec })
}

/// The clearance the standing height is measured with.
pub(crate) fn clearance(start: &StartSpec) -> f64 {
    match start {
        StartSpec::Stand { clearance, .. } => *clearance,
        StartSpec::Rest { .. } => 0.0,
    }
}

fn field(name: &str, reason: impl Into<String>) -> FieldError {
    (name.to_string(), reason.into())
}

fn check_fields(spec: &BodySpec) -> Result<(), FieldError> {
    let name_ok = !spec.name.is_empty() && spec.name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_');
    if !name_ok {
        return Err(field("name", format!("{:?}: use lowercase letters, digits, - and _ (it names directories)", spec.name)));
    }
    if spec.design.is_empty() {
        return Err(field("design", "declare at least one design value ([[design]])"));
    }
    for (i, p) in spec.design.iter().enumerate() {
        if p.name.is_empty() || spec.design[..i].iter().any(|q| q.name == p.name) {
            return Err(field(&format!("design[{i}].name"), format!("{:?}: names must be non-empty and unique", p.name)));
        }
        let [lo, hi] = p.bounds;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi) {
            return Err(field(&format!("design[{i}].bounds"), format!("[{lo}, {hi}]: need 0 < lower < upper (scale factors)")));
        }
        if !(lo <= p.default && p.default <= hi) {
            return Err(field(&format!("design[{i}].default"), format!("{} is outside the bounds [{lo}, {hi}]", p.default)));
        }
        if p.scales.is_empty() {
            return Err(field(&format!("design[{i}].scales"), "a design value must scale at least one attribute"));
        }
    }
    check_start(&spec.start)?;
    check_reward(spec)?;
    check_terminate(spec)?;
    let sim = &spec.sim;
    if !(1..=100).contains(&sim.frame_skip) {
        return Err(field("sim.frame_skip", format!("{}: allowed 1..=100", sim.frame_skip)));
    }
    if !(1..=100_000).contains(&sim.episode_steps) {
        return Err(field("sim.episode_steps", format!("{}: allowed 1..=100000", sim.episode_steps)));
    }
    Ok(())
}

fn non_negative(name: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(field(name, format!("{v}: need a finite value ≥ 0"))) }
}

fn check_start(start: &StartSpec) -> Result<(), FieldError> {
    match start {
        StartSpec::Stand { noise, clearance } => {
            non_negative("start.noise", *noise)?;
            non_negative("start.clearance", *clearance)
        }
        StartSpec::Rest { joint_angles, drop_height } => {
            non_negative("start.joint_angles", *joint_angles)?;
            match drop_height {
                Some(d) if !(d.factor.is_finite() && d.factor > 0.0) => {
                    Err(field("start.drop_height.factor", format!("{}: need a finite value > 0", d.factor)))
                }
                Some(d) if d.chains.is_empty() || d.chains.iter().any(|c| c.is_empty()) => {
                    Err(field("start.drop_height.chains", "need at least one non-empty list of capsule geom names"))
                }
                _ => Ok(()),
            }
        }
    }
}

fn check_reward(spec: &BodySpec) -> Result<(), FieldError> {
    let r = &spec.reward;
    if !r.forward_weight.is_finite() {
        return Err(field("reward.forward_weight", format!("{}: need a finite value", r.forward_weight)));
    }
    non_negative("reward.ctrl_cost", r.ctrl_cost)?;
    if !r.healthy_bonus.is_finite() {
        return Err(field("reward.healthy_bonus", format!("{}: need a finite value", r.healthy_bonus)));
    }
    Ok(())
}

fn check_range(name: &str, range: Option<[f64; 2]>) -> Result<(), FieldError> {
    match range {
        Some([lo, hi]) if lo.is_nan() || hi.is_nan() || lo >= hi => Err(field(name, format!("[{lo}, {hi}]: need lower < upper"))),
        _ => Ok(()),
    }
}

fn check_terminate(spec: &BodySpec) -> Result<(), FieldError> {
    let t = &spec.terminate;
    check_range("terminate.z", t.z)?;
    check_range("terminate.pitch", t.pitch)?;
    // Written so that NaN fails too.
    if let Some(max) = t.state_max
        && max.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
    {
        return Err(field("terminate.state_max", format!("{max}: need a value > 0")));
    }
    if t.scale_z && t.z.is_none() {
        return Err(field("terminate.scale_z", "scales terminate.z, which is not given"));
    }
    Ok(())
}

fn design_space(spec: &BodySpec) -> Result<DesignSpace, FieldError> {
    let names: Vec<&str> = spec.design.iter().map(|p| p.name.as_str()).collect();
    let lower: Vec<f32> = spec.design.iter().map(|p| p.bounds[0]).collect();
    let upper: Vec<f32> = spec.design.iter().map(|p| p.bounds[1]).collect();
    let default: Vec<f32> = spec.design.iter().map(|p| p.default).collect();
    DesignSpace::new(&names, &lower, &upper, &default).map_err(|e| field("design", e.to_string()))
}

fn presets(spec: &BodySpec, space: &DesignSpace) -> Result<Vec<Vec<f32>>, FieldError> {
    if spec.presets.is_empty() {
        return Ok(vec![space.default_design().to_vec()]);
    }
    for (i, xi) in spec.presets.iter().enumerate() {
        space.check(xi).map_err(|e| field(&format!("presets[{i}]"), e.to_string()))?;
    }
    Ok(spec.presets.clone())
}

/// The root's kind and the number of hinge joints after it; errors say what the model lacks.
fn layout(model: &MjModel) -> Result<(Root, usize), FieldError> {
    let ffi = model.ffi();
    let (types, axes) = (model.jnt_type(), model.jnt_axis());
    let is = |j: usize, t: MjtJoint, axis: [f64; 3]| types.get(j) == Some(&t) && axes[j] == axis;
    let root = if types.first() == Some(&MjtJoint::mjJNT_FREE) {
        Root::Free
    } else if is(0, MjtJoint::mjJNT_SLIDE, [1.0, 0.0, 0.0])
        && is(1, MjtJoint::mjJNT_SLIDE, [0.0, 0.0, 1.0])
        && is(2, MjtJoint::mjJNT_HINGE, [0.0, 1.0, 0.0])
    {
        Root::Planar
    } else {
        return Err(field(
            "model.file",
            "the root must be a free joint, or slide x (axis 1 0 0), slide z (0 0 1) and hinge y (0 1 0) in that order",
        ));
    };
    let first = root.joints();
    let njnt = ffi.njnt as usize;
    for (j, (kind, limited)) in types.iter().zip(model.jnt_limited()).enumerate().skip(first) {
        let name = model.id_to_name(MjtObjBase::mjOBJ_JOINT, j).unwrap_or("(unnamed)").to_string();
        if *kind != MjtJoint::mjJNT_HINGE {
            return Err(field("model.file", format!("joint `{name}` is not a hinge: only the root may slide or be free")));
        }
        if !limited {
            return Err(field("model.file", format!("joint `{name}` has no range: observations scale joint angles between their limits")));
        }
    }
    if ffi.nu == 0 {
        return Err(field("model.file", "the model has no actuator"));
    }
    for a in 0..ffi.nu as usize {
        let [lo, hi] = model.actuator_ctrlrange()[a];
        if !model.actuator_ctrllimited()[a] || lo != -1.0 || hi != 1.0 {
            let name = model.id_to_name(MjtObjBase::mjOBJ_ACTUATOR, a).unwrap_or("(unnamed)");
            return Err(field(
                "model.file",
                format!("actuator `{name}` must have ctrlrange=\"-1 1\" (actions are in [-1, 1]; scale torques with gear)"),
            ));
        }
    }
    Ok((root, njnt - first))
}

/// Checks the fields that need the compiled model: pose and termination against the root,
/// the drop height's capsules.
fn check_against_model(spec: &BodySpec, root: Root, model: &MjModel) -> Result<(), FieldError> {
    if root != Root::Planar {
        if matches!(spec.start, StartSpec::Rest { .. }) {
            return Err(field("start.pose", "\"rest\" lays a planar body on the ground; use \"stand\" for a free-floating body"));
        }
        if spec.terminate.pitch.is_some() {
            return Err(field("terminate.pitch", "pitch is a planar body's; a free body has no single pitch angle"));
        }
    }
    if let StartSpec::Rest { drop_height: Some(d), .. } = &spec.start {
        for (c, chain) in d.chains.iter().enumerate() {
            for name in chain {
                let capsule = !name.contains('\0')
                    && model.name_to_id(MjtObjBase::mjOBJ_GEOM, name).is_some_and(|g| model.geom_type()[g] == MjtGeomBase::mjGEOM_CAPSULE);
                if !capsule {
                    return Err(field(&format!("start.drop_height.chains[{c}]"), format!("`{name}` is not a capsule geom of the model")));
                }
            }
        }
    }
    Ok(())
}
