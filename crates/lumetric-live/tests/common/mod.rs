//! Test helpers shared by the live tests here and the CLI's (`#[path]`-included there):
//! a private Xvfb server and Aravis's simulated GigE Vision camera, each stopped when
//! dropped, and a check for the tools they need.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Whether `tool` is on the PATH.
pub fn have(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A running Xvfb, killed when dropped.
pub struct Xvfb {
    child: Child,
    /// Its display, e.g. `:93`.
    pub display: String,
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Display numbers this process has tried (tests run in parallel threads).
static TRIED: AtomicU32 = AtomicU32::new(0);

/// Starts `Xvfb :N -screen 0 WxHx24` on a free display number and waits for it.
pub fn start_xvfb(w: u32, h: u32) -> Xvfb {
    let base = 70 + std::process::id() % 200;
    for _ in 0..50 {
        let n = base + TRIED.fetch_add(1, Ordering::Relaxed);
        if Path::new(&format!("/tmp/.X{n}-lock")).exists() || Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
            continue;
        }
        let display = format!(":{n}");
        let child = Command::new("Xvfb")
            .args([display.as_str(), "-screen", "0", &format!("{w}x{h}x24"), "-nolisten", "tcp"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb is installed but does not start");
        let mut x = Xvfb { child, display };
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            if x.child.try_wait().is_ok_and(|s| s.is_some()) {
                break; // the number was taken after all: try the next
            }
            let ok = Command::new("xwd")
                .args(["-root", "-silent", "-display", &x.display])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if ok {
                return x;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        if x.child.try_wait().is_ok_and(|s| s.is_none()) {
            panic!("Xvfb {} did not come up within 10 s", x.display);
        }
    }
    panic!("no free X display number from :{base}");
}

/// One fake camera at a time in a test process (they share GigE Vision's port 3956).
static SERIAL: Mutex<()> = Mutex::new(());

/// The file whose exclusive lock (`flock`) one fake camera at a time holds across test
/// processes (`lumetric-live`'s and the CLI's tests may run at once).
pub fn fake_lock_path() -> std::path::PathBuf {
    std::env::temp_dir().join("lumetric-fake-gv-camera.lock")
}

/// The lock on GigE Vision's port: this process's turn (threads) and then the machine's
/// (processes), held until dropped.
pub struct PortLock {
    _file: std::fs::File,
    _one_at_a_time: MutexGuard<'static, ()>,
}

/// Waits for the port: first among this process's threads, then among processes.
pub fn lock_port() -> PortLock {
    let guard = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(fake_lock_path())
        .expect("the fake camera's lock file opens");
    flock_exclusive(&file).expect("the fake camera's lock");
    PortLock { _file: file, _one_at_a_time: guard }
}

/// `flock(fd, LOCK_EX)`, waiting; released when the file is closed.
#[allow(unsafe_code)]
fn flock_exclusive(file: &std::fs::File) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: flock(2) takes any descriptor; this one stays open (borrowed from `file`)
    // for the call, and the call reads or writes no memory of this process.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// A running `arv-fake-gv-camera-0.8`, killed when dropped.
pub struct Fake {
    child: Child,
    _port: PortLock,
}

impl Drop for Fake {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `arv-fake-gv-camera-0.8` on the loopback interface; `None`, with the reason
/// printed, where aravis-tools is not installed.
pub fn start_fake() -> Option<Fake> {
    if !have("arv-fake-gv-camera-0.8") {
        println!("skipped: arv-fake-gv-camera-0.8 is not installed (run scripts/setup_live.sh)");
        return None;
    }
    let port = lock_port();
    let child = Command::new("arv-fake-gv-camera-0.8")
        .args(["-i", "127.0.0.1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the fake camera starts");
    Some(Fake { child, _port: port })
}
