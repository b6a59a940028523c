//! The one type the page's scripts use: [`WebHandle`].

use std::collections::VecDeque;

use dragteach_core::{AdmittanceParams, Preset, Robot, SafetyConfig};
use dragteach_protocol::{ClientMessage, Params, Safety};
use dragteach_render::{
    HandleState, RenderError, RobotMeshes, Scene, SurfaceRenderer, add_zones, scene_for_robot_with,
};
use glam::Vec3;
use tsify::{Ts, Tsify};
use wasm_bindgen::prelude::*;
use web_sys::HtmlCanvasElement;

use crate::bridge_link::{BridgeLink, Received, ReceivedKind};
use crate::commands::{ArmCommands, CommandError, RunControl};
use crate::drag::SpringParams;
use crate::panel::Panel;
use crate::program_view::{ProgramView, program_drawing};
use crate::robot_choice::RobotChoices;
use crate::self_motion::SelfMotion;
use crate::session::{SegmentSettings, Session};
use crate::state::State;
use crate::view::View;

/// End-effector positions kept for the drawn trail (one per frame: about 2 s at 60 fps).
const TRAIL_LEN: usize = 120;

/// The page's handle on the simulation and the 3D view.
///
/// Created with [`WebHandle::start`] on a canvas; the page calls [`WebHandle::frame`] every
/// animation frame with `performance.now()`, which runs as many control ticks (of the
/// parameters' `period_s`, 1 ms by default) as the wall time requires (at most 100 ms of
/// them) and draws (or skips drawing when the page says so). Pointer events go to the
/// `pointer_*` methods.
#[wasm_bindgen]
pub struct WebHandle {
    session: Session,
    view: View,
    canvas: HtmlCanvasElement,
    gpu: SurfaceRenderer,
    trail_m: VecDeque<Vec3>,
    last_frame_ms: Option<f64>,
    tick_us: f64,
    link: Option<BridgeLink>,
    /// How long the last check of the program took here, ms.
    plan_ms: Option<f64>,
    /// The program's ghosts and tool path, drawn for the revision they were made of.
    program_drawing: Option<(
        u32,
        Vec<dragteach_render::Ghost>,
        Vec<dragteach_render::ToolPath>,
    )>,
    /// The plan's pose at a time the timeline was scrubbed to, drawn as a ghost.
    preview_s: Option<f64>,
    /// Faint ghosts along the self-motion shown in the panel.
    self_motion_ghosts: Vec<dragteach_render::Ghost>,
    /// The mesh files of the robot shown that have been read.
    meshes: RobotMeshes,
}

fn js_err(e: impl std::fmt::Display) -> JsError {
    JsError::new(&e.to_string())
}

fn to_js<T: serde::Serialize>(value: &T) -> Result<JsValue, JsError> {
    value
        .serialize(&serde_wasm_bindgen::Serializer::json_compatible())
        .map_err(js_err)
}

/// `value` for the page, typed in the module's declarations by its Rust type.
fn to_ts<T: serde::Serialize + Tsify>(value: &T) -> Result<Ts<T>, JsError> {
    to_js(value).map(Ts::new_unchecked)
}

/// Reads a parameter object from the page, refusing fields `T` does not have by name
/// (serde-wasm-bindgen reads only the fields it knows and would ignore a misspelt one).
fn from_js<T>(value: JsValue) -> Result<T, JsError>
where
    T: serde::de::DeserializeOwned + serde::Serialize + Default,
{
    let known = serde_json::to_value(T::default()).map_err(js_err)?;
    if let Some(known) = known.as_object() {
        let object: &js_sys::Object = value
            .dyn_ref()
            .ok_or_else(|| JsError::new("parameters must be an object"))?;
        for key in js_sys::Object::keys(object).iter() {
            let key = key.as_string().unwrap_or_default();
            if !known.contains_key(&key) {
                return Err(JsError::new(&format!("unknown parameter {key:?}")));
            }
        }
    }
    serde_wasm_bindgen::from_value(value).map_err(js_err)
}

/// A panic aborts the module (the "web" profile has panic = "abort") and the page would only
/// see "unreachable": keep the panic's own message where the page shows errors from, and in
/// the console.
fn install_panic_message() {
    std::panic::set_hook(Box::new(|info| {
        let message = format!("internal error: {info}");
        web_sys::console::error_1(&JsValue::from_str(&message));
        if let Some(window) = web_sys::window() {
            let _ = js_sys::Reflect::set(
                &window,
                &JsValue::from_str("dragteachPanic"),
                &JsValue::from_str(&message),
            );
        }
    }));
}

fn now_ms() -> f64 {
    web_sys::window()
        .and_then(|w| w.performance())
        .map_or_else(js_sys::Date::now, |p| p.now())
}

#[wasm_bindgen]
impl WebHandle {
    /// Starts on `canvas`: WebGPU where the browser has it, else WebGL2. Rejects with a
    /// message saying what is missing when neither works.
    pub async fn start(canvas: HtmlCanvasElement) -> Result<WebHandle, JsError> {
        install_panic_message();
        let robot = Robot::paper_arm();
        let camera = dragteach_render::camera_for_robot(&robot);
        let session = Session::new(robot, AdmittanceParams::default()).map_err(js_err)?;
        let width_css = canvas.client_width().max(1) as f32;
        let height_css = canvas.client_height().max(1) as f32;
        let view = View::new(camera, width_css, height_css);
        let gpu = open_canvas(&canvas).await?;
        Ok(WebHandle {
            session,
            view,
            canvas,
            gpu,
            trail_m: VecDeque::with_capacity(TRAIL_LEN),
            last_frame_ms: None,
            tick_us: 0.0,
            link: None,
            plan_ms: None,
            program_drawing: None,
            preview_s: None,
            self_motion_ghosts: Vec::new(),
            meshes: RobotMeshes::default(),
        })
    }

    /// The graphics backend in use ("WebGPU" or "WebGL2") and the adapter's name.
    pub fn backend(&self) -> String {
        self.gpu.description().to_string()
    }

    /// One animation frame at `now_ms` (`performance.now()`): runs the ticks due, keeps the
    /// bridge's link alive, then draws when `draw` is true (a page whose renderer is slow
    /// skips drawing some frames, never the rest). Returns the number of ticks run.
    pub fn frame(&mut self, now_ms_: f64, draw: bool) -> u32 {
        let elapsed_s = match self.last_frame_ms {
            Some(last) if now_ms_.is_finite() => (now_ms_ - last) / 1000.0,
            _ => 0.0,
        };
        if now_ms_.is_finite() {
            self.last_frame_ms = Some(now_ms_);
        }
        let t0 = now_ms();
        let n = self.session.advance(elapsed_s);
        if n > 0 {
            let per_tick = (now_ms() - t0) * 1000.0 / f64::from(n);
            self.tick_us = if self.tick_us == 0.0 {
                per_tick
            } else {
                0.95 * self.tick_us + 0.05 * per_tick
            };
        }
        if let Some(link) = &mut self.link
            && self.session.remote().is_some()
        {
            link.frame_with_torque(
                now_ms(),
                self.session.hand_force_n().to_array(),
                self.session.hand_torque_n_m().to_array(),
            );
        }
        if self.trail_m.len() == TRAIL_LEN {
            self.trail_m.pop_front();
        }
        self.trail_m.push_back(self.session.ee_m());
        if draw {
            let scene = self.scene();
            let (w, h) = (self.canvas.width(), self.canvas.height());
            self.gpu.draw(&scene, &self.view.camera, w, h);
        }
        n
    }

    /// The mean wall time per control tick over recent frames, microseconds (includes the
    /// simulated arm and the spring).
    pub fn tick_us(&self) -> f64 {
        self.tick_us
    }

    /// The canvas's CSS size changed; the page also sets its backing size.
    pub fn resize(&mut self, width_css: f32, height_css: f32) {
        self.view.set_size(width_css, height_css);
    }

    /// A pointer press at CSS pixels on the canvas. Returns true when it grabbed the end
    /// effector (the page then captures the pointer).
    pub fn pointer_down(&mut self, x: f32, y: f32, button: i16, shift: bool) -> bool {
        self.view
            .pointer_down(&mut self.session, x, y, button, shift)
    }

    /// The pointer moved.
    pub fn pointer_move(&mut self, x: f32, y: f32, shift: bool) {
        self.view.pointer_move(&mut self.session, x, y, shift);
    }

    /// The press ended or was cancelled.
    pub fn pointer_up(&mut self) {
        self.view.pointer_up(&mut self.session);
    }

    /// A wheel turn (`deltaY` in pixels).
    pub fn wheel(&mut self, delta_px: f32) {
        self.view.wheel(&mut self.session, delta_px);
    }

    /// A two-finger pinch by `factor` (above 1: fingers apart).
    pub fn pinch(&mut self, factor: f32) {
        self.view.pinch(factor);
    }

    /// The controller parameters in force (the protocol's `Params`, as a bridge sends them;
    /// every field present).
    #[wasm_bindgen(unchecked_return_type = "Required<Params>")]
    pub fn params(&self) -> Result<JsValue, JsError> {
        to_js(&Params::from(self.session.controller().params()))
    }

    /// The parameters of a named preset ("default" or "paper"; every field present).
    #[wasm_bindgen(unchecked_return_type = "Required<Params>")]
    pub fn preset(name: &str) -> Result<JsValue, JsError> {
        let preset = Preset::from_name(name)
            .ok_or_else(|| JsError::new(&format!("unknown preset {name:?}")))?;
        to_js(&Params::from(preset.params()))
    }

    /// Replaces the controller parameters (missing fields take their defaults; unknown
    /// ones are refused). The controller blends them in; refused as a whole when invalid or
    /// past a ceiling or floor of the safety configuration (the error names the field and
    /// the bound). Following a bridge, a set refused here is not sent.
    pub fn set_params(&mut self, params: Ts<Params>) -> Result<(), JsError> {
        let params: AdmittanceParams = from_js::<Params>(params.js_value())?.into();
        params.validate().map_err(js_err)?;
        self.session
            .controller()
            .safety()
            .check(&params)
            .map_err(js_err)?;
        self.commands().set_params(params).map_err(js_err)
    }

    /// The range of every continuous parameter (`{name, min, max, ceiling, floor}`, in the
    /// core's order): the core's ranges narrowed by the ceilings and floors of the safety
    /// configuration in force (the default one, or the bridge's). The page's sliders stop
    /// there.
    #[wasm_bindgen(unchecked_return_type = "ParamRange[]")]
    pub fn param_ranges(&self) -> Result<JsValue, JsError> {
        to_js(&crate::limits::param_ranges(
            self.session.controller().safety(),
        ))
    }

    /// The safety configuration in force (ceilings, floors, zones), as its JSON form (the
    /// protocol's `Safety`, every field present).
    #[wasm_bindgen(unchecked_return_type = "Required<Safety>")]
    pub fn safety(&self) -> Result<JsValue, JsError> {
        to_js(&Safety::from(self.session.controller().safety()))
    }

    /// The robots the page offers (the shipped arms, the paper's first) and the one shown.
    pub fn robots(&self) -> Result<Ts<RobotChoices>, JsError> {
        to_ts(&RobotChoices {
            shipped: crate::robot_choice::choices(),
            shown: self.session.robot().name().to_owned(),
        })
    }

    /// Makes the page's simulated arm the shipped robot of this file name (see
    /// [`WebHandle::robots`]), at its home; returns its name.
    pub fn choose_robot(&mut self, file: &str) -> Result<String, JsError> {
        self.not_following_a_bridge()?;
        let robot = crate::robot_choice::shipped(file).map_err(js_err)?;
        self.adopt_local_robot(robot)
    }

    /// Makes the page's simulated arm the robot a description describes (URDF, or D-H JSON),
    /// at its home; returns its name. A description that is not a robot is refused with the
    /// reason (naming the element) and the arm, its program and its recordings stay.
    pub fn load_robot(&mut self, text: &str) -> Result<String, JsError> {
        self.not_following_a_bridge()?;
        let robot = crate::robot_choice::from_text(text).map_err(js_err)?;
        self.adopt_local_robot(robot)
    }

    /// The mesh files the robot shown names that the page has not read (none for a robot
    /// without meshes). Until one is read, its link is drawn as links.
    pub fn meshes_missing(&self) -> Vec<String> {
        self.meshes.missing(self.session.robot())
    }

    /// Where to look for a mesh file a description names, relative to the description's
    /// address, nearest first (ROS's `package://` paths included).
    pub fn mesh_places(filename: &str) -> Vec<String> {
        RobotMeshes::places(filename)
    }

    /// Reads a mesh file the robot shown names (binary or ASCII STL, glTF `.glb`, or `.gltf`
    /// with its buffers embedded) from its bytes, and draws it from the next frame. A file
    /// that does not read is refused with the reason, naming it; the link stays as it was.
    pub fn add_mesh(&mut self, filename: &str, bytes: &[u8]) -> Result<(), JsError> {
        self.meshes.read(filename, bytes).map_err(js_err)?;
        // The ghosts were made without it.
        self.program_drawing = None;
        self.self_motion_ghosts.clear();
        Ok(())
    }

    /// What the page's panel offers under the safety configuration in force and for the
    /// robot shown: the sliders (parameter, label, unit, step, ends), the IK methods, the
    /// replay speeds, the joints' names. The page builds its controls and plots from it.
    pub fn panel(&self) -> Result<Ts<Panel>, JsError> {
        let s = &self.session;
        to_ts(&crate::panel::panel(s.robot(), s.controller().safety()))
    }

    /// Loads a safety configuration (JSON, as `dragteach serve --safety` reads) into the
    /// page's own simulation: zones, lower ceilings, higher floors. Nothing may be looser
    /// than the default configuration. The controller restarts at rest where the arm is;
    /// returns the parameters that were lowered (or raised) to fit. Refused while the page
    /// follows a bridge: the bridge's configuration is in force there.
    pub fn set_safety(&mut self, json: &str) -> Result<Vec<String>, JsError> {
        if self.session.remote().is_some() {
            return Err(js_err(CommandError::BridgeSafety));
        }
        let safety = SafetyConfig::from_json(json).map_err(js_err)?;
        crate::limits::no_looser_than(&safety, &SafetyConfig::default()).map_err(js_err)?;
        self.view.pointer_up(&mut self.session);
        let changed = self.commands().set_safety(safety).map_err(js_err)?;
        Ok(changed.into_iter().map(str::to_string).collect())
    }

    /// Where a world point (base frame, metres) is on the canvas, CSS pixels from its
    /// top-left corner; `undefined` behind the camera.
    pub fn screen_px(&self, x: f32, y: f32, z: f32) -> Option<Vec<f32>> {
        self.view
            .to_px(Vec3::new(x, y, z))
            .map(|p| p.to_array().to_vec())
    }

    /// Where the selected waypoint's elbow is (base frame, metres): press there and drag to
    /// slide it along the self-motion, the tool staying. `undefined` with no waypoint
    /// selected, or none whose elbow can move.
    pub fn selected_elbow_m(&mut self) -> Option<Vec<f64>> {
        self.session
            .selected_elbow_m()
            .map(|p| p.to_array().to_vec())
    }

    /// The drag spring's parameters (every field present).
    #[wasm_bindgen(unchecked_return_type = "Required<SpringParams>")]
    pub fn spring(&self) -> Result<JsValue, JsError> {
        to_js(self.session.spring())
    }

    /// Replaces the drag spring's parameters.
    pub fn set_spring(&mut self, spring: Ts<SpringParams>) -> Result<(), JsError> {
        let spring: SpringParams = from_js(spring.js_value())?;
        self.session.set_spring(spring).map_err(js_err)
    }

    /// Emergency stop (latched until [`WebHandle::reset`]). Following a bridge, the e-stop
    /// goes to the bridge; an error says when it could not be sent.
    pub fn estop(&mut self) -> Result<(), JsError> {
        self.view.pointer_up(&mut self.session);
        self.commands().estop().map_err(js_err)
    }

    /// Clears the e-stop and faults (the bridge's, when following one).
    pub fn reset(&mut self) -> Result<(), JsError> {
        self.view.pointer_up(&mut self.session);
        self.commands().reset().map_err(js_err)
    }

    /// Drives the simulated arm home: the controller's joint move, through its safety
    /// envelope. Refused while following a bridge.
    pub fn home(&mut self) -> Result<(), JsError> {
        self.view.pointer_up(&mut self.session);
        self.commands().home().map_err(js_err)
    }

    /// Everything the page shows, as a plain object (see the crate's `State`).
    pub fn state(&self) -> Result<Ts<State>, JsError> {
        to_ts(&State::of(&self.session, &self.view, self.link.as_ref()))
    }

    /// Starts recording (the bridge records too when following one; the page keeps its
    /// own copy of the path for saving).
    pub fn record_start(&mut self) -> Result<(), JsError> {
        self.commands().record_start().map_err(js_err)
    }

    /// Stops recording; returns the recording as JSON.
    pub fn record_stop(&mut self, name: String) -> Result<String, JsError> {
        self.commands().record_stop(name).map_err(js_err)
    }

    /// Makes a saved recording (JSON) the current one, after checking it.
    pub fn load_recording(&mut self, json: &str) -> Result<(), JsError> {
        self.session
            .load_recording(json)
            .map(|_| ())
            .map_err(js_err)
    }

    /// Trims the idle time off the current recording; returns it as JSON.
    pub fn trim_recording(&mut self) -> Result<String, JsError> {
        self.session
            .trim_recording()
            .map(|r| r.to_json())
            .map_err(js_err)
    }

    /// The current recording as JSON.
    pub fn recording_json(&self) -> Option<String> {
        self.session.recording().map(|r| r.to_json())
    }

    /// The current recording as an MCAP file: its samples, the robot's URDF and every link's
    /// transform at each sample, so that Foxglove shows the arm moving (stamped as if it
    /// ended now).
    pub fn recording_mcap(&self) -> Result<Vec<u8>, JsError> {
        let rec = self
            .session
            .recording()
            .ok_or_else(|| JsError::new("nothing recorded yet"))?;
        let start_ms = (js_sys::Date::now() - 1e3 * rec.duration_s()).max(0.0);
        rec.to_mcap(self.session.robot(), (start_ms * 1e6) as u64)
            .map_err(js_err)
    }

    /// Makes a saved MCAP recording the current one, after checking it; returns it as JSON
    /// (what the page keeps in its list).
    pub fn load_recording_mcap(&mut self, bytes: &[u8]) -> Result<String, JsError> {
        self.session
            .load_recording_mcap(bytes)
            .map(|r| r.to_json())
            .map_err(js_err)
    }

    /// Asks the bridge for its recording (any connected page may): it arrives as a
    /// `recording` from [`WebHandle::bridge_message`] and becomes the current one.
    pub fn bridge_get_recording(&mut self) -> Result<(), JsError> {
        let link = self
            .connected_link()
            .ok_or_else(|| JsError::new("not connected to a bridge"))?;
        link.get_recording().map_err(js_err)
    }

    /// Uploads the current recording to the bridge, whose replay then plays it (the bridge
    /// checks it against its robot, its limits and its zones, and says why it refuses one).
    pub fn bridge_upload_recording(&mut self) -> Result<(), JsError> {
        let rec = self
            .session
            .recording()
            .ok_or_else(|| JsError::new("no recording to upload: record or load one"))?
            .clone();
        let link = self
            .connected_link()
            .ok_or_else(|| JsError::new("not connected to a bridge"))?;
        link.upload_recording(&rec).map_err(js_err)
    }

    /// The current recording as CSV.
    pub fn recording_csv(&self) -> Option<String> {
        self.session.recording().map(|r| r.to_csv())
    }

    /// Replays the current recording at `speed` (0.25 to 2), looping or not.
    /// Following a bridge, the bridge replays its last recording.
    pub fn replay_start(&mut self, speed: f64, looping: bool) -> Result<(), JsError> {
        self.view.pointer_up(&mut self.session);
        self.commands().replay_start(speed, looping).map_err(js_err)
    }

    /// Changes the speed or looping of the replay in progress.
    pub fn replay_adjust(&mut self, speed: f64, looping: bool) -> Result<(), JsError> {
        self.commands()
            .replay_adjust(speed, looping)
            .map_err(js_err)
    }

    /// Stops the replay.
    pub fn replay_stop(&mut self) -> Result<(), JsError> {
        self.commands().replay_stop().map_err(js_err)
    }

    /// A WebSocket to the bridge at `url` (shown without its token) is opening: the page's
    /// script owns the socket and passes what it receives to [`WebHandle::bridge_message`].
    pub fn bridge_connect(&mut self, url: &str) {
        self.link = Some(BridgeLink::new(url));
    }

    /// One text frame from the bridge. The first (`hello`) makes the page's arm the
    /// bridge's robot; every `state` moves it; `params` (a change by any client) become the
    /// page's; a `recording` becomes the current recording. Returns what the frame was
    /// (`hello`, `state`, `control`, `error`, `params`, `recording`, `pong`, `ignored`). A frame the page cannot read is
    /// refused with an error and changes nothing.
    pub fn bridge_message(&mut self, text: &str) -> Result<Ts<ReceivedKind>, JsError> {
        let link = self
            .link
            .as_mut()
            .ok_or_else(|| JsError::new("no bridge link is open"))?;
        let received = link.receive(text, now_ms()).map_err(js_err)?;
        let kind = received.kind();
        match received {
            Received::Hello => {
                if let Some(hello) = link.hello() {
                    let robot = hello.build_robot().map_err(js_err)?;
                    let params = AdmittanceParams::from(&hello.params);
                    // A bridge that predates safety configurations has today's defaults.
                    let safety = match hello.safety.clone() {
                        Some(safety) => SafetyConfig::try_from(safety).map_err(js_err)?,
                        None => SafetyConfig::default(),
                    };
                    self.adopt_robot(robot, params, safety)?;
                }
            }
            Received::State(state) => self.session.follow_remote(*state),
            Received::Recording(rec) => {
                self.session.adopt_recording(*rec).map_err(js_err)?;
            }
            Received::ProgramRefused { message, issues } => {
                self.session.program_refused_by_bridge(&message, &issues);
            }
            Received::Params => {
                if let Some(params) = link.params() {
                    self.session.set_params(params.into()).map_err(js_err)?;
                }
            }
            _ => {}
        }
        to_ts(&kind)
    }

    /// The bridge's socket closed for `reason`. The page keeps showing the bridge's arm as
    /// it was last seen (its script reconnects) until [`WebHandle::bridge_disconnect`].
    pub fn bridge_closed(&mut self, reason: &str) {
        self.view.pointer_up(&mut self.session);
        if let Some(link) = &mut self.link {
            link.closed(reason);
        }
    }

    /// Leaves the bridge: the local simulation takes over where the bridge's arm was.
    pub fn bridge_disconnect(&mut self) {
        self.view.pointer_up(&mut self.session);
        self.link = None;
        self.session.leave_remote();
    }

    /// Messages for the bridge queued since the last call, oldest first; the page's script
    /// sends them on the socket.
    pub fn bridge_outbox(&mut self) -> Vec<String> {
        self.link
            .as_mut()
            .map(BridgeLink::take_outbox)
            .unwrap_or_default()
    }

    /// Asks the bridge for control (when nobody controls) or gives it up.
    pub fn bridge_control(&mut self, take: bool) -> Result<(), JsError> {
        let link = self
            .connected_link()
            .ok_or_else(|| JsError::new("not connected to a bridge"))?;
        let message = if take {
            ClientMessage::RequestControl {}
        } else {
            ClientMessage::ReleaseControl {}
        };
        link.command(&message).map_err(js_err)
    }

    /// Zeroes the bridge's force sensor.
    pub fn bridge_tare(&mut self) -> Result<(), JsError> {
        let link = self
            .connected_link()
            .ok_or_else(|| JsError::new("not connected to a bridge"))?;
        link.command(&ClientMessage::Tare {}).map_err(js_err)
    }

    /// Starts the bridge's guided payload calibration: the bridge moves its arm through a
    /// few poses, fits the tool's weight and takes it off the sensor from then on; progress
    /// and the fit's residual are in `state().link.payload`.
    pub fn bridge_calibrate_payload(&mut self) -> Result<(), JsError> {
        let link = self
            .connected_link()
            .ok_or_else(|| JsError::new("not connected to a bridge"))?;
        link.command(&ClientMessage::CalibratePayload {})
            .map_err(js_err)
    }

    /// The robot shown as URDF with dragteach's elements, as `dragteach urdf` writes it;
    /// following a bridge, with the payload the bridge takes off its sensor (a fitted one
    /// included), so that the fit is kept with the robot: `serve --robot FILE` and the page
    /// read it back.
    pub fn robot_urdf(&self) -> Result<String, JsError> {
        let robot = self.session.robot().clone();
        let active = self
            .link
            .as_ref()
            .and_then(|l| l.status().payload)
            .and_then(|p| p.active);
        let robot = match active {
            Some(p) => robot.with_payload(Some(p.into())).map_err(js_err)?,
            None => robot,
        };
        Ok(robot.to_urdf())
    }

    /// Adds the arm's pose as it is shown (the joints as taught) as a waypoint after the
    /// selected one, and selects it; returns its index.
    pub fn add_waypoint(&mut self) -> Result<u32, JsError> {
        let k = self.session.add_waypoint().map_err(js_err)?;
        Ok(u32::try_from(k).unwrap_or(u32::MAX))
    }

    /// The program as the panel lists it, with the last check's outcome and issues.
    pub fn program(&self) -> Result<Ts<ProgramView>, JsError> {
        let s = &self.session;
        to_ts(&ProgramView::of(s.robot(), s.program(), self.plan_ms))
    }

    /// What the program's run did against its clock (the hand force, the tool's speed, W):
    /// the run in progress, or the last one, for the timeline beside the plan.
    pub fn program_trace(&self) -> Result<Ts<crate::session::ProgramTrace>, JsError> {
        to_ts(&crate::session::ProgramTrace {
            points: self.session.run_trace().to_vec(),
        })
    }

    /// How the command stream of the last program run on the page's arm kept the limits,
    /// judged tick by tick as it left the controller (joint speed, acceleration and jerk
    /// against their limits, every watched point against the speed cap, the limits and the
    /// zones); `undefined` before a run, and while the page follows a bridge.
    pub fn program_stream(&self) -> Result<Option<Ts<crate::session::StreamFigures>>, JsError> {
        self.session.run_stream().map(|f| to_ts(&f)).transpose()
    }

    /// Selects a waypoint (`undefined`: none).
    pub fn program_select(&mut self, index: Option<u32>) -> Result<(), JsError> {
        let e = self.session.program_mut();
        e.select(index.map(|i| i as usize)).map_err(js_err)
    }

    /// Deletes a waypoint.
    pub fn program_remove(&mut self, index: u32) -> Result<(), JsError> {
        let e = self.session.program_mut();
        e.remove(index as usize).map_err(js_err)
    }

    /// Copies a waypoint to just after itself.
    pub fn program_duplicate(&mut self, index: u32) -> Result<(), JsError> {
        let e = self.session.program_mut();
        e.duplicate(index as usize).map(|_| ()).map_err(js_err)
    }

    /// Moves a waypoint from one place in the list to another.
    pub fn program_reorder(&mut self, from: u32, to: u32) -> Result<(), JsError> {
        let e = self.session.program_mut();
        e.reorder(from as usize, to as usize).map_err(js_err)
    }

    /// Renames a waypoint.
    pub fn program_rename(&mut self, index: u32, name: String) -> Result<(), JsError> {
        let e = self.session.program_mut();
        e.rename(index as usize, name).map_err(js_err)
    }

    /// Sets the segment arriving at a waypoint: motion, speed, blend radius, dwell (each
    /// checked; a value out of range or not finite is refused and nothing changes).
    pub fn program_set_segment(
        &mut self,
        index: u32,
        settings: Ts<SegmentSettings>,
    ) -> Result<(), JsError> {
        let settings: SegmentSettings = from_js(settings.js_value())?;
        let e = self.session.program_mut();
        e.set_settings(index as usize, settings).map_err(js_err)
    }

    /// Empties the program.
    pub fn program_clear(&mut self) {
        self.session.program_mut().clear();
    }

    /// Checks and times the program against the robot, the parameters in force and the
    /// safety configuration (timing how long it takes here); returns the program's view,
    /// with every issue when it is refused.
    pub fn program_check(&mut self) -> Result<Ts<ProgramView>, JsError> {
        let t0 = now_ms();
        self.session.check_program();
        self.plan_ms = Some(now_ms() - t0);
        self.program()
    }

    /// The program as JSON (docs/teach.md).
    pub fn program_json(&self) -> String {
        self.session.program().program().to_json()
    }

    /// The program as CSV, one row a waypoint.
    pub fn program_csv(&self) -> String {
        let dof = self.session.robot().dof();
        self.session.program().program().to_csv(dof)
    }

    /// The checked program's motion as a ROS `trajectory_msgs/JointTrajectory` in JSON
    /// (checks the program first; refused with every issue).
    pub fn program_joint_trajectory(&mut self) -> Result<String, JsError> {
        self.session.check_program();
        let names =
            crate::panel::panel(self.session.robot(), self.session.controller().safety()).joints;
        match self.session.program().plan() {
            Some(plan) => Ok(dragteach_teach::JointTrajectory::of(plan, &names).to_json()),
            None => Err(JsError::new(
                "the program did not pass its check: see its issues",
            )),
        }
    }

    /// Replaces the program by a saved one (JSON). A file that cannot be read, or one for a
    /// robot of other joints, is refused with the reason and the program stays as it was.
    pub fn program_load(&mut self, json: &str) -> Result<(), JsError> {
        let dof = self.session.robot().dof();
        let e = self.session.program_mut();
        e.load_json(json, dof).map_err(js_err)
    }

    /// Checks the program and runs it on the arm shown at `speed_override` (0.1 to 1): a
    /// soft approach, then the plan, through the controller's envelope. Refused with every
    /// issue when the check fails. On a bridge the program is uploaded and run there once
    /// the bridge's own check took it; a refusal shows its reasons under their waypoints.
    pub fn program_run(&mut self, speed_override: f64) -> Result<(), JsError> {
        self.view.pointer_up(&mut self.session);
        self.preview_s = None;
        let t0 = now_ms();
        let result = self.commands().run_program(speed_override).map_err(js_err);
        self.plan_ms = Some(now_ms() - t0);
        result
    }

    /// Slows the run to rest on its path.
    pub fn program_pause(&mut self) -> Result<(), JsError> {
        self.commands()
            .control_run(RunControl::Pause)
            .map_err(js_err)
    }

    /// Resumes the run at its speed override.
    pub fn program_resume(&mut self) -> Result<(), JsError> {
        self.commands()
            .control_run(RunControl::Resume)
            .map_err(js_err)
    }

    /// Runs on to the next waypoint and pauses there.
    pub fn program_step(&mut self) -> Result<(), JsError> {
        self.commands()
            .control_run(RunControl::Step)
            .map_err(js_err)
    }

    /// Changes the run's speed override (0.1 to 1), jerk-limited.
    pub fn program_override(&mut self, speed_override: f64) -> Result<(), JsError> {
        self.commands()
            .control_run(RunControl::Override(speed_override))
            .map_err(js_err)
    }

    /// Ends the run where it is; guiding resumes.
    pub fn program_stop(&mut self) -> Result<(), JsError> {
        self.commands()
            .control_run(RunControl::Stop)
            .map_err(js_err)
    }

    /// Shows the checked program's pose at `t_s` on its clock as a ghost (the timeline
    /// scrubbed); `undefined` hides it.
    pub fn program_preview(&mut self, t_s: Option<f64>) {
        self.preview_s = t_s.filter(|t| t.is_finite());
    }

    /// W along the self-motion through a waypoint's configuration (`undefined`: the arm's as
    /// shown): the configurations that keep its tool point, by joint-space arc length, with
    /// the current one and the least W marked. Faint ghosts along it are drawn until
    /// [`WebHandle::self_motion_hide`].
    pub fn self_motion(&mut self, index: Option<u32>) -> Result<Ts<SelfMotion>, JsError> {
        let robot = self.session.robot();
        let q = match index {
            Some(i) => self
                .session
                .program()
                .joints(robot, i as usize)
                .ok_or_else(|| {
                    JsError::new("that waypoint has no joints yet: check the program")
                })?,
            None => *self.session.q(),
        };
        let m = crate::self_motion::self_motion(robot, &q);
        let every = (m.points.len() / 8).max(1);
        self.self_motion_ghosts = m
            .points
            .iter()
            .step_by(every)
            .filter_map(|p| robot.joints_from_slice(&p.q_rad).ok())
            .map(|q| dragteach_render::Ghost {
                arm: dragteach_render::arm_pose_with(robot, &q, &self.meshes),
                opacity: 0.08,
            })
            .collect();
        to_ts(&m)
    }

    /// Stops drawing the self-motion's ghosts.
    pub fn self_motion_hide(&mut self) {
        self.self_motion_ghosts.clear();
    }

    /// Gives a waypoint the configuration `q_rad` (one picked on its self-motion: the tool
    /// point follows the joints). Joints that are not finite or not this robot's are refused.
    pub fn program_set_joints(&mut self, index: u32, q_rad: Vec<f64>) -> Result<(), JsError> {
        let robot = self.session.robot().clone();
        let q = robot.joints_from_slice(&q_rad).map_err(js_err)?;
        let e = self.session.program_mut();
        e.set_joints(&robot, index as usize, &q).map_err(js_err)
    }

    /// Times checking and timing an `n`-waypoint program (`repeats` times) in this browser;
    /// the median, ms.
    pub fn bench_plan(n: u32, repeats: u32) -> Result<f64, JsError> {
        crate::bench::plan_median_ms(n as usize, repeats, now_ms).map_err(js_err)
    }

    /// Times about `n` controller ticks in this browser; returns the median microseconds
    /// per tick (see the crate's `bench` module).
    pub fn bench_controller(n: u32) -> Result<f64, JsError> {
        crate::bench::controller_tick_median_us(n, now_ms).map_err(js_err)
    }
}

impl WebHandle {
    /// The side that commands the arm shown (see [`crate::commands::side`]).
    fn commands(&mut self) -> Box<dyn ArmCommands + '_> {
        crate::commands::side(&mut self.session, self.link.as_mut())
    }

    /// The link while it is up.
    fn connected_link(&mut self) -> Option<&mut BridgeLink> {
        self.link.as_mut().filter(|l| l.is_connected())
    }

    /// Refuses a robot of the page's own while a bridge's arm is shown.
    fn not_following_a_bridge(&self) -> Result<(), JsError> {
        if self.link.is_some() {
            return Err(JsError::new(
                "the bridge's robot is shown: disconnect from the bridge to choose another",
            ));
        }
        Ok(())
    }

    /// The page's simulated arm becomes `robot` (a new controller, IK and envelope from its
    /// limits) under the parameters and safety configuration in force.
    fn adopt_local_robot(&mut self, robot: Robot) -> Result<String, JsError> {
        let name = robot.name().to_owned();
        let mut params = self.session.controller().params().clone();
        // The paper's geometric IK, chosen for its arm, becomes the default on an arm
        // without its structure (the panel does not offer it there).
        if !crate::panel::method_fits(&robot, params.ik_method.name()) {
            params.ik_method = AdmittanceParams::default().ik_method;
        }
        let safety = self.session.controller().safety().clone();
        self.adopt_robot(robot, params, safety)?;
        self.program_drawing = None;
        self.preview_s = None;
        self.self_motion_ghosts.clear();
        Ok(name)
    }

    /// Rebuilds the session for the bridge's robot, parameters and safety configuration
    /// (keeping the spring), and re-frames the camera when the robot changed.
    fn adopt_robot(
        &mut self,
        robot: Robot,
        mut params: AdmittanceParams,
        safety: SafetyConfig,
    ) -> Result<(), JsError> {
        let same_robot = crate::view::same_arm(self.session.robot(), &robot);
        let spring = *self.session.spring();
        if RobotMeshes::needed(self.session.robot()) != RobotMeshes::needed(&robot) {
            self.meshes = RobotMeshes::default();
        }
        if !same_robot {
            let (w, h) = self.view.size_px();
            self.view = View::new(dragteach_render::camera_for_robot(&robot), w, h);
        }
        // The bridge's parameters lie within its ceilings; fitting only guards the page's
        // copy against a bridge that says otherwise.
        safety.fit(&mut params);
        let mut session = Session::with_safety(robot, params, safety).map_err(js_err)?;
        session.set_spring(spring).map_err(js_err)?;
        self.session = session;
        self.trail_m.clear();
        Ok(())
    }

    fn scene(&mut self) -> Scene {
        let s = &self.session;
        let f = s.hand_force_n();
        let force = (f.length() > 1e-3).then(|| f.as_vec3());
        let mut scene = scene_for_robot_with(s.robot(), s.q(), force, &self.meshes);
        add_zones(&mut scene, s.controller().safety().zone_specs());
        if let Some(handle) = &mut scene.handle {
            handle.state = if s.grab().is_some() {
                HandleState::Grabbed
            } else if self.view.hover() {
                HandleState::Hover
            } else {
                HandleState::Idle
            };
        }
        if s.ring_shown()
            && let Some(handle) = &scene.handle
        {
            let held = s.hand().ring().is_some();
            scene.ring = Some(dragteach_render::RotationRing {
                centre_m: handle.position_m,
                axis: self.view.view_dir(),
                radius_m: s.hand().ring_radius_m(),
                state: if held {
                    HandleState::Grabbed
                } else if self.view.hover() {
                    HandleState::Hover
                } else {
                    HandleState::Idle
                },
            });
            if held && let Some(h) = &mut scene.handle {
                h.state = HandleState::Idle;
            }
        }
        let r = match s.remote() {
            Some(remote) => remote.reference_m,
            None => {
                let r = s.output().reference_m;
                [r.x, r.y, r.z]
            }
        };
        scene.target_m = Some(Vec3::from_array(r.map(|v| v as f32)));
        scene.trail_m = self.trail_m.iter().copied().collect();
        let revision = s.program().revision();
        if self
            .program_drawing
            .as_ref()
            .is_none_or(|d| d.0 != revision)
        {
            let (ghosts, path) = program_drawing(s.robot(), s.program(), &self.meshes);
            self.program_drawing = Some((revision, ghosts, path));
        }
        if let Some((_, ghosts, path)) = &self.program_drawing {
            scene.ghosts = ghosts.clone();
            scene.tool_path = path.clone();
        }
        scene.ghosts.extend(self.self_motion_ghosts.iter().cloned());
        if let (Some(t_s), Some(plan)) = (self.preview_s, s.program().plan()) {
            let t_s = t_s.clamp(0.0, plan.path.duration_s());
            let q = plan.path.state_at(t_s, &mut 0).q;
            scene.ghost = Some(dragteach_render::Ghost {
                arm: dragteach_render::arm_pose_with(s.robot(), &q, &self.meshes),
                opacity: 0.6,
            });
        }
        if let Some(rec) = s.recording() {
            scene.path_m = rec
                .samples
                .iter()
                .step_by(5)
                .map(|p| Vec3::from_array(p.position_m.map(|v| v as f32)))
                .collect();
        }
        scene
    }
}

/// Opens the renderer on the page's canvas: WebGPU where the browser has it, else WebGL2;
/// what is missing is said in the page's words.
async fn open_canvas(canvas: &HtmlCanvasElement) -> Result<SurfaceRenderer, JsError> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL;
    let instance = wgpu::util::new_instance_with_webgpu_detection(desc).await;
    let target = wgpu::SurfaceTarget::Canvas(canvas.clone());
    SurfaceRenderer::new(&instance, target, canvas.width(), canvas.height())
        .await
        .map_err(|e| {
            JsError::new(&match e {
                RenderError::Surface { reason } => format!(
                    "this browser offers neither WebGPU nor WebGL2 ({reason}); \
                     try a current Chrome, Edge or Firefox with hardware acceleration on"
                ),
                RenderError::NoAdapter { reason } => format!(
                    "no graphics adapter for WebGPU or WebGL2 ({reason}); \
                     check that hardware acceleration is enabled"
                ),
                RenderError::RequestDevice { source, .. } => {
                    format!("the graphics device failed to start: {source}")
                }
                RenderError::NoSurfaceFormat => "the canvas offers no colour format".to_string(),
                e => e.to_string(),
            })
        })
}
