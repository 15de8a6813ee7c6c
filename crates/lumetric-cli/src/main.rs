//! `lumetric`: structured light and multi-view imaging to trusted 3D measurements.

mod calib_rig;
mod calib_stereo;
mod calibrate;
mod decode;
mod demo;
mod demo_hdr;
mod demo_integral;
mod devices;
mod formats;
mod hdr;
mod inspect;
mod integral;
mod integral_depth;
mod outdir;
mod patterns;
mod reconstruct;
mod reconstruct_stereo;
mod report;
mod scan;
mod scan_calibration;
mod simulate;
mod util;
// Codes that survive global light (issue 11).
mod global_codes;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// lumetric: coded light → correspondences → metric point clouds, meshes, and height maps with uncertainty.
#[derive(Debug, Parser)]
#[command(
    name = "lumetric",
    version,
    about = "lumetric: coded light → metric point clouds, meshes, and height maps with uncertainty",
    long_about = None,
    after_help = EXIT_CODES
)]
struct Cli {
    /// Print the command's summary as one JSON object on standard output (with `elapsed_s`)
    /// instead of the human lines; warnings and errors stay on standard error.
    #[arg(long, global = true)]
    json: bool,
    /// Raise or lower one resource limit, NAME=VALUE (repeatable), e.g. `--limit views=100000`.
    /// The names and defaults are in the README's "Limits" section; `LUMETRIC_LIMIT_NAME=VALUE` does the same.
    #[arg(long = "limit", global = true, value_name = "NAME=VALUE")]
    limit: Vec<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the built-in Gray-code scan (or, with --phase, the step-height inspection) on the virtual rig.
    Demo(demo::DemoArgs),
    /// Calibrate: camera and projector (chessboard + Gray code), projector response and LUT, height sensitivity dz/dφ.
    #[command(subcommand)]
    Calibrate(calibrate::CalibrateCommand),
    /// Write Gray-code or phase projector patterns and the capture.toml that describes them.
    Patterns(patterns::PatternsArgs),
    /// Decode a capture folder into projector-coordinate maps (float TIFF + previews).
    Decode(decode::DecodeArgs),
    /// Height above a flat reference from two phase captures, with a σ map.
    Height(inspect::HeightArgs),
    /// Step height between two regions of height maps, with its confidence interval and verdict.
    Measure(inspect::MeasureArgs),
    /// Triangulate decoded maps with a calibrated rig into a point cloud, mesh and depth map.
    Reconstruct(reconstruct::ReconstructArgs),
    /// Integral imaging: reconstruct elemental images at any range, range targets, make range maps.
    #[command(subcommand)]
    Integral(integral::IntegralCommand),
    /// Simulate a Gray-code or phase capture of a built-in scene (frames, capture.toml, rig.toml, truth).
    Simulate(simulate::SimulateArgs),
    /// HDR SMISS: calibrate the coaxial camera and build the projector weight map (weights.tiff).
    #[command(subcommand)]
    Hdr(hdr::HdrCommand),
    /// Project every pattern on a projector, capture each frame, write a capture folder (--virtual: the simulator).
    Scan(Box<scan::ScanArgs>),
    /// List the displays and cameras found (and the backends not compiled in).
    Devices(devices::DevicesArgs),
}

/// The exit codes, shown by `lumetric --help` and in the README.
const EXIT_CODES: &str = "Exit codes: 0 success; 1 the command failed (bad input, a limit, a numerical failure: \
one line on standard error names the file or flag); 2 the command line is wrong (unknown flag, missing or \
malformed value); 130 interrupted (nothing was written). `measure` with a verdict: 2 FAIL, 3 INDETERMINATE \
(see `lumetric measure --help`).";

/// The command line with negative numbers accepted after a space everywhere: a
/// number (`--square -75`) and a list that starts with one (`--z-range-mm -5,10`).
fn command_line() -> clap::Command {
    fn allow_negative(c: clap::Command) -> clap::Command {
        let lists: Vec<String> =
            c.get_arguments().filter(|a| a.get_value_delimiter().is_some()).map(|a| a.get_id().to_string()).collect();
        let mut c = c.allow_negative_numbers(true);
        for id in lists {
            c = c.mut_arg(id, |a| a.allow_hyphen_values(true));
        }
        c.mut_subcommands(allow_negative)
    }
    allow_negative(Cli::command()).mut_subcommand("scan", scan::optional_board)
}

fn run() -> anyhow::Result<()> {
    let matches = command_line().try_get_matches().unwrap_or_else(|e| usage_exit(&e));
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| usage_exit(&e));
    let mut limits = lumetric::limits::Limits::from_env()?;
    for setting in &cli.limit {
        limits.apply(setting)?;
    }
    lumetric::limits::set(limits);
    lumetric::io::atomic::set_sync(outdir::sync_from_env()?);
    outdir::install_signal_cleanup();
    util::start(cli.json);
    util::install_progress_sink();
    match &cli.command {
        Command::Patterns(a) => patterns::run(a),
        Command::Calibrate(c) => calibrate::run(c),
        Command::Decode(a) => decode::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Reconstruct(a) => reconstruct::run(a),
        Command::Height(a) => inspect::height(a),
        Command::Measure(a) => inspect::measure(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Integral(c) => integral::run(c),
        Command::Hdr(c) => hdr::run(c),
        Command::Scan(a) => scan::run(a),
        Command::Devices(a) => devices::run(a),
    }?;
    util::print_summary()
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// Exits on a command-line error: help and version as clap prints them, any other
/// error as one line (its first, plus where to look), with clap's exit status 2.
fn usage_exit(e: &clap::Error) -> ! {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        e.exit();
    }
    let text = e.to_string();
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("error: invalid command line");
    eprintln!("{} (see --help)", cut_middle(first.trim_end(), MAX_MESSAGE));
    std::process::exit(2);
}

/// The most characters an error message prints; longer ones are cut in the middle.
const MAX_MESSAGE: usize = 600;

/// One line: the chain of causes joined, most specific last, each cause once,
/// newlines folded and a very long message cut in the middle.
fn one_line(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let text: String = cause.to_string().split_whitespace().collect::<Vec<_>>().join(" ");
        if text.is_empty() || msg.contains(&text) {
            continue;
        }
        // A context that repeats the start of its cause's text: keep the longer one.
        if !msg.is_empty() && text.contains(msg.as_str()) {
            msg = text;
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&text);
    }
    cut_middle(&msg, MAX_MESSAGE)
}

/// `s` if it has at most `max` characters, else its head and tail around "…".
fn cut_middle(s: &str, max: usize) -> String {
    let n = s.chars().count();
    if n <= max {
        return s.to_string();
    }
    let head: String = s.chars().take(max * 2 / 3).collect();
    let tail: String = s.chars().skip(n - max / 3).collect();
    format!("{head} … ({} characters cut) … {tail}", n - head.chars().count() - tail.chars().count())
}

/// One vocabulary (issue 12 item 8): each concept's flag, with the old spellings that
/// stay as hidden aliases so scripts written against them keep working.
pub const RENAMED: &[(&str, &[&str])] = &[
    ("--projector-px", &["--projector", "--projector-size"]),
    ("--repeats", &["--repeat"]),
    ("--shadow-dn", &["--shadow"]),
    ("--contrast-dn", &["--contrast"]),
    ("--min-modulation-dn", &["--min-modulation"]),
    ("--noise-dn", &["--sigma-i"]),
    ("--window-px", &["--window"]),
    ("--hdr-ratio", &["--ratio"]),
    ("--target-fraction", &["--target"]),
    ("--separation-period-px", &["--separation-period"]),
    ("--max-ray-gap", &["--max-ray-gap-mm"]),
    ("--z-range", &["--z-range-mm"]),
    ("--range-m", &["--z-range"]),
    ("--plane-z-m", &["--plane-z"]),
];

/// Old spellings that another subcommand keeps with another meaning: `integral
/// corrections --target` is a rectangle (`hdr weightmap --target-fraction` a level);
/// `reconstruct --z-range` is in rig units (`integral … --range-m` in metres).
pub const OTHER_MEANING: &[(&str, &str)] = &[("integral corrections", "--target"), ("reconstruct", "--z-range")];

/// Flags that are not a quantity though their help names a unit (`--formats` lists files
/// and says which unit they hold).
pub const NOT_A_QUANTITY: &[(&str, &str)] = &[("reconstruct", "formats")];

/// Flags whose unit is the user's (no unit in the name): lengths in the rig's or the
/// board's unit, which the rig file or the user chooses.
pub const USER_UNIT: &[(&str, &str)] = &[
    ("reconstruct", "max-ray-gap"),
    ("reconstruct", "z-range"),
    ("calibrate rig", "square"),
    ("calibrate rig", "marker"),
    ("calibrate camera", "square"),
    ("calibrate camera", "marker"),
    ("calibrate stereo", "square"),
    ("calibrate stereo", "marker"),
    ("scan", "square"),
    ("scan", "marker"),
];

#[cfg(test)]
mod tests {
    use super::*;

    /// Every leaf subcommand with its path (`calibrate rig`), global flags propagated.
    fn leaves() -> Vec<(String, clap::Command)> {
        fn walk(prefix: &str, c: &clap::Command, out: &mut Vec<(String, clap::Command)>) {
            for sub in c.get_subcommands().filter(|s| s.get_name() != "help") {
                let name = format!("{prefix}{}", sub.get_name()).trim().to_string();
                if sub.has_subcommands() {
                    walk(&format!("{name} "), sub, out);
                } else {
                    out.push((name, sub.clone()));
                }
            }
        }
        let mut root = command_line();
        root.build();
        let mut out = Vec::new();
        walk("", &root, &mut out);
        out
    }

    #[test]
    fn every_subcommand_takes_json() {
        let leaves = leaves();
        assert!(leaves.len() >= 18, "{} leaves", leaves.len());
        for (name, c) in &leaves {
            assert!(c.get_arguments().any(|a| a.get_long() == Some("json")), "`lumetric {name}` lacks --json");
        }
    }

    #[test]
    fn flag_spellings_agree() {
        let mut wrong = Vec::new();
        for (name, c) in leaves() {
            for a in c.get_arguments() {
                let Some(long) = a.get_long() else { continue };
                let dashed = format!("--{long}");
                // An old spelling is never a flag's name, only a hidden alias of the new one.
                for (new, old) in RENAMED {
                    let other = OTHER_MEANING.contains(&(name.as_str(), dashed.as_str()));
                    if !other && old.contains(&dashed.as_str()) {
                        wrong.push(format!("`lumetric {name} {dashed}` is the old spelling of {new}"));
                    }
                    if dashed == *new {
                        let aliases: Vec<&str> = a.get_all_aliases().unwrap_or_default();
                        let visible: Vec<&str> = a.get_visible_aliases().unwrap_or_default();
                        if !(visible.is_empty()) {
                            wrong.push(format!("`lumetric {name} --{long}` shows aliases {visible:?}"));
                        }
                        for o in old.iter() {
                            if !(aliases.contains(&&o[2..])) {
                                wrong.push(format!("`lumetric {name} {dashed}` lost its old spelling {o}"));
                            }
                        }
                    }
                }
                // A fixed unit named in the help is in the flag's name too.
                let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
                let takes_value = a.get_num_args().is_some_and(|n| n.takes_values());
                let key = (name.as_str(), long);
                if !takes_value || USER_UNIT.contains(&key) || NOT_A_QUANTITY.contains(&key) {
                    continue;
                }
                for (word, suffix) in
                    [("grey levels", "-dn"), ("µm", "-um"), (", mm", "-mm"), ("metres", "-m"), ("degrees", "-deg")]
                {
                    let named = long.ends_with(suffix) || long.contains(&format!("{suffix}-"));
                    if help.contains(word) && !named {
                        wrong.push(format!(
                            "`lumetric {name} --{long}`: its help says {word:?}, its name lacks {suffix}: {help}"
                        ));
                    }
                }
            }
        }
        assert!(wrong.is_empty(), "{} flags break the vocabulary:\n{}", wrong.len(), wrong.join("\n"));
    }

    #[test]
    fn old_spellings_still_parse() {
        let parse = |args: &[&str]| command_line().try_get_matches_from(args).map(|_| ()).map_err(|e| e.to_string());
        parse(&["lumetric", "patterns", "--projector", "64x32", "--out", "x"]).expect("--projector");
        parse(&["lumetric", "decode", "d", "--out", "o", "--repeat", "3", "--shadow", "4", "--contrast", "2"])
            .expect("decode");
        parse(&[
            "lumetric",
            "reconstruct",
            "d",
            "--rig",
            "r",
            "--out",
            "o",
            "--projector-size",
            "8x8",
            "--z-range-mm",
            "-5,10",
        ])
        .expect("reconstruct");
        parse(&["lumetric", "height", "h", "--reference", "r", "--sigma-i", "2", "--out", "o"]).expect("height");
        parse(&["lumetric", "hdr", "calibrate-coaxial", "--virtual", "--ratio", "400", "--out", "o"]).expect("hdr");
    }

    #[test]
    fn each_cause_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory (os error 2)");
        let e = anyhow::Error::new(io).context("a.toml: cannot read: No such file or directory (os error 2)");
        assert_eq!(one_line(&e), "a.toml: cannot read: No such file or directory (os error 2)");
        let e = anyhow::anyhow!("disk full").context("x.png: cannot write");
        assert_eq!(one_line(&e), "x.png: cannot write: disk full");
        let e = anyhow::anyhow!("TOML parse error at line 1\n  |\n1 | a = \n  |    ^\nexpected value");
        assert!(!one_line(&e).contains('\n'));
    }

    #[test]
    fn long_messages_are_cut() {
        let long = "x".repeat(1_000_000);
        let m = one_line(&anyhow::anyhow!("{long}"));
        assert!(m.len() < 1000 && m.contains("characters cut"), "{}", m.len());
    }
}
