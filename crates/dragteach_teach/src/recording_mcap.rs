//! Recordings as MCAP files, the log format of Foxglove and ROS 2: the samples themselves (read
//! back exactly), the robot's URDF and every link's transform at each sample, so that
//! Foxglove's 3-D panel moves the arm and its Plot panel draws the joints and the force.
//!
//! | topic | schema (encoding) | what |
//! |---|---|---|
//! | `/robot_description` | `std_msgs/msg/String` (JSON) | the URDF, once, at the first sample |
//! | `/tf` | `foxglove.FrameTransforms` (JSON) | every link's frame in its parent's, each sample |
//! | `/dragteach/recording` | `dragteach.RecordingSample` (JSON) | `t_s`, `q_rad`, `position_m`, `force_n` |
//!
//! The recording's name and format version are the metadata of its `/dragteach/recording`
//! channel (`name`, `version`). Chunks are not compressed: the compressors are C libraries,
//! and the page builds this crate for wasm.

use std::collections::BTreeMap;
use std::io::Cursor;

use dragteach_core::Robot;
use dragteach_core::urdf::LinkTree;
use serde::Serialize;

use crate::{RECORDING_VERSION, Recording, Sample, TeachError};

/// The channel of the samples.
pub const SAMPLE_TOPIC: &str = "/dragteach/recording";
/// The channel of the URDF.
pub const DESCRIPTION_TOPIC: &str = "/robot_description";
/// The channel of the link transforms.
pub const TRANSFORMS_TOPIC: &str = "/tf";

/// The first bytes of every MCAP file.
pub const MAGIC: &[u8] = mcap::MAGIC;

const STRING_SCHEMA: &str =
    r#"{"type":"object","properties":{"data":{"type":"string","description":"The URDF"}}}"#;

const SAMPLE_SCHEMA: &str = r#"{"title":"dragteach.RecordingSample","type":"object","properties":{
"t_s":{"type":"number","description":"time since the recording started, s"},
"q_rad":{"type":"array","items":{"type":"number"},"description":"measured joints"},
"position_m":{"type":"array","items":{"type":"number"},"description":"tool point, base frame"},
"force_n":{"type":"array","items":{"type":"number"},"description":"hand force acted on"}}}"#;

const VECTOR: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUATERNION: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

fn transforms_schema() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransforms","type":"object","properties":{{"transforms":{{"type":"array","items":{{"type":"object","properties":{{
"timestamp":{{"type":"object","properties":{{"sec":{{"type":"integer"}},"nsec":{{"type":"integer"}}}}}},
"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},
"translation":{VECTOR},"rotation":{QUATERNION}}}}}}}}}}}"#
    )
}

#[derive(Serialize)]
struct Stamp {
    sec: u64,
    nsec: u32,
}

#[derive(Serialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Xyzw {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct FrameTransform<'a> {
    timestamp: Stamp,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: Xyz,
    rotation: Xyzw,
}

#[derive(Serialize)]
struct FrameTransforms<'a> {
    transforms: Vec<FrameTransform<'a>>,
}

#[derive(Serialize)]
struct Description<'a> {
    data: &'a str,
}

/// A sample as written: borrowed on the way out.
#[derive(Serialize)]
struct SampleOut<'a> {
    t_s: f64,
    q_rad: &'a [f64],
    position_m: [f64; 3],
    force_n: [f64; 3],
}

fn mcap_error(e: impl std::fmt::Display) -> TeachError {
    TeachError::Parse {
        reason: format!("MCAP: {e}"),
    }
}

/// Nanoseconds of recording time `t_s` for a recording that started at `start_unix_ns`.
fn log_time(start_unix_ns: u64, t_s: f64) -> u64 {
    start_unix_ns.saturating_add((t_s.max(0.0) * 1e9).round() as u64)
}

impl Recording {
    /// The recording as an MCAP file of `robot` (which made it), its clock starting at
    /// `start_unix_ns` (nanoseconds since the Unix epoch). Fails only for a recording with
    /// another joint count than the robot's, or a robot whose URDF does not read back.
    pub fn to_mcap(&self, robot: &Robot, start_unix_ns: u64) -> Result<Vec<u8>, TeachError> {
        self.validate(robot.dof())?;
        let urdf = robot.to_urdf();
        let links = LinkTree::of(robot, &urdf).map_err(|e| TeachError::Parse {
            reason: format!("the robot's URDF: {e}"),
        })?;
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("dragteach ", env!("CARGO_PKG_VERSION")));
        let mut out = options
            .create(Cursor::new(Vec::new()))
            .map_err(mcap_error)?;
        let none = BTreeMap::new();
        let string = out
            .add_schema(
                "std_msgs/msg/String",
                "jsonschema",
                STRING_SCHEMA.as_bytes(),
            )
            .map_err(mcap_error)?;
        let description = out
            .add_channel(string, DESCRIPTION_TOPIC, "json", &none)
            .map_err(mcap_error)?;
        let tf = out
            .add_schema(
                "foxglove.FrameTransforms",
                "jsonschema",
                transforms_schema().as_bytes(),
            )
            .map_err(mcap_error)?;
        let transforms = out
            .add_channel(tf, TRANSFORMS_TOPIC, "json", &none)
            .map_err(mcap_error)?;
        let sample_schema = out
            .add_schema(
                "dragteach.RecordingSample",
                "jsonschema",
                SAMPLE_SCHEMA.as_bytes(),
            )
            .map_err(mcap_error)?;
        let meta = BTreeMap::from([
            ("name".to_owned(), self.name.clone()),
            ("version".to_owned(), RECORDING_VERSION.to_string()),
            ("robot".to_owned(), robot.name().to_owned()),
        ]);
        let samples = out
            .add_channel(sample_schema, SAMPLE_TOPIC, "json", &meta)
            .map_err(mcap_error)?;

        let mut sequence = 0u32;
        let mut write = |out: &mut mcap::Writer<_>, channel_id, time, data: &[u8]| {
            sequence += 1;
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time: time,
                publish_time: time,
            };
            out.write_to_known_channel(&header, data)
                .map_err(mcap_error)
        };
        let first = log_time(start_unix_ns, self.samples.first().map_or(0.0, |s| s.t_s));
        let text = serde_json::to_vec(&Description { data: &urdf }).map_err(mcap_error)?;
        write(&mut out, description, first, &text)?;
        for s in &self.samples {
            let ns = log_time(start_unix_ns, s.t_s);
            let frames = FrameTransforms {
                transforms: links
                    .transforms(&s.q_rad)
                    .map(|(parent, child, t)| {
                        let p = t.translation.vector;
                        let r = t.rotation.quaternion();
                        FrameTransform {
                            timestamp: Stamp {
                                sec: ns / 1_000_000_000,
                                nsec: (ns % 1_000_000_000) as u32,
                            },
                            parent_frame_id: parent,
                            child_frame_id: child,
                            translation: Xyz {
                                x: p.x,
                                y: p.y,
                                z: p.z,
                            },
                            rotation: Xyzw {
                                x: r.i,
                                y: r.j,
                                z: r.k,
                                w: r.w,
                            },
                        }
                    })
                    .collect(),
            };
            let text = serde_json::to_vec(&frames).map_err(mcap_error)?;
            write(&mut out, transforms, ns, &text)?;
            let text = serde_json::to_vec(&SampleOut {
                t_s: s.t_s,
                q_rad: &s.q_rad,
                position_m: s.position_m,
                force_n: s.force_n,
            })
            .map_err(mcap_error)?;
            write(&mut out, samples, ns, &text)?;
        }
        out.finish().map_err(mcap_error)?;
        Ok(out.into_inner().into_inner())
    }

    /// Reads a recording for `dof` joints from an MCAP file: the messages of its
    /// `/dragteach/recording` channel, in the file's order, and its name from the channel's
    /// metadata. A file that is not MCAP, has no such channel, or is cut short is refused
    /// with the reason; the recording is then checked as a loaded JSON one is.
    pub fn from_mcap(bytes: &[u8], dof: usize) -> Result<Self, TeachError> {
        if !bytes.starts_with(MAGIC) {
            return Err(TeachError::Parse {
                reason: "not an MCAP file (it does not start with the MCAP magic)".into(),
            });
        }
        let mut name = None;
        let mut version = None;
        let mut samples = Vec::new();
        for message in mcap::MessageStream::new(bytes).map_err(mcap_error)? {
            let message = message.map_err(mcap_error)?;
            if message.channel.topic != SAMPLE_TOPIC {
                continue;
            }
            if name.is_none() {
                let meta = &message.channel.metadata;
                name = Some(meta.get("name").cloned().unwrap_or_default());
                version = meta.get("version").cloned();
            }
            let sample: Sample =
                serde_json::from_slice(&message.data).map_err(|e| TeachError::Parse {
                    reason: format!("MCAP message {} on {SAMPLE_TOPIC}: {e}", samples.len()),
                })?;
            samples.push(sample);
        }
        let Some(name) = name else {
            return Err(TeachError::Parse {
                reason: format!("the MCAP file has no {SAMPLE_TOPIC} messages"),
            });
        };
        let version = match version {
            None => RECORDING_VERSION,
            Some(v) => v.parse().map_err(|_| TeachError::Parse {
                reason: format!("MCAP: the recording's version {v:?} is not a number"),
            })?,
        };
        let recording = Recording {
            version,
            name,
            samples,
        };
        recording.validate(dof)?;
        Ok(recording)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // a test fails loudly on a surprise
mod tests {
    #[cfg(target_family = "wasm")]
    use wasm_bindgen_test::wasm_bindgen_test as test;

    use dragteach_core::Robot;
    use dragteach_core::urdf::LinkTree;

    use crate::{Recorder, Recording};

    use super::*;

    fn panda() -> Robot {
        let (_, text) = dragteach_core::robot::SHIPPED_ROBOTS
            .iter()
            .find(|(name, _)| *name == "panda.urdf")
            .expect("the Panda is shipped");
        Robot::from_urdf(text, None, None).unwrap()
    }

    /// A recording of `robot` moving every joint, with a force that changes.
    fn take(robot: &Robot, n: usize) -> Recording {
        let mut r = Recorder::start(3.0, 0.01);
        let home = robot.home();
        for i in 0..n {
            let t = 3.0 + 0.01 * i as f64 + 1e-4 * (i as f64).sin();
            let mut q = home;
            for j in 0..robot.dof() {
                q[j] += 0.3 * (0.7 * t + j as f64).sin() / 3.0;
            }
            let p = robot.fk(&q);
            let f = [1.0 / 3.0 + t, -0.1 * t, std::f64::consts::PI];
            r.offer(t, &q.as_slice()[..robot.dof()], [p.x, p.y, p.z], f);
        }
        r.finish("a take".into())
    }

    #[test]
    fn a_recording_reads_back_from_its_mcap_exactly() {
        for robot in [Robot::paper_arm(), panda()] {
            let rec = take(&robot, 300);
            let bytes = rec.to_mcap(&robot, 1_700_000_000_000_000_000).unwrap();
            assert!(bytes.starts_with(MAGIC));
            let back = Recording::from_mcap(&bytes, robot.dof()).unwrap();
            assert_eq!(back, rec, "{}", robot.name());
        }
    }

    #[test]
    fn the_mcap_has_the_urdf_and_transforms_that_agree_with_the_samples() {
        let robot = panda();
        let rec = take(&robot, 50);
        let start = 1_700_000_000_000_000_000;
        let bytes = rec.to_mcap(&robot, start).unwrap();
        let mut urdf = None;
        let mut frames = Vec::new();
        let mut times = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            match m.channel.topic.as_str() {
                DESCRIPTION_TOPIC => urdf = json["data"].as_str().map(str::to_owned),
                TRANSFORMS_TOPIC => {
                    frames.push(json);
                    times.push(m.log_time);
                }
                SAMPLE_TOPIC => {}
                other => panic!("unexpected topic {other}"),
            }
        }
        let urdf = urdf.expect("the URDF is in the file");
        assert_eq!(Robot::from_urdf(&urdf, None, None).unwrap().dof(), 7);
        assert_eq!(frames.len(), rec.samples.len());
        let links = LinkTree::of(&robot, &urdf).unwrap();
        for ((json, s), ns) in frames.iter().zip(&rec.samples).zip(&times) {
            assert_eq!(*ns, start + (s.t_s * 1e9).round() as u64);
            // Compose the transforms of the file, by frame name, from the base to the tip.
            let list = json["transforms"].as_array().unwrap();
            let mut frame = links.base_frame.clone();
            let mut pose = nalgebra::Isometry3::identity();
            while let Some(t) = list.iter().find(|t| t["parent_frame_id"] == frame.as_str()) {
                let v = |k: &str, a: &str| t[k][a].as_f64().unwrap();
                let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    v("rotation", "w"),
                    v("rotation", "x"),
                    v("rotation", "y"),
                    v("rotation", "z"),
                ));
                let p = nalgebra::Translation3::new(
                    v("translation", "x"),
                    v("translation", "y"),
                    v("translation", "z"),
                );
                pose *= nalgebra::Isometry3::from_parts(p, r);
                frame = t["child_frame_id"].as_str().unwrap().to_owned();
            }
            assert_eq!(frame, links.tool_frame);
            let tool = (pose * links.tip_from_tool).translation.vector;
            let err = (tool - nalgebra::Vector3::from(s.position_m)).norm();
            assert!(err < 1e-9, "the transforms put the tool {err} m off");
        }
    }

    #[test]
    fn a_file_that_is_not_a_recording_is_refused_with_the_reason() {
        let robot = Robot::paper_arm();
        let bytes = take(&robot, 20).to_mcap(&robot, 0).unwrap();
        let err = |b: &[u8], dof| Recording::from_mcap(b, dof).unwrap_err().to_string();
        assert!(err(b"{\"version\":1}", 4).contains("not an MCAP file"));
        let cut = err(&bytes[..bytes.len() / 2], 4);
        assert!(cut.contains("MCAP"), "{cut}");
        let wrong = err(&bytes, 7);
        assert!(wrong.contains("wrong number of joints"), "{wrong}");
        // A well-formed MCAP file without samples.
        let mut out = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
        out.finish().unwrap();
        let empty = out.into_inner().into_inner();
        assert!(err(&empty, 4).contains("no /dragteach/recording messages"));
    }
}
