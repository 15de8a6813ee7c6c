//! The harness: a parent process that runs each target's inputs in a child
//! process (a re-execution of this binary with `--child`), so that an abort
//! (stack overflow, failed allocation) or a hang ends the child, not the run,
//! and the parent can still tell which input did it.
//!
//! Protocol: before every input the child writes it to the target's file in
//! its scratch folder (the input the target reads), so the last input is on
//! disk when the child dies. The child prints one line per event on stdout:
//! `beat N` (alive, N inputs run), `start I` (replay: input I begins),
//! `ok I MS` (replay: input I passed), `panic MS\tSIGNATURE\tMESSAGE\tFILE`,
//! `slow MS\tFILE`, and `done N`. A child that prints nothing for `hang_ms`
//! is killed and its current input saved as a timeout.

use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::mutate::{fix_png_crcs, Mutator};
use crate::targets::{files_in, Target};

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct Config {
    /// The seed corpus root: `<corpus>/<target>/`.
    pub corpus: PathBuf,
    /// The regression inputs root: `<regressions>/<target>/` (also used as seeds).
    pub regressions: PathBuf,
    /// Where findings are saved: `<crashes>/<target>/`.
    pub crashes: PathBuf,
    /// The seed of the first child; the same seed gives the same sequence of inputs.
    pub seed: u64,
    /// An input slower than this is reported, ms.
    pub slow_ms: u64,
    /// A child silent for this long is killed and its input saved as a timeout, ms.
    pub hang_ms: u64,
    /// The child's address-space limit, MiB (0: none).
    pub mem_mb: u64,
    /// The largest mutant, bytes.
    pub max_len: usize,
    /// Print each finding as it comes.
    pub verbose: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            corpus: PathBuf::from("fuzz/corpus"),
            regressions: PathBuf::from("fuzz/regressions"),
            crashes: PathBuf::from("fuzz/crashes"),
            seed: 1,
            slow_ms: 1000,
            hang_ms: 10_000,
            mem_mb: 4096,
            max_len: 1 << 20,
            verbose: true,
        }
    }
}

/// What went wrong with an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Class {
    /// A Rust panic (caught).
    Panic,
    /// The thread overflowed its stack (the process aborted).
    StackOverflow,
    /// An allocation failed under the memory limit (the process aborted).
    OutOfMemory,
    /// Any other abnormal end of the child (signal, abort, non-zero exit).
    Abort,
    /// No progress for `hang_ms`: killed.
    Timeout,
    /// Finished, but slower than `slow_ms`.
    Slow,
}

impl Class {
    /// The lower-case name used in file names and reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Class::Panic => "panic",
            Class::StackOverflow => "stack-overflow",
            Class::OutOfMemory => "out-of-memory",
            Class::Abort => "abort",
            Class::Timeout => "timeout",
            Class::Slow => "slow",
        }
    }
}

/// One class of finding: the same class and signature (panic location) seen `count` times.
#[derive(Debug, Clone)]
pub struct Finding {
    /// The class.
    pub class: Class,
    /// Where: the panic's `file:line:col`, or the runtime's first line for an abort.
    pub signature: String,
    /// The message (one line, cut).
    pub message: String,
    /// The saved input (the first one of this class and signature).
    pub input: PathBuf,
    /// How many inputs hit it.
    pub count: usize,
    /// The slowest of them, ms.
    pub ms: u64,
}

/// The result of fuzzing or replaying one target.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// The target.
    pub target: String,
    /// Inputs run.
    pub execs: u64,
    /// Seconds spent.
    pub seconds: f64,
    /// Children started (more than one after an abort or a hang).
    pub children: u64,
    /// The findings, by class then signature.
    pub findings: Vec<Finding>,
}

impl Report {
    /// True when any finding is a failure: anything but a slow input, or slow ones too when `slow_fails`.
    #[must_use]
    pub fn failed(&self, slow_fails: bool) -> bool {
        self.findings.iter().any(|f| slow_fails || f.class != Class::Slow)
    }
}

/// FNV-1a, for the names of saved inputs.
#[must_use]
pub fn fnv64(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn one_line(s: &str, max: usize) -> String {
    let flat: String = s.chars().map(|c| if c.is_control() { ' ' } else { c }).collect();
    if flat.chars().count() > max {
        let cut: String = flat.chars().take(max).collect();
        format!("{cut}…")
    } else {
        flat
    }
}

fn extension(target: &Target) -> &'static str {
    target.file.rsplit_once('.').map_or("bin", |(_, e)| e)
}

/// Saves `bytes` as `<crashes>/<target>/<class>-<hash>.<ext>` with a `.note` beside it.
fn save_finding(cfg: &Config, target: &Target, class: Class, bytes: &[u8], note: &str) -> PathBuf {
    let dir = cfg.crashes.join(target.name);
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{}-{:016x}.{}", class.name(), fnv64(bytes), extension(target)));
    if !path.exists() {
        let _ = std::fs::write(&path, bytes);
        let note_path = path.with_extension(format!("{}.note", extension(target)));
        let _ = std::fs::write(
            &note_path,
            format!(
                "{note}\nrepro: cargo run --release -p lumetric-fuzz -- --target {} --replay {}\n",
                target.name,
                path.display()
            ),
        );
    }
    path
}

/// The scratch root: in memory (`/dev/shm`) when there is one.
fn scratch_root() -> PathBuf {
    let shm = Path::new("/dev/shm");
    let base = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
    base.join(format!("lumetric-fuzz-{}", std::process::id()))
}

// ---------------------------------------------------------------- child side

static LAST_PANIC: Mutex<Option<(String, String)>> = Mutex::new(None);

fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        let msg = if let Some(s) = info.payload().downcast_ref::<&str>() {
            (*s).to_string()
        } else if let Some(s) = info.payload().downcast_ref::<String>() {
            s.clone()
        } else {
            "a panic without a message".to_string()
        };
        let at = info
            .location()
            .map_or_else(|| "unknown".to_string(), |l| format!("{}:{}:{}", l.file(), l.line(), l.column()));
        if let Ok(mut g) = LAST_PANIC.lock() {
            *g = Some((at, msg));
        }
    }));
}

fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Runs one input in-process; `Some((signature, message))` on a panic, with the time taken.
fn run_one(target: &Target, dir: &Path, file: &Path, bytes: &[u8]) -> (Option<(String, String)>, u64) {
    let t0 = Instant::now();
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (target.run)(dir, file, bytes)));
    let ms = u64::try_from(t0.elapsed().as_millis()).unwrap_or(u64::MAX);
    let panic = r.err().map(|_| {
        LAST_PANIC.lock().ok().and_then(|mut g| g.take()).unwrap_or_else(|| ("unknown".into(), "a panic".into()))
    });
    (panic, ms)
}

/// The seeds of a target: its corpus and its regression inputs.
#[must_use]
pub fn seeds(cfg: &Config, target: &Target) -> Vec<Vec<u8>> {
    let mut files = files_in(&cfg.corpus.join(target.name));
    files.extend(files_in(&cfg.regressions.join(target.name)));
    files.iter().filter_map(|p| std::fs::read(p).ok()).collect()
}

/// The child: mutates the target's seeds for `seconds` and reports on stdout.
///
/// # Errors
/// The scratch folder cannot be prepared.
pub fn child_fuzz(target: &Target, cfg: &Config, scratch: &Path, seconds: f64) -> std::io::Result<()> {
    install_panic_hook();
    std::fs::create_dir_all(scratch)?;
    (target.setup)(scratch)?;
    let seeds = seeds(cfg, target);
    let mut m = Mutator::new(cfg.seed, target.text, cfg.max_len, &seeds);
    let file = scratch.join(target.file);
    let deadline = Instant::now() + Duration::from_secs_f64(seconds.max(0.0));
    let mut last_beat = Instant::now();
    let mut execs = 0u64;
    let mut saved: HashMap<String, usize> = HashMap::new();
    while Instant::now() < deadline {
        let picture = matches!(target.name, "image" | "chessboard");
        let mut input =
            if picture && m.rng().one_in(16) { crate::corpus::random_png(m.rng()) } else { m.mutant(&seeds) };
        if matches!(target.name, "image" | "chessboard") && !m.rng().one_in(4) {
            fix_png_crcs(&mut input);
        }
        std::fs::write(&file, &input)?;
        let (panic, ms) = run_one(target, scratch, &file, &input);
        execs += 1;
        if let Some((sig, msg)) = panic {
            let n = saved.entry(sig.clone()).or_insert(0);
            *n += 1;
            // Keep the first few inputs of each panic location, report every one.
            let path = if *n <= 3 {
                save_finding(cfg, target, Class::Panic, &input, &format!("panic at {sig}: {}", one_line(&msg, 2000)))
            } else {
                PathBuf::new()
            };
            say(&format!("panic {ms}\t{sig}\t{}\t{}", one_line(&msg, 500), path.display()));
        } else if ms >= cfg.slow_ms {
            let path = save_finding(cfg, target, Class::Slow, &input, &format!("slow: {ms} ms"));
            say(&format!("slow {ms}\t{}", path.display()));
        }
        if last_beat.elapsed() > Duration::from_millis(250) {
            say(&format!("beat {execs}"));
            last_beat = Instant::now();
        }
    }
    say(&format!("done {execs}"));
    Ok(())
}

/// The child: runs the files listed in `list` (one path a line) from index `start`.
///
/// # Errors
/// The scratch folder or the list cannot be read.
pub fn child_replay(target: &Target, cfg: &Config, scratch: &Path, list: &Path, start: usize) -> std::io::Result<()> {
    install_panic_hook();
    std::fs::create_dir_all(scratch)?;
    (target.setup)(scratch)?;
    let list = std::fs::read_to_string(list)?;
    let file = scratch.join(target.file);
    let mut execs = 0u64;
    for (i, p) in list.lines().enumerate().skip(start) {
        let input = std::fs::read(p)?;
        say(&format!("start {i}"));
        std::fs::write(&file, &input)?;
        let (panic, ms) = run_one(target, scratch, &file, &input);
        execs += 1;
        match panic {
            Some((sig, msg)) => say(&format!("panic {ms}\t{sig}\t{}\t{p}", one_line(&msg, 500))),
            None if ms >= cfg.slow_ms => say(&format!("slow {ms}\t{p}")),
            None => say(&format!("ok {i} {ms}")),
        }
    }
    say(&format!("done {execs}"));
    Ok(())
}

// --------------------------------------------------------------- parent side

enum Event {
    Line(String),
    Eof,
}

struct Running {
    child: Child,
    events: mpsc::Receiver<Event>,
    stderr: std::thread::JoinHandle<String>,
}

fn spawn(cfg: &Config, args: &[String]) -> std::io::Result<Running> {
    let exe = std::env::current_exe()?;
    let mut cmd = if cfg.mem_mb > 0 && Path::new("/bin/sh").exists() {
        let mut c = Command::new("/bin/sh");
        c.arg("-c").arg(format!("ulimit -v {} && exec \"$0\" \"$@\"", cfg.mem_mb.saturating_mul(1024))).arg(&exe);
        c
    } else {
        Command::new(&exe)
    };
    cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn()?;
    let stdout = child.stdout.take().ok_or_else(|| std::io::Error::other("no stdout"))?;
    let mut stderr_pipe = child.stderr.take().ok_or_else(|| std::io::Error::other("no stderr"))?;
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            match line {
                Ok(l) => {
                    if tx.send(Event::Line(l)).is_err() {
                        return;
                    }
                }
                Err(_) => break,
            }
        }
        let _ = tx.send(Event::Eof);
    });
    let stderr = std::thread::spawn(move || {
        // Keep the last 16 KB: the runtime's abort message is at the end.
        let mut tail: Vec<u8> = Vec::new();
        let mut buf = [0u8; 4096];
        while let Ok(n) = stderr_pipe.read(&mut buf) {
            if n == 0 {
                break;
            }
            tail.extend_from_slice(&buf[..n]);
            if tail.len() > 16384 {
                tail.drain(..tail.len() - 16384);
            }
        }
        String::from_utf8_lossy(&tail).into_owned()
    });
    Ok(Running { child, events: rx, stderr })
}

/// How a child ended, from its status and the tail of its stderr.
fn classify_exit(status: std::process::ExitStatus, stderr: &str) -> (Class, String) {
    use std::os::unix::process::ExitStatusExt;
    let first = |needle: &str| stderr.lines().find(|l| l.contains(needle)).map(|l| one_line(l, 300));
    if let Some(l) = first("overflowed its stack") {
        return (Class::StackOverflow, l);
    }
    if let Some(l) = first("memory allocation of").or_else(|| first("out of memory")) {
        return (Class::OutOfMemory, l);
    }
    let how = match status.signal() {
        Some(s) => format!("killed by signal {s}"),
        None => format!("exit status {}", status.code().unwrap_or(-1)),
    };
    let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).map(|l| one_line(l, 300)).unwrap_or_default();
    (Class::Abort, if last.is_empty() { how } else { format!("{how}: {last}") })
}

struct Tally {
    by_key: BTreeMap<(Class, String), Finding>,
    /// Print each new finding on stderr.
    verbose: bool,
    target: &'static str,
}

impl Tally {
    fn new(cfg: &Config, target: &Target) -> Self {
        Tally { by_key: BTreeMap::new(), verbose: cfg.verbose, target: target.name }
    }

    fn add(&mut self, class: Class, signature: String, message: String, input: PathBuf, ms: u64) {
        let (verbose, target) = (self.verbose, self.target);
        let e = self.by_key.entry((class, signature.clone())).or_insert_with(|| {
            if verbose {
                eprintln!("  {target}: {} at {signature}: {message} [{}]", class.name(), input.display());
            }
            Finding { class, signature, message, input: input.clone(), count: 0, ms: 0 }
        });
        e.count += 1;
        e.ms = e.ms.max(ms);
        if e.input.as_os_str().is_empty() {
            e.input = input;
        }
    }
}

/// What one child did, seen from the parent.
struct ChildEnd {
    execs: u64,
    /// The child ended by itself after `done`.
    finished: bool,
    /// Replay: the index of the input running when it ended (for an abort or hang).
    current: Option<usize>,
}

fn parse_event(line: &str, tally: &mut Tally, cfg: &Config, end: &mut ChildEnd) {
    let (kind, rest) = line.split_once(' ').unwrap_or((line, ""));
    match kind {
        "beat" => end.execs = rest.trim().parse().unwrap_or(end.execs),
        "done" => {
            end.execs = rest.trim().parse().unwrap_or(end.execs);
            end.finished = true;
        }
        "start" => {
            end.current = rest.trim().parse().ok();
            end.execs += 1;
        }
        "ok" => {}
        "panic" => {
            let mut parts = rest.splitn(4, '\t');
            let ms = parts.next().and_then(|s| s.parse().ok()).unwrap_or(0);
            let sig = parts.next().unwrap_or("").to_string();
            let msg = parts.next().unwrap_or("").to_string();
            let file = PathBuf::from(parts.next().unwrap_or(""));
            tally.add(Class::Panic, sig, msg, file, ms);
        }
        "slow" => {
            let mut parts = rest.splitn(2, '\t');
            let ms: u64 = parts.next().and_then(|s| s.parse().ok()).unwrap_or(0);
            let file = PathBuf::from(parts.next().unwrap_or(""));
            tally.add(Class::Slow, format!(">= {} ms", cfg.slow_ms), format!("{ms} ms"), file, ms);
        }
        _ => {}
    }
}

/// Watches one child to its end; on an abort or hang returns the class and message.
fn watch(run: Running, cfg: &Config, tally: &mut Tally) -> (ChildEnd, Option<(Class, String)>) {
    let Running { mut child, events, stderr } = run;
    let mut end = ChildEnd { execs: 0, finished: false, current: None };
    let mut hung = false;
    loop {
        match events.recv_timeout(Duration::from_millis(cfg.hang_ms)) {
            Ok(Event::Line(l)) => parse_event(&l, tally, cfg, &mut end),
            Ok(Event::Eof) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                hung = true;
                let _ = child.kill();
                break;
            }
        }
    }
    let status = child.wait();
    let err_text = stderr.join().unwrap_or_default();
    if hung {
        return (end, Some((Class::Timeout, format!("no progress for {} ms", cfg.hang_ms))));
    }
    match status {
        Ok(s) if s.success() && end.finished => (end, None),
        Ok(s) => {
            let c = classify_exit(s, &err_text);
            (end, Some(c))
        }
        Err(e) => (end, Some((Class::Abort, format!("cannot wait for the child: {e}")))),
    }
}

fn common_args(target: &Target, cfg: &Config, scratch: &Path) -> Vec<String> {
    vec![
        "--child".into(),
        "--target".into(),
        target.name.into(),
        "--scratch".into(),
        scratch.display().to_string(),
        "--corpus".into(),
        cfg.corpus.display().to_string(),
        "--regressions".into(),
        cfg.regressions.display().to_string(),
        "--crashes".into(),
        cfg.crashes.display().to_string(),
        "--slow-ms".into(),
        cfg.slow_ms.to_string(),
        "--max-len".into(),
        cfg.max_len.to_string(),
    ]
}

/// Fuzzes `target` for `seconds`, restarting the child after each abort or hang.
///
/// # Errors
/// A child cannot be started.
pub fn fuzz(target: &Target, cfg: &Config, seconds: f64) -> std::io::Result<Report> {
    let t0 = Instant::now();
    let root = scratch_root();
    let mut tally = Tally::new(cfg, target);
    let mut report = Report { target: target.name.into(), ..Report::default() };
    let mut seed = cfg.seed ^ fnv64(target.name.as_bytes());
    loop {
        let left = seconds - t0.elapsed().as_secs_f64();
        if left < 0.05 {
            break;
        }
        let scratch = root.join(format!("{}-{}", target.name, report.children));
        let mut args = common_args(target, cfg, &scratch);
        args.extend(["--seed".into(), seed.to_string(), "--seconds".into(), format!("{left:.3}")]);
        let run = spawn(cfg, &args)?;
        report.children += 1;
        let (end, bad) = watch(run, cfg, &mut tally);
        report.execs += end.execs;
        if let Some((class, msg)) = bad {
            // The input the child was running is the target's file in its scratch folder.
            let bytes = std::fs::read(scratch.join(target.file)).unwrap_or_default();
            let path = save_finding(cfg, target, class, &bytes, &format!("{}: {msg}", class.name()));
            let sig = if class == Class::Abort { msg.clone() } else { class.name().to_string() };
            tally.add(class, sig, msg, path, 0);
            report.execs += 1;
        }
        let _ = std::fs::remove_dir_all(&scratch);
        seed = seed.wrapping_add(0x9e37_79b9);
    }
    let _ = std::fs::remove_dir(&root);
    report.seconds = t0.elapsed().as_secs_f64();
    report.findings = tally.by_key.into_values().collect();
    Ok(report)
}

/// Runs each of `files` once through `target` (in children, as [`fuzz`] does).
///
/// # Errors
/// A child cannot be started or the file list cannot be written.
pub fn replay(target: &Target, cfg: &Config, files: &[PathBuf]) -> std::io::Result<Report> {
    let t0 = Instant::now();
    let root = scratch_root();
    std::fs::create_dir_all(&root)?;
    let list = root.join(format!("{}.list", target.name));
    let abs: Vec<String> =
        files.iter().map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()).display().to_string()).collect();
    std::fs::write(&list, abs.join("\n"))?;
    let mut tally = Tally::new(cfg, target);
    let mut report = Report { target: target.name.into(), ..Report::default() };
    let mut start = 0usize;
    while start < files.len() {
        let scratch = root.join(format!("{}-replay-{}", target.name, report.children));
        let mut args = common_args(target, cfg, &scratch);
        args.extend(["--replay-list".into(), list.display().to_string(), "--start".into(), start.to_string()]);
        let run = spawn(cfg, &args)?;
        report.children += 1;
        let (end, bad) = watch(run, cfg, &mut tally);
        report.execs += end.execs;
        let _ = std::fs::remove_dir_all(&scratch);
        match bad {
            None => break,
            Some((class, msg)) => {
                let i = end.current.unwrap_or(start);
                let sig = if class == Class::Abort { msg.clone() } else { class.name().to_string() };
                tally.add(class, sig, msg, files.get(i).cloned().unwrap_or_default(), 0);
                start = i + 1;
            }
        }
    }
    let _ = std::fs::remove_file(&list);
    let _ = std::fs::remove_dir(&root);
    report.seconds = t0.elapsed().as_secs_f64();
    report.findings = tally.by_key.into_values().collect();
    Ok(report)
}
