//! [`KinematicModel`] to URDF: one link per body, one joint per moving joint with its axis
//! on z, the tool as a link on a fixed joint, and the dragteach elements for what URDF has
//! no place for. Written with quick-xml's writer rather than urdf-rs's: that one cannot hold
//! the extension elements or a comment, and gives every link a zero-mass `<inertial>`.

use std::io;

use nalgebra::{Rotation3, Translation3, Vector3};
use quick_xml::Writer;
use quick_xml::events::{BytesDecl, BytesText, Event};

use super::NAMESPACE;
use crate::robot::model::{
    JointKind, KinematicModel, Shape, Transform, Visual, xyz_rpy_of, z_onto,
};

/// A number as written: the shortest text that reads back as the same `f64`, with −0 as 0.
fn number(v: f64) -> String {
    format!("{}", v + 0.0)
}

fn numbers(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| number(*v))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A name, or its default when empty.
fn name_or(name: &str, default: impl FnOnce() -> String) -> String {
    if name.is_empty() {
        default()
    } else {
        name.to_owned()
    }
}

/// Simple shapes for a model that has none, so that any URDF viewer draws the arm: a rod
/// from each body's origin to the next joint's (or the tool point), and a drum along each
/// joint's axis, sized in proportion to the chain's length.
fn default_visuals(model: &KinematicModel) -> Vec<Visual> {
    let n = model.joints.len();
    let next = |body: usize| {
        if body < n {
            model.joints[body].parent_from_joint.translation.vector
        } else {
            model.last_body_from_tool.translation.vector
        }
    };
    let length: f64 = (0..=n).map(|b| next(b).norm()).sum();
    // Sizes to a tenth of a millimetre: they are only for drawing.
    let mm = |x: f64| (x * 1e4).round() / 1e4;
    let radius = mm(0.02 * length.max(0.1));
    let mut out = Vec::new();
    for body in 0..=n {
        let to = next(body);
        let rod = to.norm();
        if rod > 1e-9 {
            out.push(Visual {
                body,
                body_from_shape: Transform::from_parts(
                    Translation3::from(to * 0.5),
                    z_onto(&(to / rod)),
                ),
                shape: Shape::Cylinder {
                    radius_m: radius,
                    length_m: rod,
                },
                rgba: Some([0.62, 0.64, 0.68, 1.0]),
            });
        }
        if body > 0 {
            out.push(Visual {
                body,
                body_from_shape: Transform::from_parts(
                    Translation3::from(Vector3::zeros()),
                    Rotation3::identity(),
                ),
                shape: Shape::Cylinder {
                    radius_m: mm(1.6 * radius),
                    length_m: mm(3.6 * radius),
                },
                rgba: Some([0.95, 0.55, 0.15, 1.0]),
            });
        }
    }
    out
}

fn origin<W: io::Write>(w: &mut Writer<W>, t: &Transform) -> io::Result<()> {
    let (xyz, rpy) = xyz_rpy_of(t);
    w.create_element("origin")
        .with_attribute(("xyz", numbers(&xyz).as_str()))
        .with_attribute(("rpy", numbers(&rpy).as_str()))
        .write_empty()?;
    Ok(())
}

fn visual<W: io::Write>(w: &mut Writer<W>, v: &Visual, material: &str) -> io::Result<()> {
    w.create_element("visual").write_inner_content(|w| {
        origin(w, &v.body_from_shape)?;
        w.create_element("geometry").write_inner_content(|w| {
            let e = match &v.shape {
                Shape::Box { size_m } => w
                    .create_element("box")
                    .with_attribute(("size", numbers(size_m).as_str())),
                Shape::Cylinder { radius_m, length_m } => w
                    .create_element("cylinder")
                    .with_attribute(("radius", number(*radius_m).as_str()))
                    .with_attribute(("length", number(*length_m).as_str())),
                Shape::Capsule { radius_m, length_m } => w
                    .create_element("capsule")
                    .with_attribute(("radius", number(*radius_m).as_str()))
                    .with_attribute(("length", number(*length_m).as_str())),
                Shape::Sphere { radius_m } => w
                    .create_element("sphere")
                    .with_attribute(("radius", number(*radius_m).as_str())),
                Shape::Mesh { filename, scale } => w
                    .create_element("mesh")
                    .with_attribute(("filename", filename.as_str()))
                    .with_attribute(("scale", numbers(scale).as_str())),
            };
            e.write_empty()?;
            Ok(())
        })?;
        if let Some(rgba) = &v.rgba {
            w.create_element("material")
                .with_attribute(("name", material))
                .write_inner_content(|w| {
                    w.create_element("color")
                        .with_attribute(("rgba", numbers(rgba).as_str()))
                        .write_empty()?;
                    Ok(())
                })?;
        }
        Ok(())
    })?;
    Ok(())
}

fn link<W: io::Write>(w: &mut Writer<W>, name: &str, visuals: &[&Visual]) -> io::Result<()> {
    let e = w.create_element("link").with_attribute(("name", name));
    if visuals.is_empty() {
        e.write_empty()?;
    } else {
        e.write_inner_content(|w| {
            for (k, v) in visuals.iter().enumerate() {
                visual(w, v, &format!("{name}_{k}"))?;
            }
            Ok(())
        })?;
    }
    Ok(())
}

/// Text fit for an XML comment (which may not hold `--`).
fn comment_text(text: &str) -> String {
    let mut out = text.replace("--", "- -");
    if out.ends_with('-') {
        out.push(' ');
    }
    out
}

fn document<W: io::Write>(w: &mut Writer<W>, model: &KinematicModel) -> io::Result<()> {
    let n = model.joints.len();
    let body_name = |b: usize| {
        name_or(model.body_names.get(b).map_or("", String::as_str), || {
            if b == 0 {
                "base_link".to_owned()
            } else {
                format!("link{b}")
            }
        })
    };
    let joint_name = |i: usize| name_or(&model.joints[i].name, || format!("joint{}", i + 1));
    let tool_name = name_or(&model.tool_name, || "tool".to_owned());
    let drawn = if model.visuals.is_empty() {
        default_visuals(model)
    } else {
        model.visuals.clone()
    };
    let on = |b: usize| drawn.iter().filter(|v| v.body == b).collect::<Vec<_>>();

    w.write_event(Event::Decl(BytesDecl::new("1.0", None, None)))?;
    let mut about = format!(" {}", comment_text(&model.name));
    if !model.source.is_empty() {
        about = format!("{about}\n     Source: {}", comment_text(&model.source));
    }
    about.push(' ');
    w.write_event(Event::Comment(BytesText::from_escaped(about)))?;
    w.write_event(Event::Comment(BytesText::from_escaped(
        " Written by dragteach from its kinematic model: every joint moves about (or along) the z \
         axis of its frame; the dragteach elements hold what URDF has no place for. ",
    )))?;
    w.create_element("robot")
        .with_attribute(("name", model.name.as_str()))
        .with_attribute(("xmlns:dragteach", NAMESPACE))
        .write_inner_content(|w| {
            link(w, &body_name(0), &on(0))?;
            for (i, j) in model.joints.iter().enumerate() {
                w.create_element("joint")
                    .with_attribute(("name", joint_name(i).as_str()))
                    .with_attribute(("type", j.kind.urdf_name()))
                    .write_inner_content(|w| {
                        origin(w, &j.parent_from_joint)?;
                        w.create_element("parent")
                            .with_attribute(("link", body_name(i).as_str()))
                            .write_empty()?;
                        w.create_element("child")
                            .with_attribute(("link", body_name(i + 1).as_str()))
                            .write_empty()?;
                        w.create_element("axis")
                            .with_attribute(("xyz", "0 0 1"))
                            .write_empty()?;
                        let l = &j.limits;
                        let effort = number(l.max_effort.unwrap_or(0.0));
                        let velocity = number(l.max_velocity);
                        let e = w.create_element("limit");
                        let e = if j.kind == JointKind::Continuous {
                            e
                        } else {
                            e.with_attribute(("lower", number(l.min).as_str()))
                                .with_attribute(("upper", number(l.max).as_str()))
                        };
                        e.with_attribute(("effort", effort.as_str()))
                            .with_attribute(("velocity", velocity.as_str()))
                            .write_empty()?;
                        Ok(())
                    })?;
                link(w, &body_name(i + 1), &on(i + 1))?;
            }
            let last = body_name(n);
            let tool_is_last = tool_name == last;
            if !tool_is_last {
                w.create_element("joint")
                    .with_attribute(("name", format!("{tool_name}_joint").as_str()))
                    .with_attribute(("type", "fixed"))
                    .write_inner_content(|w| {
                        origin(w, &model.last_body_from_tool)?;
                        w.create_element("parent")
                            .with_attribute(("link", last.as_str()))
                            .write_empty()?;
                        w.create_element("child")
                            .with_attribute(("link", tool_name.as_str()))
                            .write_empty()?;
                        Ok(())
                    })?;
                link(w, &tool_name, &[])?;
            }
            for (i, j) in model.joints.iter().enumerate() {
                w.create_element("dragteach:limits")
                    .with_attribute(("joint", joint_name(i).as_str()))
                    .with_attribute((
                        "max_acceleration",
                        number(j.limits.max_acceleration).as_str(),
                    ))
                    .with_attribute(("max_jerk", number(j.limits.max_jerk).as_str()))
                    .write_empty()?;
            }
            let tool = w
                .create_element("dragteach:tool")
                .with_attribute(("link", tool_name.as_str()));
            if tool_is_last {
                let (xyz, rpy) = xyz_rpy_of(&model.last_body_from_tool);
                tool.with_attribute(("xyz", numbers(&xyz).as_str()))
                    .with_attribute(("rpy", numbers(&rpy).as_str()))
                    .write_empty()?;
            } else {
                tool.write_empty()?;
            }
            if let Some(home) = &model.home {
                w.create_element("dragteach:home")
                    .with_attribute(("q", numbers(home).as_str()))
                    .write_empty()?;
            }
            if let Some(p) = &model.payload {
                w.create_element("dragteach:payload")
                    .with_attribute(("mass", number(p.mass_kg).as_str()))
                    .with_attribute(("com", numbers(&p.com_m).as_str()))
                    .with_attribute(("force_bias", numbers(&p.force_bias_n).as_str()))
                    .with_attribute(("torque_bias", numbers(&p.torque_bias_nm).as_str()))
                    .write_empty()?;
            }
            Ok(())
        })?;
    Ok(())
}

/// The model as a URDF document.
pub(crate) fn urdf_of(model: &KinematicModel) -> String {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    // Writing into memory cannot fail, and quick-xml writes UTF-8.
    if let Err(e) = document(&mut w, model) {
        panic!("writing URDF into memory failed: {e}");
    }
    let mut text = String::from_utf8_lossy(&w.into_inner()).into_owned();
    text.push('\n');
    text
}
