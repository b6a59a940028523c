//! `serve --zenoh`: the arm on a Zenoh network, under `dragteach/<robot name>/`, for other
//! machines and for ROS 2 tools (through zenoh-bridge-ros2dds, which maps the key
//! `dragteach/<name>/joint_states` to the topic `/dragteach/<name>/joint_states`):
//!
//! - `joint_states`: `sensor_msgs/msg/JointState` (CDR), the measured joints by the URDF's
//!   names, at the state rate;
//! - `wrench`: `geometry_msgs/msg/WrenchStamped` (CDR), at the state rate, in the base
//!   frame: the force the admittance acts on, and the torque given to the controller (the
//!   sensor's less the payload's; zero from a 3-axis sensor);
//! - `robot_description`: `std_msgs/msg/String` (CDR), the URDF, once a second (a subscriber
//!   that joins late has it within a second);
//! - `state`: the recording's state message (JSON), at the state rate;
//! - `audit`: the recording's audit entries (JSON), each as it happens.
//!
//! Fed by the recording thread like the Foxglove view ([`LiveSink`]), never by the loop;
//! every publisher drops a sample the network cannot take rather than wait.

use std::path::Path;

use ::zenoh::Wait;
use ::zenoh::bytes::Encoding;
use ::zenoh::pubsub::Publisher;
use ::zenoh::qos::CongestionControl;

use crate::Error;
use crate::record::LiveSink;
use crate::record::topics::{Encoder, Topic};
use crate::ros::{self, Header, JointState, StringMessage, Time, Vector3, Wrench, WrenchStamped};
use crate::serve::ZenohOptions;
use crate::serve::control_loop::Snapshot;

/// The robot's display name as a key chunk and a ROS 2 name: lower-case letters, digits and
/// single underscores, starting with a letter ("Universal Robots UR5e" → `universal_robots_ur5e`).
pub fn key_name(display: &str) -> String {
    let mut out = String::new();
    for c in display.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.is_empty() && !out.ends_with('_') {
            out.push('_');
        }
    }
    let out = out.trim_end_matches('_');
    match out.chars().next() {
        Some(c) if c.is_ascii_alphabetic() => out.to_owned(),
        Some(_) => format!("arm_{out}"),
        None => "arm".to_owned(),
    }
}

/// Reads the configuration and works out the name; a bad file or name is said here, before
/// anything starts.
pub(super) fn prepare(
    options: &ZenohOptions,
    robot_name: &str,
) -> Result<(::zenoh::Config, String), Error> {
    let name = match &options.name {
        Some(n) if key_name(n) == *n => n.clone(),
        Some(_) => {
            return Err(Error::BadOption {
                option: "--zenoh-name",
                rule: "be lower-case letters, digits and single underscores, starting with a \
                       letter (a Zenoh key chunk and a ROS 2 name)",
            });
        }
        None => key_name(robot_name),
    };
    let config = match &options.config {
        Some(path) => read_config(path)?,
        None => ::zenoh::Config::default(),
    };
    Ok((config, name))
}

fn read_config(path: &Path) -> Result<::zenoh::Config, Error> {
    // Zenoh's own reader names neither the file nor, for a missing one, the path.
    let text = std::fs::read_to_string(path).map_err(|e| Error::ZenohConfig {
        path: path.to_owned(),
        why: e.to_string(),
    })?;
    let config = ::zenoh::Config::from_json5(&text).map_err(|e| Error::ZenohConfig {
        path: path.to_owned(),
        why: e.to_string(),
    })?;
    Ok(config)
}

/// The publishers of one robot on an open session.
pub(crate) struct ZenohSink {
    // Declared before the session so that they are undeclared first.
    joint_states: Publisher<'static>,
    wrench: Publisher<'static>,
    robot_description: Publisher<'static>,
    state: Publisher<'static>,
    audit: Publisher<'static>,
    session: ::zenoh::Session,
    joint_names: Vec<String>,
    base_frame: String,
    description: Vec<u8>,
    period_s: f64,
    next_s: f64,
    failed: bool,
}

impl ZenohSink {
    /// Opens the session and declares the publishers under `dragteach/<name>/`; a state copy
    /// goes out every `period_s` of bridge time.
    pub(super) fn open(
        config: ::zenoh::Config,
        name: &str,
        encoder: &Encoder,
        period_s: f64,
    ) -> Result<Self, Error> {
        let zenoh_error = |e: ::zenoh::Error| Error::Zenoh { why: e.to_string() };
        let session = ::zenoh::open(config).wait().map_err(zenoh_error)?;
        let declare = |leaf: &str, encoding: Encoding| {
            session
                .declare_publisher(format!("dragteach/{name}/{leaf}"))
                .encoding(encoding)
                .congestion_control(CongestionControl::Drop)
                .wait()
                .map_err(zenoh_error)
        };
        let cdr = || Encoding::APPLICATION_CDR;
        let description = ros::encode(&StringMessage {
            data: encoder.urdf.clone(),
        })
        .map_err(|e| Error::Zenoh { why: e.to_string() })?;
        Ok(Self {
            joint_states: declare("joint_states", cdr())?,
            wrench: declare("wrench", cdr())?,
            robot_description: declare("robot_description", cdr())?,
            state: declare("state", Encoding::APPLICATION_JSON)?,
            audit: declare("audit", Encoding::APPLICATION_JSON)?,
            session,
            joint_names: encoder.links.joint_names.clone(),
            base_frame: encoder.links.base_frame.clone(),
            description,
            period_s,
            next_s: f64::NEG_INFINITY,
            failed: false,
        })
    }

    /// The session's id, as other peers see it.
    pub(super) fn id(&self) -> String {
        self.session.zid().to_string()
    }

    /// Sends `data`; a failure is said once on stderr (the network is no fault of the arm's).
    fn put(&mut self, which: fn(&Self) -> &Publisher<'static>, data: Vec<u8>) {
        if let Err(e) = which(self).put(data).wait()
            && !self.failed
        {
            self.failed = true;
            eprintln!("dragteach: Zenoh: publishing failed ({e}); going on");
        }
    }
}

impl LiveSink for ZenohSink {
    fn wants(&mut self, t_s: f64) -> bool {
        if t_s < self.next_s {
            return false;
        }
        // As the Foxglove view: the next one period on, or now if the copies came further
        // apart.
        self.next_s = (self.next_s + self.period_s).max(t_s);
        true
    }

    fn log(&mut self, topic: Topic, _log_time_ns: u64, data: &[u8]) {
        match topic {
            Topic::State => self.put(|s| &s.state, data.to_vec()),
            Topic::Audit => self.put(|s| &s.audit, data.to_vec()),
            _ => {}
        }
    }

    fn state(&mut self, snap: &Snapshot, log_time_ns: u64) {
        let stamp = Time::from_unix_ns(log_time_ns);
        let joints = JointState {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            name: self.joint_names.clone(),
            position: snap.q_rad[..snap.dof].to_vec(),
            velocity: Vec::new(),
            effort: Vec::new(),
        };
        let [x, y, z] = snap.force_n;
        let wrench = WrenchStamped {
            header: Header {
                stamp,
                frame_id: self.base_frame.clone(),
            },
            wrench: Wrench {
                force: Vector3 { x, y, z },
                torque: {
                    let [x, y, z] = snap.torque_raw_n_m;
                    Vector3 { x, y, z }
                },
            },
        };
        if let Ok(bytes) = ros::encode(&joints) {
            self.put(|s| &s.joint_states, bytes);
        }
        if let Ok(bytes) = ros::encode(&wrench) {
            self.put(|s| &s.wrench, bytes);
        }
    }

    fn refresh(&mut self, _log_time_ns: u64, _robot_description: &[u8]) {
        self.put(|s| &s.robot_description, self.description.clone());
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test fails loudly on a surprise

    use super::*;

    #[test]
    fn a_display_name_becomes_a_key_chunk_and_a_ros_name() {
        assert_eq!(key_name("Universal Robots UR5e"), "universal_robots_ur5e");
        assert_eq!(
            key_name("SCHUNK modular arm, joints 4 and 6 locked (4-DOF redundant)"),
            "schunk_modular_arm_joints_4_and_6_locked_4_dof_redundant"
        );
        assert_eq!(key_name("6-axis"), "arm_6_axis");
        assert_eq!(key_name(" -- "), "arm");
    }

    #[test]
    fn a_bad_name_or_config_file_is_said_clearly() {
        let bad_name = ZenohOptions {
            config: None,
            name: Some("Arm/1".into()),
        };
        let e = prepare(&bad_name, "x").err().unwrap().to_string();
        assert!(e.starts_with("--zenoh-name must be lower-case"), "{e}");

        let dir = std::env::temp_dir().join(format!("dragteach-zenoh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("bad.json5");
        std::fs::write(&file, "{ mode: \"peer\", listen: { endpoints: 7 } }").unwrap();
        let options = ZenohOptions {
            config: Some(file.clone()),
            name: None,
        };
        let e = prepare(&options, "x").err().unwrap().to_string();
        assert!(
            e.starts_with(&format!("the Zenoh configuration {}:", file.display())),
            "{e}"
        );
        let missing = ZenohOptions {
            config: Some(dir.join("missing.json5")),
            name: None,
        };
        let e = prepare(&missing, "x").err().unwrap().to_string();
        assert!(
            e.contains("missing.json5") && e.contains("No such file"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
