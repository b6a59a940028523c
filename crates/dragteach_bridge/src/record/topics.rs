//! The channels a session is recorded and viewed on, and the messages a state copy makes on
//! them: Foxglove's well-known schemas (protobuf, from the `foxglove` crate) where one fits,
//! JSON with a JSON schema for the rest, so that Foxglove draws and plots every channel.
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/robot_description` | `std_msgs/msg/String` (JSON) | the URDF, once a file (and once a second live) |
//! | `/tf` | `foxglove.FrameTransforms` | every link's frame in its parent's, each tick |
//! | `/dragteach/tool_pose` | `foxglove.PoseInFrame` | the tool frame in the base frame |
//! | `/dragteach/force` | `foxglove.SceneUpdate` | the force acted on, as an arrow at the tool point |
//! | `/dragteach/state` | `dragteach.State` (JSON) | joints, tool point, forces, W, mode, faults |
//! | `/dragteach/loop` | `dragteach.Loop` (JSON) | loop timing, sensor figures, records dropped (10 Hz) |
//! | `/dragteach/audit` | `dragteach.Audit` (JSON) | commands, parameter changes, handovers, faults |

use std::borrow::Cow;

use dragteach_core::Robot;
use dragteach_core::urdf::LinkTree;
use dragteach_protocol::{LoopStats, Mode, StateFaults};
use foxglove::Encode;
use foxglove::schemas::{
    ArrowPrimitive, Color, FrameTransform, FrameTransforms, Pose, PoseInFrame, Quaternion,
    SceneEntity, SceneUpdate, Timestamp, Vector3,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3 as V3};
use serde::Serialize;

use super::{AuditEntry, AuditKind, RecordError};
use crate::serve::control_loop::Snapshot;

/// The channels, in the order of [`Topic`].
pub const TOPICS: [&str; 7] = [
    "/robot_description",
    "/tf",
    "/dragteach/tool_pose",
    "/dragteach/force",
    "/dragteach/state",
    "/dragteach/loop",
    "/dragteach/audit",
];

/// One of [`TOPICS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `/robot_description`.
    RobotDescription = 0,
    /// `/tf`.
    Transforms = 1,
    /// `/dragteach/tool_pose`.
    ToolPose = 2,
    /// `/dragteach/force`.
    Force = 3,
    /// `/dragteach/state`.
    State = 4,
    /// `/dragteach/loop`.
    Loop = 5,
    /// `/dragteach/audit`.
    Audit = 6,
}

/// A channel's schema and message encoding.
#[derive(Debug, Clone)]
pub struct ChannelSpec {
    /// The topic.
    pub topic: &'static str,
    /// The schema's name.
    pub schema_name: String,
    /// `protobuf` or `jsonschema`.
    pub schema_encoding: String,
    /// The schema.
    pub schema_data: Cow<'static, [u8]>,
    /// `protobuf` or `json`.
    pub message_encoding: String,
}

const STRING_SCHEMA: &str =
    r#"{"type":"object","properties":{"data":{"type":"string","description":"The URDF"}}}"#;

const STATE_SCHEMA: &str = r#"{"title":"dragteach.State","type":"object","properties":{
"t_s":{"type":"number","description":"bridge time, s"},
"tick":{"type":"integer"},
"mode":{"type":"string"},
"q_rad":{"type":"array","items":{"type":"number"},"description":"measured joints"},
"q_command_rad":{"type":"array","items":{"type":"number"},"description":"commanded joints"},
"position_m":{"type":"array","items":{"type":"number"},"description":"tool point, base frame"},
"reference_m":{"type":"array","items":{"type":"number"}},
"velocity_m_per_s":{"type":"array","items":{"type":"number"}},
"force_n":{"type":"array","items":{"type":"number"},"description":"force acted on"},
"force_raw_n":{"type":"array","items":{"type":"number"}},
"virtual_force_n":{"type":"array","items":{"type":"number"}},
"sensor_force_n":{"type":"array","items":{"type":"number"}},
"sensor_torque_nm":{"type":"array","items":{"type":"number"},"description":"zero from a 3-axis sensor"},
"w":{"type":"number","description":"W(q), joint-limit objective"},
"faults":{"type":"object","additionalProperties":{"type":"boolean"}},
"bound":{"type":"array","items":{"type":"string"}},
"optimizing":{"type":"boolean"},
"sliding":{"type":"boolean"}}}"#;

const LOOP_SCHEMA: &str = r#"{"title":"dragteach.Loop","type":"object","properties":{
"t_s":{"type":"number"},
"loop":{"type":"object","description":"jitter and tick cost over the last second, µs"},
"sensor_rate_hz":{"type":"number"},
"sensor_samples":{"type":"integer"},
"sensor_errors":{"type":"integer"},
"sensor_fault":{"type":["string","null"]},
"records_dropped":{"type":"integer","description":"state copies the loop could not queue"},
"audit_dropped":{"type":"integer","description":"audit entries that found the queue full"}}}"#;

const AUDIT_SCHEMA: &str = r#"{"title":"dragteach.Audit","type":"object","properties":{
"t_s":{"type":"number","description":"bridge time, s"},
"kind":{"type":"string","enum":["command","params","control","fault","mode","recording"]},
"client":{"type":["integer","null"],"description":"the connection it came from"},
"what":{"type":"string"},
"accepted":{"type":["boolean","null"]},
"why":{"type":["string","null"]},
"detail":{"description":"the message, the parameters, …"}}}"#;

fn json_spec(topic: &'static str, name: &str, schema: &'static str) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema_name: name.to_owned(),
        schema_encoding: "jsonschema".to_owned(),
        schema_data: Cow::Borrowed(schema.as_bytes()),
        message_encoding: "json".to_owned(),
    }
}

fn protobuf_spec<T: Encode>(topic: &'static str) -> Result<ChannelSpec, RecordError> {
    let schema = T::get_schema().ok_or(RecordError::Schema { topic })?;
    Ok(ChannelSpec {
        topic,
        schema_name: schema.name,
        schema_encoding: schema.encoding,
        schema_data: schema.data,
        message_encoding: T::get_message_encoding(),
    })
}

/// Every channel, in the order of [`TOPICS`].
pub fn channel_specs() -> Result<Vec<ChannelSpec>, RecordError> {
    Ok(vec![
        json_spec(TOPICS[0], "std_msgs/msg/String", STRING_SCHEMA),
        protobuf_spec::<FrameTransforms>(TOPICS[1])?,
        protobuf_spec::<PoseInFrame>(TOPICS[2])?,
        protobuf_spec::<SceneUpdate>(TOPICS[3])?,
        json_spec(TOPICS[4], "dragteach.State", STATE_SCHEMA),
        json_spec(TOPICS[5], "dragteach.Loop", LOOP_SCHEMA),
        json_spec(TOPICS[6], "dragteach.Audit", AUDIT_SCHEMA),
    ])
}

/// Nanoseconds since the Unix epoch of bridge time `t_s` for a session that started at
/// `start_unix_ns`.
pub fn unix_ns(start_unix_ns: u64, t_s: f64) -> u64 {
    start_unix_ns.saturating_add((t_s.max(0.0) * 1e9) as u64)
}

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn pose(t: &Isometry3<f64>) -> Pose {
    let p = t.translation.vector;
    let r = t.rotation.quaternion();
    Pose {
        position: Some(Vector3 {
            x: p.x,
            y: p.y,
            z: p.z,
        }),
        orientation: Some(Quaternion {
            x: r.i,
            y: r.j,
            z: r.k,
            w: r.w,
        }),
    }
}

#[derive(Serialize)]
struct StateMessage<'a> {
    t_s: f64,
    tick: u64,
    mode: Mode,
    q_rad: &'a [f64],
    q_command_rad: &'a [f64],
    position_m: [f64; 3],
    reference_m: [f64; 3],
    velocity_m_per_s: [f64; 3],
    force_n: [f64; 3],
    force_raw_n: [f64; 3],
    virtual_force_n: [f64; 3],
    sensor_force_n: [f64; 3],
    sensor_torque_nm: [f64; 3],
    w: f64,
    faults: StateFaults,
    bound: Vec<String>,
    optimizing: bool,
    sliding: bool,
}

#[derive(Serialize)]
struct LoopMessage {
    t_s: f64,
    #[serde(rename = "loop")]
    loop_stats: LoopStats,
    sensor_rate_hz: f64,
    sensor_samples: u64,
    sensor_errors: u64,
    sensor_fault: Option<&'static str>,
    records_dropped: u64,
    audit_dropped: u64,
}

/// What a fault flag means, for the audit trail.
const FAULT_CAUSES: [(&str, &str); 7] = [
    (
        "stale_force",
        "no force sample within the controller's timeout",
    ),
    (
        "non_finite_force",
        "a force sample that was not finite was dropped",
    ),
    (
        "bad_joint_measurement",
        "the arm's measured joints were not finite or too far from the command",
    ),
    ("sensor", "the force sensor faulted"),
    (
        "watchdog",
        "the controlling client's virtual force or replay keep-alive expired (deadman)",
    ),
    ("arm", "the arm driver reports a fault"),
    (
        "pushed",
        "a push past the replay stop force stopped the replay",
    ),
];

fn fault_flags(f: &StateFaults) -> [bool; 7] {
    [
        f.stale_force,
        f.non_finite_force,
        f.bad_joint_measurement,
        f.sensor,
        f.watchdog,
        f.arm,
        f.pushed,
    ]
}

/// Turns state copies into the messages of [`TOPICS`]; keeps what it needs to see changes
/// (faults, mode) and to pace the loop channel.
#[derive(Debug)]
pub struct Encoder {
    /// The robot's links.
    pub links: LinkTree,
    /// The URDF.
    pub urdf: String,
    start_unix_ns: u64,
    last: Option<(StateFaults, Mode, Option<&'static str>)>,
    next_loop_s: f64,
    buf: Vec<u8>,
}

impl Encoder {
    /// An encoder for `robot`, stamping bridge time from `start_unix_ns`.
    pub fn new(robot: &Robot, start_unix_ns: u64) -> Result<Self, RecordError> {
        let urdf = robot.to_urdf();
        let links =
            LinkTree::of(robot, &urdf).map_err(|e| RecordError::Urdf { why: e.to_string() })?;
        Ok(Self {
            links,
            urdf,
            start_unix_ns,
            last: None,
            next_loop_s: f64::NEG_INFINITY,
            buf: Vec::with_capacity(4096),
        })
    }

    /// The Unix time of bridge time `t_s`, ns.
    pub fn unix_ns(&self, t_s: f64) -> u64 {
        unix_ns(self.start_unix_ns, t_s)
    }

    /// The `/robot_description` message.
    pub fn robot_description(&self) -> Vec<u8> {
        serde_json::to_vec(&serde_json::json!({ "data": self.urdf })).unwrap_or_default()
    }

    /// An audit entry's message.
    pub fn audit(entry: &AuditEntry) -> Vec<u8> {
        serde_json::to_vec(entry).unwrap_or_default()
    }

    /// The messages of one state copy, each handed to `emit` with its topic; `dropped` are
    /// the counts of records and audit entries dropped so far. The changes of faults and
    /// mode since the last copy come as audit messages.
    pub fn tick(
        &mut self,
        s: &Snapshot,
        dropped: (u64, u64),
        mut emit: impl FnMut(Topic, &[u8]),
    ) -> Result<(), RecordError> {
        let ns = self.unix_ns(s.t_s);
        let q = &s.q_rad[..s.dof];
        let transforms = FrameTransforms {
            transforms: self
                .links
                .transforms(q)
                .map(|(parent, child, t)| {
                    let p = pose(&t);
                    FrameTransform {
                        timestamp: Some(stamp(ns)),
                        parent_frame_id: parent.to_owned(),
                        child_frame_id: child.to_owned(),
                        translation: p.position,
                        rotation: p.orientation,
                    }
                })
                .collect(),
        };
        self.protobuf(&transforms, Topic::Transforms, &mut emit)?;
        let tool = self.links.base_from_tool(q);
        let tool_pose = PoseInFrame {
            timestamp: Some(stamp(ns)),
            frame_id: self.links.base_frame.clone(),
            pose: Some(pose(&tool)),
        };
        self.protobuf(&tool_pose, Topic::ToolPose, &mut emit)?;
        self.protobuf(
            &force_arrow(s, &self.links.base_frame, ns),
            Topic::Force,
            &mut emit,
        )?;
        let state = StateMessage {
            t_s: s.t_s,
            tick: s.tick,
            mode: s.mode,
            q_rad: q,
            q_command_rad: &s.q_command_rad[..s.dof],
            position_m: s.position_m,
            reference_m: s.reference_m,
            velocity_m_per_s: s.velocity_m_per_s,
            force_n: s.force_n,
            force_raw_n: s.force_raw_n,
            virtual_force_n: s.virtual_force_n,
            sensor_force_n: s.sensor_force_n,
            sensor_torque_nm: s.sensor_torque_nm,
            w: s.w,
            faults: s.faults,
            bound: dragteach_protocol::bound_names(&s.bound),
            optimizing: s.optimizing,
            sliding: s.sliding,
        };
        self.json(&state, Topic::State, &mut emit)?;
        if s.t_s >= self.next_loop_s {
            self.next_loop_s = s.t_s + 0.1;
            let figures = LoopMessage {
                t_s: s.t_s,
                loop_stats: s.loop_stats,
                sensor_rate_hz: s.sensor_rate_hz,
                sensor_samples: s.sensor_samples,
                sensor_errors: s.sensor_errors,
                sensor_fault: s.sensor_fault.map(|f| f.name()),
                records_dropped: dropped.0,
                audit_dropped: dropped.1,
            };
            self.json(&figures, Topic::Loop, &mut emit)?;
        }
        for entry in self.changes(s) {
            emit(Topic::Audit, &Self::audit(&entry));
        }
        Ok(())
    }

    /// The faults raised or cleared and the mode entered since the last copy.
    fn changes(&mut self, s: &Snapshot) -> Vec<AuditEntry> {
        let sensor = s.sensor_fault.map(|f| f.name());
        let now = (s.faults, s.mode, sensor);
        let before = self.last.replace(now);
        let (was_faults, was_mode) = match before {
            Some((f, m, _)) => (f, Some(m)),
            None => (StateFaults::default(), None),
        };
        let mut out = Vec::new();
        let (was, is) = (fault_flags(&was_faults), fault_flags(&s.faults));
        for (k, (name, cause)) in FAULT_CAUSES.iter().enumerate() {
            if was[k] != is[k] {
                let why = match (*name, sensor) {
                    ("sensor", Some(f)) => format!("{cause}: {f}"),
                    _ => (*cause).to_owned(),
                };
                out.push(AuditEntry {
                    t_s: s.t_s,
                    kind: AuditKind::Fault,
                    client: None,
                    what: (*name).to_owned(),
                    accepted: None,
                    why: Some(if is[k] {
                        why
                    } else {
                        format!("cleared ({why})")
                    }),
                    detail: Some(serde_json::json!({ "active": is[k] })),
                });
            }
        }
        if was_mode != Some(s.mode) {
            out.push(AuditEntry {
                t_s: s.t_s,
                kind: AuditKind::Mode,
                client: None,
                what: serde_json::to_value(s.mode)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_owned))
                    .unwrap_or_default(),
                accepted: None,
                why: None,
                detail: None,
            });
        }
        out
    }

    fn protobuf<T: Encode>(
        &mut self,
        message: &T,
        topic: Topic,
        emit: &mut impl FnMut(Topic, &[u8]),
    ) -> Result<(), RecordError> {
        self.buf.clear();
        message
            .encode(&mut self.buf)
            .map_err(|e| RecordError::Encode {
                topic: TOPICS[topic as usize],
                why: e.to_string(),
            })?;
        emit(topic, &self.buf);
        Ok(())
    }

    fn json<T: Serialize>(
        &mut self,
        message: &T,
        topic: Topic,
        emit: &mut impl FnMut(Topic, &[u8]),
    ) -> Result<(), RecordError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, message).map_err(|e| RecordError::Encode {
            topic: TOPICS[topic as usize],
            why: e.to_string(),
        })?;
        emit(topic, &self.buf);
        Ok(())
    }
}

/// The force acted on as an arrow from the tool point, 1 cm a newton, in the base frame.
fn force_arrow(s: &Snapshot, base_frame: &str, ns: u64) -> SceneUpdate {
    let f = V3::new(s.force_n[0], s.force_n[1], s.force_n[2]);
    let magnitude = f.norm();
    let turn = if magnitude > 1e-9 {
        UnitQuaternion::rotation_between(&V3::x(), &(f / magnitude))
            .unwrap_or_else(|| UnitQuaternion::from_scaled_axis(V3::z() * std::f64::consts::PI))
    } else {
        UnitQuaternion::identity()
    };
    let p = s.position_m;
    let at = Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), turn);
    let length_m = 0.01 * magnitude;
    let arrows = if magnitude > 1e-9 {
        vec![ArrowPrimitive {
            pose: Some(pose(&at)),
            shaft_length: length_m * 0.8,
            shaft_diameter: 0.008,
            head_length: length_m * 0.2,
            head_diameter: 0.02,
            color: Some(Color {
                r: 0.95,
                g: 0.45,
                b: 0.1,
                a: 1.0,
            }),
        }]
    } else {
        Vec::new()
    };
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(stamp(ns)),
            frame_id: base_frame.to_owned(),
            id: "force".to_owned(),
            arrows,
            ..SceneEntity::default()
        }],
    }
}
