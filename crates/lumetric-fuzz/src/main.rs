//! `lumetric-fuzz`: see the library's documentation, or `lumetric-fuzz --help`.

use std::path::PathBuf;
use std::process::ExitCode;

use lumetric_fuzz::harness::{self, Config, Report};
use lumetric_fuzz::targets::{self, files_in, Target, TARGETS};

const USAGE: &str = "\
lumetric-fuzz: mutate seed inputs and run them through lumetric's readers

Usage:
  lumetric-fuzz [--target NAME|all] [--seconds S] [OPTIONS]     fuzz (S in all, split over the targets)
  lumetric-fuzz --target NAME --replay FILE|DIR...             run each input once
  lumetric-fuzz --target all --replay-corpus                   run every corpus and regression input once
  lumetric-fuzz --make-corpus DIR                              write the generated seed inputs
  lumetric-fuzz --list                                         list the targets

Options:
  --corpus DIR        seed corpus root (default fuzz/corpus)
  --regressions DIR   regression inputs root, also seeds (default fuzz/regressions)
  --crashes DIR       where findings are saved (default fuzz/crashes)
  --seed N            first seed (default 1)
  --slow-ms N         report inputs slower than this (default 1000)
  --hang-ms N         kill a child silent this long, a timeout (default 10000)
  --mem-mb N          child address-space limit, MiB, 0 for none (default 4096)
  --max-len N         largest mutant, bytes (default 1048576)
  --fail-on-slow      exit 1 on slow inputs too (a replay always does)
  --quiet             print only the summary
Exit status: 0 clean, 1 findings, 2 usage error.";

struct Args {
    cfg: Config,
    target: String,
    seconds: f64,
    replay: Vec<PathBuf>,
    replay_corpus: bool,
    fail_on_slow: bool,
    child: bool,
    scratch: Option<PathBuf>,
    replay_list: Option<PathBuf>,
    start: usize,
    make_corpus: Option<PathBuf>,
    list: bool,
}

fn parse(argv: &[String]) -> Result<Args, String> {
    let mut a = Args {
        cfg: Config::default(),
        target: "all".into(),
        seconds: 60.0,
        replay: Vec::new(),
        replay_corpus: false,
        fail_on_slow: false,
        child: false,
        scratch: None,
        replay_list: None,
        start: 0,
        make_corpus: None,
        list: false,
    };
    let mut it = argv.iter();
    let mut in_replay = false;
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().cloned().ok_or_else(|| format!("{name} needs a value"));
        let num =
            |name: &str, v: String| v.parse::<u64>().map_err(|_| format!("{name}: expected a whole number, got {v}"));
        match arg.as_str() {
            "--target" => a.target = value("--target")?,
            "--seconds" => {
                let v = value("--seconds")?;
                a.seconds = v
                    .parse()
                    .ok()
                    .filter(|s: &f64| s.is_finite() && *s >= 0.0)
                    .ok_or(format!("--seconds: expected a number of seconds, got {v}"))?;
            }
            "--corpus" => a.cfg.corpus = value("--corpus")?.into(),
            "--regressions" => a.cfg.regressions = value("--regressions")?.into(),
            "--crashes" => a.cfg.crashes = value("--crashes")?.into(),
            "--seed" => a.cfg.seed = num("--seed", value("--seed")?)?,
            "--slow-ms" => a.cfg.slow_ms = num("--slow-ms", value("--slow-ms")?)?,
            "--hang-ms" => a.cfg.hang_ms = num("--hang-ms", value("--hang-ms")?)?.max(100),
            "--mem-mb" => a.cfg.mem_mb = num("--mem-mb", value("--mem-mb")?)?,
            "--max-len" => {
                a.cfg.max_len = usize::try_from(num("--max-len", value("--max-len")?)?).map_err(|e| e.to_string())?;
            }
            "--fail-on-slow" => a.fail_on_slow = true,
            "--quiet" => a.cfg.verbose = false,
            "--replay" => in_replay = true,
            "--replay-corpus" => a.replay_corpus = true,
            "--child" => a.child = true,
            "--scratch" => a.scratch = Some(value("--scratch")?.into()),
            "--replay-list" => a.replay_list = Some(value("--replay-list")?.into()),
            "--start" => a.start = usize::try_from(num("--start", value("--start")?)?).map_err(|e| e.to_string())?,
            "--make-corpus" => a.make_corpus = Some(value("--make-corpus")?.into()),
            "--list" => a.list = true,
            "-h" | "--help" => return Err(String::new()),
            other if in_replay && !other.starts_with("--") => a.replay.push(other.into()),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if in_replay && a.replay.is_empty() {
        return Err("--replay needs files or folders".into());
    }
    Ok(a)
}

fn selected(name: &str) -> Result<Vec<&'static Target>, String> {
    if name == "all" {
        return Ok(TARGETS.iter().collect());
    }
    name.split(',')
        .map(|n| targets::find(n.trim()).ok_or_else(|| format!("unknown target {n}; --list shows them")))
        .collect()
}

fn print_report(r: &Report) {
    let status = if r.findings.is_empty() { "clean".to_string() } else { format!("{} finding(s)", r.findings.len()) };
    println!("{:<14} {:>8} inputs {:>6.1} s {:>3} child(ren)  {status}", r.target, r.execs, r.seconds, r.children);
    for f in &r.findings {
        println!(
            "    {} x{} at {}: {} ({} ms) input {}",
            f.class.name(),
            f.count,
            f.signature,
            f.message,
            f.ms,
            f.input.display()
        );
    }
}

fn run(a: &Args) -> Result<bool, String> {
    if a.list {
        for t in TARGETS {
            println!("{:<14} {}", t.name, t.about);
        }
        return Ok(true);
    }
    if let Some(dir) = &a.make_corpus {
        lumetric_fuzz::corpus::make(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        println!("seed inputs written under {}", dir.display());
        return Ok(true);
    }
    let targets = selected(&a.target)?;
    if a.child {
        let [t] = targets.as_slice() else { return Err("--child takes one target".into()) };
        let scratch = a.scratch.clone().ok_or("--child needs --scratch")?;
        let r = match &a.replay_list {
            Some(list) => harness::child_replay(t, &a.cfg, &scratch, list, a.start),
            None => harness::child_fuzz(t, &a.cfg, &scratch, a.seconds),
        };
        r.map_err(|e| format!("{}: {e}", scratch.display()))?;
        return Ok(true);
    }
    let mut reports = Vec::new();
    if a.replay_corpus || !a.replay.is_empty() {
        for t in &targets {
            let mut files = Vec::new();
            if a.replay_corpus {
                files.extend(files_in(&a.cfg.corpus.join(t.name)));
                files.extend(files_in(&a.cfg.regressions.join(t.name)));
            }
            for p in &a.replay {
                if p.is_dir() {
                    files.extend(files_in(p));
                } else {
                    files.push(p.clone());
                }
            }
            if files.is_empty() {
                continue;
            }
            let r = harness::replay(t, &a.cfg, &files).map_err(|e| format!("{}: {e}", t.name))?;
            print_report(&r);
            reports.push(r);
        }
        let bad = reports.iter().filter(|r| r.failed(true)).count();
        let n: u64 = reports.iter().map(|r| r.execs).sum();
        println!("replay: {n} inputs over {} targets, {bad} target(s) with findings", reports.len());
        return Ok(bad == 0);
    }
    let per = a.seconds / targets.len().max(1) as f64;
    for t in &targets {
        let r = harness::fuzz(t, &a.cfg, per).map_err(|e| format!("{}: {e}", t.name))?;
        print_report(&r);
        reports.push(r);
    }
    let bad = reports.iter().filter(|r| r.failed(a.fail_on_slow)).count();
    let n: u64 = reports.iter().map(|r| r.execs).sum();
    println!(
        "fuzz: {n} inputs over {} targets in {:.0} s, {bad} target(s) with findings{}",
        reports.len(),
        reports.iter().map(|r| r.seconds).sum::<f64>(),
        if bad > 0 { format!(" (saved under {})", a.cfg.crashes.display()) } else { String::new() }
    );
    Ok(bad == 0)
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let args = match parse(&argv) {
        Ok(a) => a,
        Err(e) if e.is_empty() => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("error: {e}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
