//! Outputs whole or absent, and inputs never written.
//!
//! Every command writes its files into an [`OutDir`]: a hidden staging folder
//! beside the target (`.NAME.lumetric-PID`), moved into place by
//! [`OutDir::commit`] once every file is written. Until then the target is not
//! created, so a run that fails — on bad input, a full disk or Ctrl-C — leaves
//! no `--out` folder, no temporary file and no mix of old and new files.
//!
//! Where the target folder already exists, the files listed in its
//! [`RECORD`] (the previous run's outputs) are removed first, then the new files
//! moved in, then the new record written. Readers of an output folder (such as
//! `reconstruct`) trust only the files the record lists.
//!
//! [`InputGuard`] holds every input path (files and their folders, resolved
//! through symlinks and `..`); an output that is an input, or a folder that
//! holds an input file directly, is refused before anything is written.
//!
//! Files are not flushed to the device one by one unless `LUMETRIC_SYNC=1`
//! ([`sync_from_env`]): the commit's renames already make a run's outputs appear
//! whole or not at all to every reader; with `LUMETRIC_SYNC=1` every file is synced
//! before the commit and the folders after it, so they also survive a power cut.
//!
//! On SIGINT, SIGTERM or SIGHUP, [`install_signal_cleanup`]'s handler removes the
//! staging folders and pending temporary files and exits with status 130.

use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

use anyhow::{bail, Context, Result};

/// The record of the files one run wrote into its output folder.
pub const RECORD: &str = "lumetric-files.json";

/// Staging folders of this process not yet committed (removed on a signal).
static STAGING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn staging_list() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    STAGING.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Whether this process has moved an output folder into place (for the signal handler's message).
static COMMITTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Removes the staging folders and temporary files of this process and exits with 130.
fn cleanup_and_exit() -> ! {
    // Holding the lock also waits for a commit in progress to finish its renames.
    let list = staging_list();
    for dir in list.iter() {
        for _ in 0..5 {
            if std::fs::remove_dir_all(dir).is_ok() || !dir.exists() {
                break;
            }
        }
    }
    lumetric::io::atomic::remove_pending_temps();
    if list.is_empty() && COMMITTED.load(std::sync::atomic::Ordering::SeqCst) {
        eprintln!("error: interrupted after the outputs were moved into place (they are whole)");
    } else {
        eprintln!("error: interrupted; no output was written");
    }
    std::process::exit(130);
}

/// Installs the SIGINT/SIGTERM/SIGHUP handler that cleans up and exits with 130.
pub fn install_signal_cleanup() {
    // A second installation (only in tests) is harmless to ignore.
    let _ = ctrlc::set_handler(|| cleanup_and_exit());
}

/// Whether outputs are flushed to the device (`fsync`): `LUMETRIC_SYNC=1` yes, unset,
/// empty or `0` no.
///
/// # Errors
/// Any other value, as one line naming the variable.
pub fn sync_from_env() -> Result<bool> {
    match std::env::var("LUMETRIC_SYNC") {
        Err(std::env::VarError::NotPresent) => Ok(false),
        Ok(v) if v.is_empty() || v == "0" => Ok(false),
        Ok(v) if v == "1" => Ok(true),
        Ok(v) => bail!("LUMETRIC_SYNC={v}: expected 1 (flush every output to the device) or 0"),
        Err(std::env::VarError::NotUnicode(_)) => bail!("LUMETRIC_SYNC: not valid UTF-8, expected 1 or 0"),
    }
}

/// Flushes folder `dir`'s entries (names added, renamed or removed) to the device.
fn sync_dir(dir: &Path) -> Result<()> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("{}: cannot flush the folder to the device", dir.display()))
}

/// Resolves `p` as far as it exists (symlinks and `..`), then appends the rest lexically.
pub fn resolve(p: &Path) -> PathBuf {
    let abs = if p.is_absolute() { p.to_path_buf() } else { std::env::current_dir().unwrap_or_default().join(p) };
    // Lexical normalisation first, so a non-existent "a/../b" resolves as "b".
    let mut norm = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                norm.pop();
            }
            Component::CurDir => {}
            other => norm.push(other.as_os_str()),
        }
    }
    let mut existing = norm.clone();
    let mut rest = Vec::new();
    loop {
        if let Ok(c) = existing.canonicalize() {
            let mut out = c;
            for r in rest.iter().rev() {
                out.push(r);
            }
            return out;
        }
        match (existing.file_name().map(ToOwned::to_owned), existing.parent().map(Path::to_path_buf)) {
            (Some(name), Some(parent)) => {
                rest.push(name);
                existing = parent;
            }
            _ => return norm,
        }
    }
}

/// Every input path of a run, resolved, to check outputs against.
#[derive(Debug, Default, Clone)]
pub struct InputGuard {
    files: BTreeSet<PathBuf>,
    dirs: BTreeSet<PathBuf>,
}

impl InputGuard {
    /// A guard over `inputs` (files or folders).
    pub fn new(inputs: &[&Path]) -> Self {
        let mut g = InputGuard::default();
        for p in inputs {
            g.add(p);
        }
        g
    }

    /// Adds one input: a file (and so its folder) or a folder.
    pub fn add(&mut self, p: &Path) {
        let r = resolve(p);
        if r.is_dir() {
            self.dirs.insert(r);
        } else {
            if let Some(parent) = r.parent() {
                self.dirs.insert(parent.to_path_buf());
            }
            self.files.insert(r);
        }
    }

    /// Adds many inputs.
    pub fn add_all<P: AsRef<Path>>(&mut self, paths: impl IntoIterator<Item = P>) {
        for p in paths {
            self.add(p.as_ref());
        }
    }

    /// Refuses an output folder that is an input file or an input's folder.
    pub fn check_dir(&self, out: &Path, flag: &str) -> Result<()> {
        let r = resolve(out);
        if self.files.contains(&r) {
            bail!("{flag} {}: is an input file; choose another {flag} so no input is overwritten", out.display());
        }
        if self.dirs.contains(&r) {
            bail!("{flag} {}: is an input folder; choose another {flag} so no input is overwritten", out.display());
        }
        Ok(())
    }

    /// Refuses an output file that is an input (file or folder).
    pub fn check_file(&self, out: &Path, flag: &str) -> Result<()> {
        let r = resolve(out);
        if self.files.contains(&r) || self.dirs.contains(&r) {
            bail!("{flag} {}: is an input; choose another {flag} so no input is overwritten", out.display());
        }
        Ok(())
    }
}

/// A run's output folder: files go to a staging folder until [`OutDir::commit`].
#[derive(Debug)]
pub struct OutDir {
    target: PathBuf,
    staging: PathBuf,
    guard: InputGuard,
    flag: &'static str,
    committed: bool,
}

impl OutDir {
    /// Checks `out` (the `--out` folder) against `inputs` and makes a staging folder beside it.
    ///
    /// Nothing is created at `out` itself until [`OutDir::commit`].
    pub fn new(out: &Path, inputs: &[&Path]) -> Result<Self> {
        Self::with_guard(out, InputGuard::new(inputs), "--out")
    }

    /// As [`OutDir::new`], with a guard built by the caller and the flag's name for messages.
    pub fn with_guard(out: &Path, guard: InputGuard, flag: &'static str) -> Result<Self> {
        guard.check_dir(out, flag)?;
        let target = resolve(out);
        if target.exists() && !target.is_dir() {
            bail!("{flag} {}: exists and is not a folder", out.display());
        }
        // The nearest existing ancestor holds the staging folder, so the final rename stays on one file system.
        let mut base = target.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
        while !base.is_dir() {
            match base.parent() {
                Some(p) => base = p.to_path_buf(),
                None => bail!("{flag} {}: no existing folder above it", out.display()),
            }
        }
        let name = target.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let mut list = staging_list();
        let staging = base.join(format!(".{name}.lumetric-{}-{}", std::process::id(), list.len()));
        std::fs::create_dir(&staging)
            .with_context(|| format!("{flag} {}: cannot create a folder beside it", out.display()))?;
        list.push(staging.clone());
        Ok(OutDir { target, staging, guard, flag, committed: false })
    }

    /// The path of output `name` (in the staging folder until commit).
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.staging.join(name)
    }

    /// The staging folder, for writers that take a folder.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Adds inputs found while running (e.g. the frames a manifest lists), checked again at commit.
    pub fn add_inputs<P: AsRef<Path>>(&mut self, paths: impl IntoIterator<Item = P>) -> Result<()> {
        self.guard.add_all(paths);
        self.guard.check_dir(&self.target, self.flag)
    }

    /// Moves every staged file into the target folder and writes its [`RECORD`].
    ///
    /// The previous run's recorded files are removed first, so no stale file of
    /// an earlier run stays beside the new ones. Before anything moves, a command that
    /// writes results ([`crate::report::wanted`]) gets its `report.html`, written from the
    /// staged files by [`crate::report::write_held`]. Returns the target folder.
    pub fn commit(self, command: &str) -> Result<PathBuf> {
        self.commit_held(command, &crate::report::Held::default())
    }

    /// [`OutDir::commit`], with the report's 3D view taken from the cloud and mesh the
    /// command still holds (see [`crate::report::Held`]) instead of reading back the PLY
    /// files it just wrote from them.
    pub fn commit_held(mut self, command: &str, held: &crate::report::Held<'_>) -> Result<PathBuf> {
        self.guard.check_dir(&self.target, self.flag)?;
        if crate::report::wanted(command) {
            let folder = self.target.file_name().map_or_else(|| ".".into(), |n| n.to_string_lossy().into_owned());
            crate::report::write_held(&self.staging, &folder, command, held)?;
        }
        let mut names: Vec<String> = Vec::new();
        for e in std::fs::read_dir(&self.staging).with_context(|| format!("{}: cannot list", self.staging.display()))? {
            let e = e?;
            names.push(e.file_name().to_string_lossy().into_owned());
        }
        names.sort();
        for n in &names {
            self.guard.check_file(&self.target.join(n), self.flag)?;
        }
        let record = serde_json::json!({
            "command": command,
            "lumetric": env!("CARGO_PKG_VERSION"),
            "files": names,
        });
        lumetric::io::write_atomic(&self.staging.join(RECORD), |w| {
            std::io::Write::write_all(
                w,
                format!("{}\n", serde_json::to_string_pretty(&record).unwrap_or_default()).as_bytes(),
            )
        })?;
        let mut list = staging_list();
        if self.target.is_dir() {
            let old = recorded_files(&self.target).unwrap_or_default();
            for f in old.iter().filter(|f| !names.contains(f)) {
                let _ = std::fs::remove_file(self.target.join(f));
            }
            for n in names.iter().map(String::as_str).chain([RECORD]) {
                let to = self.target.join(n);
                std::fs::rename(self.staging.join(n), &to)
                    .with_context(|| format!("{}: cannot move into place", to.display()))?;
            }
            let _ = std::fs::remove_dir(&self.staging);
            if lumetric::io::atomic::syncs() {
                sync_dir(&self.target)?;
            }
        } else {
            if let Some(parent) = self.target.parent() {
                std::fs::create_dir_all(parent).with_context(|| format!("{}: cannot create", parent.display()))?;
            }
            // An empty folder left by an older version or by hand is replaced.
            let _ = std::fs::remove_dir(&self.target);
            std::fs::rename(&self.staging, &self.target)
                .with_context(|| format!("{}: cannot move the output into place", self.target.display()))?;
            if lumetric::io::atomic::syncs() {
                sync_dir(&self.target)?;
                sync_dir(self.target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")))?;
            }
        }
        list.retain(|p| p != &self.staging);
        COMMITTED.store(true, std::sync::atomic::Ordering::SeqCst);
        self.committed = true;
        Ok(self.target.clone())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
            staging_list().retain(|p| p != &self.staging);
        }
    }
}

/// The files the [`RECORD`] of `dir` lists, or `None` when the folder has no record.
pub fn recorded_files(dir: &Path) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(dir.join(RECORD)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    // Only plain names inside the folder: a record edited to list `../x` or `/etc/x` must
    // never make a later run remove (or reconstruct read) a file elsewhere.
    let plain = |f: &str| {
        let mut c = Path::new(f).components();
        matches!((c.next(), c.next()), (Some(Component::Normal(_)), None)) && f != RECORD
    };
    Some(
        v.get("files")?
            .as_array()?
            .iter()
            .filter_map(|f| f.as_str().filter(|f| plain(f)).map(str::to_string))
            .collect(),
    )
}

/// True when `dir/name` was written by the run recorded in `dir` (or `dir` has no record and the file exists).
pub fn has_output(dir: &Path, name: &str) -> bool {
    match recorded_files(dir) {
        Some(files) => files.iter().any(|f| f == name) && dir.join(name).is_file(),
        None => dir.join(name).is_file(),
    }
}

/// Checks a single output file (`--out FILE`) against the inputs.
pub fn check_out_file(out: &Path, guard: &InputGuard, flag: &str) -> Result<()> {
    guard.check_file(out, flag)?;
    if out.is_dir() {
        bail!("{flag} {}: is a folder, expected a file name", out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn failed_run_leaves_nothing_and_commit_moves_whole() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("a/b/out");
        {
            let o = OutDir::new(&out, &[]).unwrap();
            std::fs::write(o.join("x.txt"), b"1").unwrap();
            // dropped without commit: a failed run
        }
        assert!(names(tmp.path()).is_empty(), "{:?}", names(tmp.path()));
        let o = OutDir::new(&out, &[]).unwrap();
        std::fs::write(o.join("x.txt"), b"1").unwrap();
        o.commit("test").unwrap();
        assert_eq!(names(&out), vec!["lumetric-files.json", "report.html", "x.txt"]);
        assert_eq!(names(&tmp.path().join("a/b")), vec!["out"]);
    }

    #[test]
    fn second_run_removes_the_first_runs_files() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let o = OutDir::new(&out, &[]).unwrap();
        std::fs::write(o.join("proj_x.tiff"), b"1").unwrap();
        std::fs::write(o.join("proj_y.tiff"), b"1").unwrap();
        o.commit("decode").unwrap();
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();
        let o = OutDir::new(&out, &[]).unwrap();
        std::fs::write(o.join("proj_x.tiff"), b"2").unwrap();
        o.commit("decode").unwrap();
        assert_eq!(names(&out), vec!["lumetric-files.json", "notes.txt", "proj_x.tiff", "report.html"]);
        assert!(has_output(&out, "proj_x.tiff"));
        assert!(!has_output(&out, "proj_y.tiff"));
        assert!(!has_output(&out, "notes.txt"));
    }

    #[test]
    fn a_record_naming_files_elsewhere_removes_nothing_there() {
        let tmp = tempfile::tempdir().unwrap();
        let victim = tmp.path().join("victim.txt");
        std::fs::write(&victim, b"keep").unwrap();
        let out = tmp.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let record =
            serde_json::json!({"files": ["../victim.txt", victim.to_str().unwrap(), "a/../../victim.txt", "ok.txt"]});
        std::fs::write(out.join(RECORD), record.to_string()).unwrap();
        assert_eq!(recorded_files(&out).unwrap(), vec!["ok.txt"]);
        let o = OutDir::new(&out, &[]).unwrap();
        std::fs::write(o.join("new.txt"), b"1").unwrap();
        o.commit("test").unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
    }

    #[test]
    fn outputs_onto_inputs_are_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let set = tmp.path().join("set");
        std::fs::create_dir(&set).unwrap();
        let img = set.join("v0.png");
        std::fs::write(&img, b"png").unwrap();
        let e = OutDir::new(&set.join("../set/."), &[&img]).unwrap_err().to_string();
        assert!(e.contains("is an input folder"), "{e}");
        let e = check_out_file(&img, &InputGuard::new(&[&set, &img]), "--out").unwrap_err().to_string();
        assert!(e.contains("is an input"), "{e}");
        // A symlink to the input folder is the input folder.
        #[cfg(unix)]
        {
            let link = tmp.path().join("link");
            std::os::unix::fs::symlink(&set, &link).unwrap();
            assert!(OutDir::new(&link, &[&img]).is_err());
        }
        assert_eq!(names(&set), vec!["v0.png"]);
        assert_eq!(names(tmp.path()).iter().filter(|n| n.starts_with('.')).count(), 0);
    }
}
