//! The projector window: a borderless full-screen window (winit + softbuffer) on a
//! chosen monitor, showing patterns pixel for pixel (grey replicated to RGB, no
//! scaling), each presented and confirmed before [`Projector::show`] returns.
//!
//! Threading: winit's event loop belongs to the thread that made it (the main thread
//! on macOS and Windows). [`WindowProjector`] does not hand that thread over to winit:
//! it drives the loop with `pump_app_events` from inside `open` and `show`, so the scan
//! loop itself runs on the thread that opened the window — the CLI's main thread. On
//! X11 the window may be opened from any thread (the tests open it from a test
//! thread). winit allows one event loop per process: open one projector per process.
//!
//! The monitor's current mode must be the projector's size; otherwise `open` refuses
//! (a pattern scaled by the window system is no longer pixel-exact), unless
//! [`WindowSpec::windowed`] asks for a plain window of the projector's size (debug).

use std::collections::VecDeque;
use std::num::NonZeroU32;
use std::rc::Rc;
use std::time::{Duration, Instant};

use lumetric::image::Image;
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::monitor::MonitorHandle;
use winit::platform::pump_events::{EventLoopExtPumpEvents, PumpStatus};
use winit::window::{Fullscreen, Window, WindowId};

use crate::devices::DisplayInfo;
use crate::{LiveError, PreviewKey, Projector};

/// How long `open` and `show` wait for the window system before giving up.
const WAIT: Duration = Duration::from_secs(5);

/// The preview window's largest side, px: a larger preview is shown shrunk by a whole factor.
pub const PREVIEW_MAX_PX: usize = 960;

/// The preview window's title (the keys it takes).
pub const PREVIEW_TITLE: &str = "lumetric calibration preview: Space/Enter accept, Backspace/R reject, Esc finish";

/// The operator's key for a key pressed in a window: Space/Enter accept, Backspace/R
/// reject, Escape/Q finish; `None` for any other.
#[must_use]
pub fn preview_key(key: &Key) -> Option<PreviewKey> {
    match key {
        Key::Named(NamedKey::Space | NamedKey::Enter) => Some(PreviewKey::Accept),
        Key::Named(NamedKey::Backspace) => Some(PreviewKey::Reject),
        Key::Named(NamedKey::Escape) => Some(PreviewKey::Finish),
        Key::Character(c) => match c.to_lowercase().as_str() {
            " " => Some(PreviewKey::Accept),
            "r" => Some(PreviewKey::Reject),
            "q" => Some(PreviewKey::Finish),
            _ => None,
        },
        _ => None,
    }
}

/// `rgb` (`w`×`h`, 3 bytes a pixel) as softbuffer's `0RGB` pixels, shrunk by the whole
/// factor that brings its larger side to at most [`PREVIEW_MAX_PX`] (every factor-th
/// pixel); returns the shown size.
#[must_use]
pub fn rgb_to_xrgb_fitted(rgb: &[u8], w: usize, h: usize, out: &mut Vec<u32>) -> (usize, usize) {
    let f = w.max(h).div_ceil(PREVIEW_MAX_PX).max(1);
    let (sw, sh) = (w.div_ceil(f), h.div_ceil(f));
    out.clear();
    for y in 0..sh {
        for x in 0..sw {
            let i = 3 * ((y * f) * w + x * f);
            let px =
                rgb.get(i..i + 3).map_or(0, |p| (u32::from(p[0]) << 16) | (u32::from(p[1]) << 8) | u32::from(p[2]));
            out.push(px);
        }
    }
    (sw, sh)
}

/// A window's softbuffer surface.
type WindowSurface = softbuffer::Surface<Rc<Window>, Rc<Window>>;

/// Opens the `what` window (`projector`, `preview`) of `attrs` with a `w`×`h` surface.
fn open_window(
    el: &ActiveEventLoop,
    attrs: winit::window::WindowAttributes,
    what: &str,
    (w, h): (u32, u32),
) -> Result<(Rc<Window>, WindowSurface), String> {
    let window = Rc::new(el.create_window(attrs).map_err(|e| format!("cannot open the {what} window: {e}"))?);
    let context = softbuffer::Context::new(Rc::clone(&window)).map_err(|e| format!("softbuffer: {e}"))?;
    let mut surface = softbuffer::Surface::new(&context, Rc::clone(&window)).map_err(|e| format!("softbuffer: {e}"))?;
    let (nw, nh) = (NonZeroU32::new(w).ok_or("zero width")?, NonZeroU32::new(h).ok_or("zero height")?);
    surface.resize(nw, nh).map_err(|e| format!("softbuffer: {e}"))?;
    Ok((window, surface))
}

/// The operator's preview window (calibration walk).
struct PreviewWindow {
    window: Rc<Window>,
    surface: WindowSurface,
    size: (u32, u32),
}

/// Which monitor, at which size, how.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MonitorChoice {
    /// The n-th monitor of `lumetric devices` (0 = the first).
    Index(usize),
    /// The monitor whose name contains this text (case-insensitive).
    Name(String),
}

impl MonitorChoice {
    /// `--display` as typed: a number is an index, anything else a name.
    #[must_use]
    pub fn parse(s: &str) -> Self {
        s.trim().parse().map_or_else(|_| MonitorChoice::Name(s.trim().to_string()), MonitorChoice::Index)
    }
}

/// What to open.
#[derive(Debug, Clone)]
pub struct WindowSpec {
    /// The monitor.
    pub monitor: MonitorChoice,
    /// The projector's `(width, height)`: the patterns' size and the mode expected.
    pub size: (u32, u32),
    /// Wait after each pattern is confirmed, before the camera is triggered.
    pub settle: Duration,
    /// A plain decorated window instead of full screen, with no mode check (debug only).
    pub windowed: bool,
}

struct App {
    spec: WindowSpec,
    window: Option<Rc<Window>>,
    surface: Option<WindowSurface>,
    monitor_name: String,
    monitors: Vec<DisplayInfo>,
    frame: Vec<u32>,
    requested: u64,
    presented: u64,
    error: Option<String>,
    list_only: bool,
    preview: Option<PreviewWindow>,
    preview_frame: Vec<u32>,
    preview_size: (u32, u32),
    preview_requested: u64,
    preview_presented: u64,
    keys: VecDeque<PreviewKey>,
}

fn info(index: usize, m: &MonitorHandle) -> DisplayInfo {
    let s = m.size();
    let p = m.position();
    DisplayInfo { index, name: m.name().unwrap_or_default(), size_px: [s.width, s.height], position_px: [p.x, p.y] }
}

impl App {
    fn choose(&self, el: &ActiveEventLoop) -> Result<(MonitorHandle, DisplayInfo), String> {
        let all: Vec<MonitorHandle> = el.available_monitors().collect();
        let names =
            || all.iter().enumerate().map(|(i, m)| format!("{i} {}", m.name().unwrap_or_default())).collect::<Vec<_>>();
        let found = match &self.spec.monitor {
            MonitorChoice::Index(i) => all.get(*i).map(|m| (m.clone(), info(*i, m))),
            MonitorChoice::Name(n) => all.iter().enumerate().find_map(|(i, m)| {
                m.name()
                    .is_some_and(|name| name.to_lowercase().contains(&n.to_lowercase()))
                    .then(|| (m.clone(), info(i, m)))
            }),
        };
        found.ok_or_else(|| {
            let want = match &self.spec.monitor {
                MonitorChoice::Index(i) => i.to_string(),
                MonitorChoice::Name(n) => format!("\"{n}\""),
            };
            if all.is_empty() {
                format!("--display {want}: the display server reports no monitors")
            } else {
                format!("--display {want}: no such monitor (monitors: {})", names().join(", "))
            }
        })
    }

    fn create(&mut self, el: &ActiveEventLoop) -> Result<(), String> {
        let (monitor, d) = self.choose(el)?;
        let (w, h) = self.spec.size;
        if !self.spec.windowed && (d.size_px[0], d.size_px[1]) != (w, h) {
            return Err(format!(
                "--display {} ({}) is in a {}x{} mode, the projector is {w}x{h}: set the monitor's mode to {w}x{h} \
                 (patterns are never scaled) or pass --windowed for a debug window",
                d.index, d.name, d.size_px[0], d.size_px[1]
            ));
        }
        let mut attrs = Window::default_attributes()
            .with_title("lumetric projector")
            .with_inner_size(PhysicalSize::new(w, h))
            .with_resizable(false);
        if !self.spec.windowed {
            attrs = attrs
                .with_decorations(false)
                .with_position(PhysicalPosition::new(d.position_px[0], d.position_px[1]))
                .with_fullscreen(Some(Fullscreen::Borderless(Some(monitor))));
        }
        let (window, surface) = open_window(el, attrs, "projector", (w, h))?;
        self.monitor_name = format!("{} ({})", d.index, d.name);
        self.window = Some(window);
        self.surface = Some(surface);
        Ok(())
    }

    fn draw(&mut self) -> Result<(), String> {
        let (w, h) = self.spec.size;
        let Some(window) = &self.window else { return Ok(()) };
        let inner = window.inner_size();
        if !self.spec.windowed && (inner.width, inner.height) != (w, h) {
            return Err(format!(
                "the window system made the projector window {}x{}, not {w}x{h}; patterns are never scaled",
                inner.width, inner.height
            ));
        }
        let Some(surface) = self.surface.as_mut() else { return Ok(()) };
        let mut buffer = surface.buffer_mut().map_err(|e| format!("softbuffer: {e}"))?;
        if buffer.len() != self.frame.len() {
            return Err(format!("softbuffer gave {} pixels for a {w}x{h} pattern", buffer.len()));
        }
        buffer.copy_from_slice(&self.frame);
        buffer.present().map_err(|e| format!("softbuffer: {e}"))?;
        // Confirm: read the window back from the display server (a round trip, so the
        // image is on screen when it returns) and check it is the pattern, pixel for pixel.
        let shown = surface.fetch().map_err(|e| format!("cannot read the projector window back: {e}"))?;
        let differ = shown.iter().zip(&self.frame).filter(|(a, b)| (**a & 0x00FF_FFFF) != **b).count();
        if shown.len() != self.frame.len() || differ > 0 {
            return Err(format!(
                "the display shows another image than the pattern ({differ} of {} pixels differ): \
                 something scales or colour-manages the projector window",
                self.frame.len()
            ));
        }
        Ok(())
    }
}

impl App {
    /// Opens (or, at another size, reopens) the preview window.
    fn create_preview(&mut self, el: &ActiveEventLoop) -> Result<(), String> {
        let (w, h) = self.preview_size;
        if self.preview.as_ref().is_some_and(|p| p.size == (w, h)) {
            return Ok(());
        }
        // Away from the projector's image (its read-back must see only the pattern): on
        // another monitor where there is one, else beside the projector window.
        let projector_monitor = self.window.as_ref().and_then(|w| w.current_monitor());
        let other = el.available_monitors().find(|m| Some(m) != projector_monitor.as_ref());
        let at = match (other, &self.window) {
            (Some(m), _) => m.position(),
            (None, Some(win)) => {
                let p = win.outer_position().unwrap_or_default();
                PhysicalPosition::new(p.x.saturating_add(i32::try_from(self.spec.size.0).unwrap_or(i32::MAX)), p.y)
            }
            (None, None) => PhysicalPosition::new(0, 0),
        };
        let attrs = Window::default_attributes()
            .with_title(PREVIEW_TITLE)
            .with_inner_size(PhysicalSize::new(w, h))
            .with_position(at)
            .with_resizable(false);
        let (window, surface) = open_window(el, attrs, "preview", (w, h))?;
        window.request_redraw();
        self.preview = Some(PreviewWindow { window, surface, size: (w, h) });
        Ok(())
    }

    fn draw_preview(&mut self) -> Result<(), String> {
        let Some(p) = self.preview.as_mut() else { return Ok(()) };
        let mut buffer = p.surface.buffer_mut().map_err(|e| format!("softbuffer: {e}"))?;
        if buffer.len() == self.preview_frame.len() {
            buffer.copy_from_slice(&self.preview_frame);
        }
        buffer.present().map_err(|e| format!("softbuffer: {e}"))?;
        self.preview_presented = self.preview_requested;
        Ok(())
    }
}

impl ApplicationHandler for App {
    fn about_to_wait(&mut self, el: &ActiveEventLoop) {
        if self.preview_requested > self.preview_presented && self.error.is_none() {
            match self.create_preview(el) {
                Ok(()) => {
                    if let Some(p) = &self.preview {
                        p.window.request_redraw();
                    }
                }
                Err(e) => self.error = Some(e),
            }
        }
    }

    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.list_only {
            self.monitors = el.available_monitors().enumerate().map(|(i, m)| info(i, &m)).collect();
            return;
        }
        if self.window.is_none() && self.error.is_none() {
            if let Err(e) = self.create(el) {
                self.error = Some(e);
            }
        }
    }

    fn window_event(&mut self, _el: &ActiveEventLoop, id: WindowId, event: WindowEvent) {
        let is_preview = self.preview.as_ref().is_some_and(|p| p.window.id() == id);
        match event {
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed && !event.repeat => {
                if let Some(k) = preview_key(&event.logical_key) {
                    self.keys.push_back(k);
                }
            }
            WindowEvent::RedrawRequested if is_preview => {
                if let Err(e) = self.draw_preview() {
                    self.error = Some(e);
                }
            }
            WindowEvent::CloseRequested if is_preview => {
                self.preview = None;
                self.keys.push_back(PreviewKey::Finish);
            }
            WindowEvent::RedrawRequested => match self.draw() {
                Ok(()) => self.presented = self.requested,
                Err(e) => self.error = Some(e),
            },
            WindowEvent::CloseRequested => self.error = Some("the projector window was closed".into()),
            _ => {}
        }
    }
}

/// A full-screen projector window.
pub struct WindowProjector {
    event_loop: EventLoop<()>,
    app: App,
}

fn new_event_loop() -> Result<EventLoop<()>, LiveError> {
    let mut b = EventLoop::builder();
    #[cfg(all(unix, not(target_os = "macos")))]
    {
        use winit::platform::x11::EventLoopBuilderExtX11;
        b.with_any_thread(true);
    }
    b.build().map_err(|e| {
        let display = std::env::var("DISPLAY").unwrap_or_default();
        LiveError::Device(if display.is_empty() {
            "no display to project on (DISPLAY is not set)".to_string()
        } else {
            format!("cannot connect to display {display}: {e}")
        })
    })
}

/// The monitors of the display server (makes this process's one event loop: for listing only).
pub fn monitors() -> Result<Vec<DisplayInfo>, LiveError> {
    let mut el = new_event_loop()?;
    let mut app = empty_app(WindowSpec {
        monitor: MonitorChoice::Index(0),
        size: (1, 1),
        settle: Duration::ZERO,
        windowed: true,
    });
    app.list_only = true;
    let start = Instant::now();
    while app.monitors.is_empty() && start.elapsed() < Duration::from_millis(500) {
        if let PumpStatus::Exit(_) = el.pump_app_events(Some(Duration::from_millis(10)), &mut app) {
            break;
        }
    }
    Ok(app.monitors)
}

fn empty_app(spec: WindowSpec) -> App {
    App {
        spec,
        window: None,
        surface: None,
        monitor_name: String::new(),
        monitors: Vec::new(),
        frame: Vec::new(),
        requested: 0,
        presented: 0,
        error: None,
        list_only: false,
        preview: None,
        preview_frame: Vec::new(),
        preview_size: (0, 0),
        preview_requested: 0,
        preview_presented: 0,
        keys: VecDeque::new(),
    }
}

impl WindowProjector {
    /// Opens the window on the chosen monitor, shows black and waits until it is on screen.
    pub fn open(spec: WindowSpec) -> Result<Self, LiveError> {
        let (w, h) = spec.size;
        lumetric::limits::check_pixels(&format!("projector {w}x{h}"), u64::from(w), u64::from(h))?;
        let event_loop = new_event_loop()?;
        let frame = vec![0u32; w as usize * h as usize];
        let mut p = Self { event_loop, app: App { frame, ..empty_app(spec) } };
        p.pump_until(|a| a.window.is_some(), "the projector window to open")?;
        p.present()?;
        Ok(p)
    }

    /// The monitor the window is on, `index (name)`.
    #[must_use]
    pub fn monitor(&self) -> &str {
        &self.app.monitor_name
    }

    fn pump_until(&mut self, done: impl Fn(&App) -> bool, what: &str) -> Result<(), LiveError> {
        let start = Instant::now();
        loop {
            if let Some(e) = self.app.error.take() {
                return Err(LiveError::Device(e));
            }
            if done(&self.app) {
                return Ok(());
            }
            if start.elapsed() > WAIT {
                return Err(LiveError::Device(format!("waited {} s for {what}", WAIT.as_secs())));
            }
            if let PumpStatus::Exit(code) =
                self.event_loop.pump_app_events(Some(Duration::from_millis(5)), &mut self.app)
            {
                return Err(LiveError::Device(format!("the projector window's event loop ended ({code})")));
            }
        }
    }

    /// Asks for a redraw of the current frame and waits until it is presented.
    fn present(&mut self) -> Result<(), LiveError> {
        self.app.requested += 1;
        if let Some(w) = &self.app.window {
            w.request_redraw();
        }
        let want = self.app.requested;
        self.pump_until(move |a| a.presented >= want, "the pattern to be presented")
    }
}

/// A grey pattern as softbuffer's `0RGB` pixels (grey replicated to R, G and B).
pub fn grey_to_xrgb(pattern: &Image<u8>, out: &mut Vec<u32>) {
    out.clear();
    out.extend(pattern.as_slice().iter().map(|&v| {
        let v = u32::from(v);
        (v << 16) | (v << 8) | v
    }));
}

impl Projector for WindowProjector {
    fn size(&self) -> (u32, u32) {
        self.app.spec.size
    }

    fn show(&mut self, pattern: &Image<u8>) -> Result<(), LiveError> {
        let (w, h) = self.app.spec.size;
        if pattern.size() != (w as usize, h as usize) {
            return Err(LiveError::PatternSize {
                name: "pattern".into(),
                got_w: pattern.width(),
                got_h: pattern.height(),
                want_w: w,
                want_h: h,
            });
        }
        let mut frame = std::mem::take(&mut self.app.frame);
        grey_to_xrgb(pattern, &mut frame);
        self.app.frame = frame;
        self.present()
    }

    fn settle(&self) -> Duration {
        self.app.spec.settle
    }

    fn show_preview(&mut self, rgb: &[u8], width: usize, height: usize) -> Result<bool, LiveError> {
        let mut frame = std::mem::take(&mut self.app.preview_frame);
        let (w, h) = rgb_to_xrgb_fitted(rgb, width, height, &mut frame);
        self.app.preview_frame = frame;
        self.app.preview_size = (u32::try_from(w).unwrap_or(1).max(1), u32::try_from(h).unwrap_or(1).max(1));
        self.app.preview_requested += 1;
        if let Some(p) = &self.app.preview {
            p.window.request_redraw();
        }
        let want = self.app.preview_requested;
        self.pump_until(move |a| a.preview_presented >= want, "the preview window")?;
        Ok(true)
    }

    fn take_key(&mut self, wait: Duration) -> Result<Option<PreviewKey>, LiveError> {
        let start = Instant::now();
        loop {
            if let Some(e) = self.app.error.take() {
                return Err(LiveError::Device(e));
            }
            if let Some(k) = self.app.keys.pop_front() {
                return Ok(Some(k));
            }
            if start.elapsed() >= wait {
                return Ok(None);
            }
            if let PumpStatus::Exit(code) =
                self.event_loop.pump_app_events(Some(Duration::from_millis(5)), &mut self.app)
            {
                return Err(LiveError::Device(format!("the projector window's event loop ended ({code})")));
            }
        }
    }

    fn describe(&self) -> String {
        let (w, h) = self.app.spec.size;
        let how = if self.app.spec.windowed { "debug window" } else { "full screen" };
        format!("projector window {w}x{h} ({how}) on monitor {}", self.app.monitor_name)
    }
}

#[cfg(test)]
mod tests {
    use super::{preview_key, rgb_to_xrgb_fitted, PREVIEW_MAX_PX};
    use crate::PreviewKey;
    use winit::keyboard::{Key, NamedKey};

    #[test]
    fn keys_map_to_the_operators_answers() {
        assert_eq!(preview_key(&Key::Named(NamedKey::Space)), Some(PreviewKey::Accept));
        assert_eq!(preview_key(&Key::Named(NamedKey::Enter)), Some(PreviewKey::Accept));
        assert_eq!(preview_key(&Key::Named(NamedKey::Backspace)), Some(PreviewKey::Reject));
        assert_eq!(preview_key(&Key::Character("R".into())), Some(PreviewKey::Reject));
        assert_eq!(preview_key(&Key::Named(NamedKey::Escape)), Some(PreviewKey::Finish));
        assert_eq!(preview_key(&Key::Character("q".into())), Some(PreviewKey::Finish));
        assert_eq!(preview_key(&Key::Character("x".into())), None);
        assert_eq!(preview_key(&Key::Named(NamedKey::Tab)), None);
    }

    #[test]
    fn previews_shrink_by_a_whole_factor_to_fit() {
        // 2000x10: factor 3 (2000/960 rounded up); pixel (x, y) of the shown image is (3x, 3y).
        let (w, h) = (2000usize, 10usize);
        let rgb: Vec<u8> = (0..w * h).flat_map(|i| [(i % 256) as u8, (i / 256 % 256) as u8, 7]).collect();
        let mut out = Vec::new();
        let (sw, sh) = rgb_to_xrgb_fitted(&rgb, w, h, &mut out);
        assert_eq!((sw, sh), (667, 4));
        assert!(sw <= PREVIEW_MAX_PX && out.len() == sw * sh);
        for (y, x) in [(0, 0), (1, 5), (3, 666)] {
            let i = (3 * y) * w + 3 * x;
            assert_eq!(out[y * sw + x], ((i % 256) as u32) << 16 | ((i / 256 % 256) as u32) << 8 | 7);
        }
        // Small previews are shown as they are.
        let (sw, sh) = rgb_to_xrgb_fitted(&[1, 2, 3, 4, 5, 6], 2, 1, &mut out);
        assert_eq!((sw, sh, out.clone()), (2, 1, vec![0x010203, 0x040506]));
    }
}
