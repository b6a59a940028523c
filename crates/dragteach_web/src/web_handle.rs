//! The one type the page's scripts use: [`WebHandle`].

use std::collections::VecDeque;

use dragteach_core::{AdmittanceParams, Preset, Robot};
use dragteach_render::{HandleState, Renderer, Scene, best_sample_count, scene_for_robot};
use glam::Vec3;
use wasm_bindgen::prelude::*;
use web_sys::HtmlCanvasElement;

use crate::drag::SpringParams;
use crate::session::Session;
use crate::state::State;
use crate::view::View;

/// End-effector positions kept for the drawn trail (one per frame: about 2 s at 60 fps).
const TRAIL_LEN: usize = 120;

/// The GPU side: surface, device and renderer.
struct Gpu {
    canvas: HtmlCanvasElement,
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    renderer: Renderer,
    backend: String,
}

/// The page's handle on the simulation and the 3D view.
///
/// Created with [`WebHandle::start`] on a canvas; the page calls [`WebHandle::frame`] every
/// animation frame with `performance.now()`, which runs as many 1 ms control ticks as the
/// wall time requires (at most 100) and draws. Pointer events go to the `pointer_*` methods.
#[wasm_bindgen]
pub struct WebHandle {
    session: Session,
    view: View,
    gpu: Gpu,
    trail_m: VecDeque<Vec3>,
    last_frame_ms: Option<f64>,
    tick_us: f64,
}

fn js_err(e: impl std::fmt::Display) -> JsError {
    JsError::new(&e.to_string())
}

fn to_js<T: serde::Serialize>(value: &T) -> Result<JsValue, JsError> {
    value
        .serialize(&serde_wasm_bindgen::Serializer::json_compatible())
        .map_err(js_err)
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
        let gpu = Gpu::new(canvas).await?;
        Ok(WebHandle {
            session,
            view,
            gpu,
            trail_m: VecDeque::with_capacity(TRAIL_LEN),
            last_frame_ms: None,
            tick_us: 0.0,
        })
    }

    /// The graphics backend in use ("WebGPU" or "WebGL2") and the adapter's name.
    pub fn backend(&self) -> String {
        self.gpu.backend.clone()
    }

    /// One animation frame at `now_ms` (`performance.now()`): runs the ticks due, then
    /// draws. Returns the number of ticks run.
    pub fn frame(&mut self, now_ms_: f64) -> u32 {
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
        if self.trail_m.len() == TRAIL_LEN {
            self.trail_m.pop_front();
        }
        self.trail_m.push_back(self.session.ee_m());
        let scene = self.scene();
        self.gpu.draw(&scene, &self.view);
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

    /// The controller parameters in force (an object with the core's field names).
    pub fn params(&self) -> Result<JsValue, JsError> {
        to_js(self.session.controller().params())
    }

    /// The parameters of a named preset ("default" or "paper").
    pub fn preset(name: &str) -> Result<JsValue, JsError> {
        let preset = Preset::from_name(name)
            .ok_or_else(|| JsError::new(&format!("unknown preset {name:?}")))?;
        to_js(&preset.params())
    }

    /// Replaces the controller parameters (missing fields take their defaults; unknown
    /// ones are refused). The controller blends them in; refused as a whole when invalid.
    pub fn set_params(&mut self, params: JsValue) -> Result<(), JsError> {
        let params: AdmittanceParams = from_js(params)?;
        self.session.set_params(params).map_err(js_err)
    }

    /// The drag spring's parameters.
    pub fn spring(&self) -> Result<JsValue, JsError> {
        to_js(self.session.spring())
    }

    /// Replaces the drag spring's parameters.
    pub fn set_spring(&mut self, spring: JsValue) -> Result<(), JsError> {
        let spring: SpringParams = from_js(spring)?;
        self.session.set_spring(spring).map_err(js_err)
    }

    /// Emergency stop (latched until [`WebHandle::reset`]).
    pub fn estop(&mut self) {
        self.view.pointer_up(&mut self.session);
        self.session.estop();
    }

    /// Clears the e-stop and faults.
    pub fn reset(&mut self) {
        self.view.pointer_up(&mut self.session);
        self.session.reset();
    }

    /// Puts the simulated arm at home.
    pub fn home(&mut self) {
        self.view.pointer_up(&mut self.session);
        self.session.home();
        self.trail_m.clear();
    }

    /// Everything the page shows, as a plain object (see the crate's `State`).
    pub fn state(&self) -> Result<JsValue, JsError> {
        to_js(&State::of(&self.session, &self.view))
    }

    /// Starts recording.
    pub fn record_start(&mut self) {
        self.session.record_start();
    }

    /// Stops recording; returns the recording as JSON.
    pub fn record_stop(&mut self, name: String) -> Result<String, JsError> {
        self.session
            .record_stop(name)
            .map(|r| r.to_json())
            .map_err(js_err)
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

    /// The current recording as CSV.
    pub fn recording_csv(&self) -> Option<String> {
        self.session.recording().map(|r| r.to_csv())
    }

    /// Replays the current recording at `speed` (0.25 to 2), looping or not.
    pub fn replay_start(&mut self, speed: f64, looping: bool) -> Result<(), JsError> {
        self.view.pointer_up(&mut self.session);
        self.session.replay_start(speed, looping).map_err(js_err)
    }

    /// Changes the speed or looping of the replay in progress.
    pub fn replay_adjust(&mut self, speed: f64, looping: bool) -> Result<(), JsError> {
        self.session.replay_adjust(speed, looping).map_err(js_err)
    }

    /// Stops the replay.
    pub fn replay_stop(&mut self) {
        self.session.stop_replay();
    }

    /// Times about `n` controller ticks in this browser; returns the median microseconds
    /// per tick (see the crate's `bench` module).
    pub fn bench_controller(n: u32) -> Result<f64, JsError> {
        crate::bench::controller_tick_median_us(n, now_ms).map_err(js_err)
    }
}

impl WebHandle {
    fn scene(&self) -> Scene {
        let s = &self.session;
        let f = s.hand_force_n();
        let force = (f.length() > 1e-3).then(|| f.as_vec3());
        let mut scene = scene_for_robot(s.robot(), s.q(), force);
        if let Some(handle) = &mut scene.handle {
            handle.state = if s.grab().is_some() {
                HandleState::Grabbed
            } else if self.view.hover() {
                HandleState::Hover
            } else {
                HandleState::Idle
            };
        }
        let r = s.output().reference_m;
        scene.target_m = Some(Vec3::new(r.x as f32, r.y as f32, r.z as f32));
        scene.trail_m = self.trail_m.iter().copied().collect();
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

impl Gpu {
    async fn new(canvas: HtmlCanvasElement) -> Result<Self, JsError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL;
        let instance = wgpu::util::new_instance_with_webgpu_detection(desc).await;
        let surface = instance
            .create_surface(wgpu::SurfaceTarget::Canvas(canvas.clone()))
            .map_err(|e| {
                JsError::new(&format!(
                    "this browser offers neither WebGPU nor WebGL2 ({e}); \
                     try a current Chrome, Edge or Firefox with hardware acceleration on"
                ))
            })?;
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::default(),
                force_fallback_adapter: false,
                compatible_surface: Some(&surface),
                ..Default::default()
            })
            .await
            .map_err(|e| {
                JsError::new(&format!(
                    "no graphics adapter for WebGPU or WebGL2 ({e}); \
                     check that hardware acceleration is enabled"
                ))
            })?;
        let info = adapter.get_info();
        let backend = match info.backend {
            wgpu::Backend::BrowserWebGpu => "WebGPU",
            wgpu::Backend::Gl => "WebGL2",
            _ => "other",
        };
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("dragteach web"),
                required_features: wgpu::Features::empty(),
                required_limits: wgpu::Limits::downlevel_webgl2_defaults()
                    .using_resolution(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|e| JsError::new(&format!("the graphics device failed to start: {e}")))?;
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(wgpu::TextureFormat::is_srgb)
            .or_else(|| caps.formats.first().copied())
            .ok_or_else(|| JsError::new("the canvas offers no colour format"))?;
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            width: canvas.width().max(1),
            height: canvas.height().max(1),
            present_mode: wgpu::PresentMode::Fifo,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: Default::default(),
        };
        surface.configure(&device, &config);
        // A software rasterizer (SwiftShader, llvmpipe) spends most of a frame on 4× MSAA:
        // draw single-sampled there, so the view keeps its frame rate.
        let software = info.device_type == wgpu::DeviceType::Cpu
            || ["SwiftShader", "llvmpipe"]
                .iter()
                .any(|name| info.name.contains(name));
        let sample_count = if software {
            1
        } else {
            best_sample_count(&adapter, format)
        };
        let renderer = Renderer::new(&device, format, sample_count);
        Ok(Self {
            canvas,
            surface,
            device,
            queue,
            config,
            renderer,
            backend: format!("{backend} ({}), {sample_count}× MSAA", info.name),
        })
    }

    fn draw(&mut self, scene: &Scene, view: &View) {
        let (w, h) = (self.canvas.width().max(1), self.canvas.height().max(1));
        if (w, h) != (self.config.width, self.config.height) {
            self.config.width = w;
            self.config.height = h;
            self.surface.configure(&self.device, &self.config);
        }
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.device, &self.config);
                return;
            }
            _ => return,
        };
        let target = frame
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        self.renderer
            .render(&self.device, &self.queue, &target, scene, &view.camera);
        self.queue.present(frame);
    }
}
