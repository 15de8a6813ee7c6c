//! A virtual [`Projector`] and [`Camera`] backed by the simulator's [`VirtualRig`]:
//! the scan loop end to end without hardware (`lumetric scan --virtual`).
//!
//! The projector hands the pattern it shows to the shared rig; the camera renders
//! the scene lit by the pattern on screen. Exposure maps onto the rig's relative
//! exposure (base [`VIRTUAL_BASE_EXPOSURE_US`]); timestamps are the host's clock.

use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use lumetric::hw::ProCam;
use lumetric::image::Image;
use lumetric_sim::VirtualRig;

use crate::{Camera, Grabbed, LiveError, PixelFormat, Projector, Trigger};

/// The virtual camera's exposure at relative exposure 1, µs.
pub const VIRTUAL_BASE_EXPOSURE_US: f64 = 10_000.0;

struct Shared {
    rig: VirtualRig,
    on_screen: Option<Image<u8>>,
}

/// The virtual projector: shows a pattern to the simulated scene.
pub struct VirtualProjector {
    shared: Rc<RefCell<Shared>>,
    size: (u32, u32),
    settle: Duration,
}

/// The virtual camera: renders the scene lit by the pattern on screen.
pub struct VirtualCamera {
    shared: Rc<RefCell<Shared>>,
    size: (u32, u32),
    format: PixelFormat,
    opened: Instant,
}

/// A projector and camera sharing `rig`; the projector waits `settle` after each pattern.
#[must_use]
pub fn virtual_pair(rig: VirtualRig, settle: Duration) -> (VirtualProjector, VirtualCamera) {
    let size = rig.projector_size();
    let camera_size = rig.camera_size();
    let format = match rig.options().bit_depth {
        0..=8 => PixelFormat::Mono8,
        9..=12 => PixelFormat::Mono12,
        _ => PixelFormat::Mono16,
    };
    let shared = Rc::new(RefCell::new(Shared { rig, on_screen: None }));
    (
        VirtualProjector { shared: Rc::clone(&shared), size, settle },
        VirtualCamera { shared, size: camera_size, format, opened: Instant::now() },
    )
}

/// A handle on the scene the virtual pair looks at: swaps the simulated rig between
/// captures (e.g. the board at its next pose for `lumetric scan --virtual --calibration`).
pub struct VirtualStage {
    shared: Rc<RefCell<Shared>>,
}

impl VirtualStage {
    /// Puts `rig` in front of the pair: the next frame renders its scene. Its camera and
    /// projector must be the sizes of the pair's.
    pub fn set_rig(&self, rig: VirtualRig) -> Result<(), LiveError> {
        let mut s = self.shared.borrow_mut();
        let (old, new) = ((s.rig.camera_size(), s.rig.projector_size()), (rig.camera_size(), rig.projector_size()));
        if old != new {
            return Err(LiveError::Device(format!(
                "virtual rig: camera {}x{} and projector {}x{}, the pair is camera {}x{} and projector {}x{}",
                new.0 .0, new.0 .1, new.1 .0, new.1 .1, old.0 .0, old.0 .1, old.1 .0, old.1 .1
            )));
        }
        s.rig = rig;
        Ok(())
    }
}

impl VirtualCamera {
    /// The handle that swaps the scene in front of the pair.
    #[must_use]
    pub fn stage(&self) -> VirtualStage {
        VirtualStage { shared: Rc::clone(&self.shared) }
    }

    /// The simulator's ground truth of the scene (for tests and `--virtual` reports).
    #[must_use]
    pub fn ground_truth(&self) -> lumetric_sim::GroundTruth {
        self.shared.borrow().rig.ground_truth().clone()
    }

    /// The true rig calibration (for `--reconstruct` with `--virtual`).
    #[must_use]
    pub fn true_rig(&self) -> lumetric::geom::rig::Rig {
        lumetric_sim::eval::true_rig(&self.shared.borrow().rig)
    }
}

impl Projector for VirtualProjector {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn show(&mut self, pattern: &Image<u8>) -> Result<(), LiveError> {
        self.shared.borrow_mut().on_screen = Some(pattern.clone());
        Ok(())
    }

    fn settle(&self) -> Duration {
        self.settle
    }

    fn describe(&self) -> String {
        format!("virtual projector {}x{}", self.size.0, self.size.1)
    }
}

impl Camera for VirtualCamera {
    fn size(&self) -> Option<(u32, u32)> {
        Some(self.size)
    }

    fn pixel_format(&self) -> PixelFormat {
        self.format
    }

    fn exposure_us(&self) -> Option<f64> {
        Some(self.shared.borrow().rig.relative_exposure() * VIRTUAL_BASE_EXPOSURE_US)
    }

    fn set_exposure_us(&mut self, us: f64) -> Result<(), LiveError> {
        self.shared.borrow_mut().rig.set_exposure(us / VIRTUAL_BASE_EXPOSURE_US)?;
        Ok(())
    }

    fn trigger(&self) -> Trigger {
        Trigger::Software
    }

    fn grab(&mut self) -> Result<Grabbed, LiveError> {
        let mut s = self.shared.borrow_mut();
        let (pw, ph) = s.rig.projector_size();
        let pattern = s.on_screen.clone().unwrap_or_else(|| Image::new(pw as usize, ph as usize, 0));
        let frame = s.rig.capture(&pattern)?;
        let timestamp_ns = u64::try_from(self.opened.elapsed().as_nanos()).unwrap_or(u64::MAX);
        Ok(Grabbed { frame, timestamp_ns })
    }

    fn describe(&self) -> String {
        format!("virtual camera {}x{} {}", self.size.0, self.size.1, self.format.name())
    }
}
