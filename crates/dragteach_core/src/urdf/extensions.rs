//! dragteach's own elements in a URDF, children of `<robot>` in the namespace
//! [`super::NAMESPACE`]: what URDF has no place for (an acceleration limit before URDF
//! 1.2, a jerk limit, the tool point, the home pose). URDF readers skip elements they do not
//! know.
//!
//! ```xml
//! <robot name="arm" xmlns:dragteach="urn:dragteach:urdf:1">
//!   <dragteach:limits joint="shoulder" max_acceleration="10" max_jerk="100"/>
//!   <dragteach:tool link="flange" xyz="0 0 0.05" rpy="0 0 0"/>
//!   <dragteach:home q="0 0.8 -0.5 -1.2"/>
//!   <dragteach:payload mass="0.8" com="0 0 0.06" force_bias="0 0 0" torque_bias="0 0 0"/>
//! </robot>
//! ```
//!
//! `<dragteach:payload>` is what hangs on the force sensor at the tool (kilograms, and
//! metres, newtons and newton-metres in the tool frame), as `dragteach`'s payload calibration
//! estimates it ([`crate::payload`]); `com`, `force_bias` and `torque_bias` default to zero.
//!
//! ```xml
//! ```
//!
//! Their local names differ from URDF's own (`link`, `joint`, `material`): URDF readers that
//! match elements by local name would take a `<dragteach:joint>` for a joint.

use std::collections::HashMap;

use quick_xml::events::{BytesStart, Event};
use quick_xml::name::{Namespace, ResolveResult};
use quick_xml::reader::NsReader;

use super::NAMESPACE;
use crate::error::UrdfError;

/// `<dragteach:tool>`: the tool frame, on a link, offset by an origin.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ToolElement {
    /// The link it is fixed to; the tip when absent.
    pub link: Option<String>,
    /// The tool frame's origin in that link's frame.
    pub xyz: [f64; 3],
    /// Its roll, pitch, yaw.
    pub rpy: [f64; 3],
}

/// What the `<dragteach:limits>` of one joint give.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct LimitsElement {
    /// `max_acceleration`, per second².
    pub max_acceleration: Option<f64>,
    /// `max_jerk`, per second³.
    pub max_jerk: Option<f64>,
}

/// Every dragteach element of a document.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Extensions {
    /// `<dragteach:limits joint=.. max_acceleration=.. max_jerk=..>` by joint.
    pub limits: HashMap<String, LimitsElement>,
    /// `<dragteach:tool>`.
    pub tool: Option<ToolElement>,
    /// `<dragteach:home q=..>`.
    pub home: Option<Vec<f64>>,
    /// `<dragteach:payload mass=.. com=.. force_bias=.. torque_bias=..>`.
    pub payload: Option<crate::payload::Payload>,
}

fn error(element: &str, message: impl Into<String>) -> UrdfError {
    UrdfError::Extension {
        element: element.to_owned(),
        message: message.into(),
    }
}

/// The attributes of one element, by name.
fn attributes(e: &BytesStart<'_>, element: &str) -> Result<HashMap<String, String>, UrdfError> {
    let mut out = HashMap::new();
    for attr in e.attributes() {
        let attr = attr.map_err(|err| error(element, err.to_string()))?;
        let key = String::from_utf8_lossy(attr.key.local_name().as_ref()).into_owned();
        let value = attr
            .unescape_value()
            .map_err(|err| error(element, err.to_string()))?
            .into_owned();
        out.insert(key, value);
    }
    Ok(out)
}

/// Whitespace-separated finite numbers; exactly `count` of them when given.
pub(crate) fn numbers(
    text: &str,
    count: Option<usize>,
    element: &str,
    attribute: &str,
) -> Result<Vec<f64>, UrdfError> {
    let mut values = Vec::new();
    for token in text.split_whitespace() {
        match token.parse::<f64>() {
            Ok(v) if v.is_finite() => values.push(v),
            _ => {
                return Err(error(
                    element,
                    format!("{attribute}=\"{text}\": {token:?} is not a finite number"),
                ));
            }
        }
    }
    if let Some(n) = count
        && values.len() != n
    {
        return Err(error(
            element,
            format!("{attribute}=\"{text}\" needs {n} numbers"),
        ));
    }
    Ok(values)
}

fn three(text: Option<&String>, element: &str, attribute: &str) -> Result<[f64; 3], UrdfError> {
    match text {
        None => Ok([0.0; 3]),
        Some(t) => {
            let v = numbers(t, Some(3), element, attribute)?;
            Ok([v[0], v[1], v[2]])
        }
    }
}

/// Refuses attributes other than `known`.
fn only(attrs: &HashMap<String, String>, known: &[&str], element: &str) -> Result<(), UrdfError> {
    let mut unknown: Vec<&String> = attrs
        .keys()
        .filter(|k| !known.contains(&k.as_str()))
        .collect();
    unknown.sort();
    match unknown.first() {
        Some(k) => Err(error(
            element,
            format!("unknown attribute {k:?} (known: {known:?})"),
        )),
        None => Ok(()),
    }
}

impl Extensions {
    fn add(&mut self, name: &str, attrs: HashMap<String, String>) -> Result<(), UrdfError> {
        match name {
            "limits" => {
                only(&attrs, &["joint", "max_acceleration", "max_jerk"], name)?;
                let joint = attrs
                    .get("joint")
                    .ok_or_else(|| error(name, "needs a joint attribute"))?;
                let entry = self.limits.entry(joint.clone()).or_default();
                for (attribute, slot) in [
                    ("max_acceleration", &mut entry.max_acceleration),
                    ("max_jerk", &mut entry.max_jerk),
                ] {
                    let Some(text) = attrs.get(attribute) else {
                        continue;
                    };
                    let v = numbers(text, Some(1), name, attribute)?[0];
                    if v <= 0.0 {
                        return Err(error(
                            name,
                            format!("joint {joint:?}: {attribute} must be > 0, got {v}"),
                        ));
                    }
                    if slot.replace(v).is_some() {
                        return Err(error(name, format!("joint {joint:?} appears twice")));
                    }
                }
            }
            "tool" => {
                only(&attrs, &["link", "xyz", "rpy"], name)?;
                if self.tool.is_some() {
                    return Err(error(name, "appears twice"));
                }
                self.tool = Some(ToolElement {
                    link: attrs.get("link").cloned(),
                    xyz: three(attrs.get("xyz"), name, "xyz")?,
                    rpy: three(attrs.get("rpy"), name, "rpy")?,
                });
            }
            "home" => {
                only(&attrs, &["q"], name)?;
                if self.home.is_some() {
                    return Err(error(name, "appears twice"));
                }
                let q = attrs
                    .get("q")
                    .ok_or_else(|| error(name, "needs a q attribute"))?;
                self.home = Some(numbers(q, None, name, "q")?);
            }
            "payload" => {
                only(&attrs, &["mass", "com", "force_bias", "torque_bias"], name)?;
                if self.payload.is_some() {
                    return Err(error(name, "appears twice"));
                }
                let mass = attrs
                    .get("mass")
                    .ok_or_else(|| error(name, "needs a mass attribute"))?;
                let payload = crate::payload::Payload {
                    mass_kg: numbers(mass, Some(1), name, "mass")?[0],
                    com_m: three(attrs.get("com"), name, "com")?,
                    force_bias_n: three(attrs.get("force_bias"), name, "force_bias")?,
                    torque_bias_nm: three(attrs.get("torque_bias"), name, "torque_bias")?,
                };
                payload.validate().map_err(|e| error(name, e.to_string()))?;
                self.payload = Some(payload);
            }
            other => {
                return Err(error(
                    other,
                    "unknown element (known: limits, tool, home, payload)",
                ));
            }
        }
        Ok(())
    }
}

/// Reads the dragteach elements of a URDF document. Elements of the namespace must be
/// children of `<robot>`; unknown ones, unknown attributes and malformed numbers are
/// errors, so that a misspelt extension is not silently ignored.
pub(crate) fn read(text: &str) -> Result<Extensions, UrdfError> {
    let mut reader = NsReader::from_str(text);
    let mut out = Extensions::default();
    let mut depth = 0usize;
    loop {
        let (ns, event) = reader.read_resolved_event().map_err(|e| UrdfError::Parse {
            message: e.to_string(),
        })?;
        let ours =
            matches!(ns, ResolveResult::Bound(Namespace(uri)) if uri == NAMESPACE.as_bytes());
        let (element, opens) = match event {
            Event::Start(e) => (e, true),
            Event::Empty(e) => (e, false),
            Event::End(_) => {
                depth = depth.saturating_sub(1);
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        if ours {
            let name = String::from_utf8_lossy(element.local_name().as_ref()).into_owned();
            if depth != 1 {
                return Err(error(&name, "must be a child of <robot>"));
            }
            let attrs = attributes(&element, &name)?;
            out.add(&name, attrs)?;
        }
        if opens {
            depth += 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(inner: &str) -> String {
        format!(r#"<robot name="r" xmlns:dt="{NAMESPACE}"><link name="a"/>{inner}</robot>"#)
    }

    #[test]
    fn elements_are_read_under_any_prefix() {
        let ext = read(&doc(
            r#"<dt:limits joint="j" max_acceleration="12.5"/><dt:limits joint="k" max_jerk="80"/><dt:limits joint="l" max_acceleration="3" max_jerk="30"/><dt:tool link="a" xyz="0 0 0.1"/><dt:home q=" 1 2  3"/>"#,
        ))
        .expect("valid");
        let limits = |j: &str| ext.limits.get(j).copied().unwrap_or_default();
        assert_eq!(
            (limits("j").max_acceleration, limits("j").max_jerk),
            (Some(12.5), None)
        );
        assert_eq!(
            (limits("k").max_acceleration, limits("k").max_jerk),
            (None, Some(80.0))
        );
        assert_eq!(
            (limits("l").max_acceleration, limits("l").max_jerk),
            (Some(3.0), Some(30.0))
        );
        let tool = ext.tool.expect("tool");
        assert_eq!(tool.link.as_deref(), Some("a"));
        assert_eq!((tool.xyz, tool.rpy), ([0.0, 0.0, 0.1], [0.0; 3]));
        assert_eq!(ext.home, Some(vec![1.0, 2.0, 3.0]));
    }

    #[test]
    fn other_namespaces_are_ignored() {
        let text = r#"<robot name="r" xmlns:x="urn:other"><x:home q="nonsense"/></robot>"#;
        assert_eq!(read(text).expect("valid"), Extensions::default());
    }

    #[test]
    fn malformed_elements_are_refused_by_name() {
        for (inner, needle) in [
            (r#"<dt:homes q="1"/>"#, "<dragteach:homes>: unknown element"),
            (r#"<dt:home q="1 NaN"/>"#, "\"NaN\" is not a finite number"),
            (r#"<dt:tool xyz="1 2"/>"#, "needs 3 numbers"),
            (r#"<dt:tool lnk="a"/>"#, "unknown attribute \"lnk\""),
            (
                r#"<dt:limits joint="j" max_acceleration="-1"/>"#,
                "must be > 0",
            ),
            (r#"<dt:limits max_acceleration="1"/>"#, "needs a joint"),
            (
                r#"<dt:limits joint="j" max_jerk="0"/>"#,
                "max_jerk must be > 0",
            ),
            (
                r#"<dt:limits joint="j" max_jerk="fast"/>"#,
                "\"fast\" is not a finite number",
            ),
            (
                r#"<dt:limits joint="j" max_jerk="5"/><dt:limits joint="j" max_jerk="6"/>"#,
                "appears twice",
            ),
            (r#"<dt:home q="1"/><dt:home q="2"/>"#, "appears twice"),
            (
                r#"<link name="b"><dt:home q="1"/></link>"#,
                "must be a child of <robot>",
            ),
        ] {
            let err = read(&doc(inner)).expect_err(inner).to_string();
            assert!(err.contains(needle), "{inner}: {err}");
        }
    }
}
