//! The `gearforge` command line.
//!
//! Exit codes: 0 success, 1 the model or a check is wrong, 2 usage errors. Data goes to stdout,
//! diagnostics to stderr.

use clap::{Parser, Subcommand, ValueEnum};
use gearforge::Project;
use gearforge::codegen::{self, Backend, GeneratedFile, Precision};
use gearforge::core::model::Projection;
use gearforge::core::reduce;
use gearforge::core::timing;
use gearforge::job;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "gearforge",
    version,
    about = "Model-based design of adaptive sliding-mode tracking controllers for gear trains"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load and validate a model (every stage's checks), print a summary.
    Check {
        /// The model file (YAML).
        model: PathBuf,
    },
    /// Design the controller and print every number with the key that gave it or the rule
    /// that chose it, and the design's warnings.
    Design {
        /// The model file (YAML).
        model: PathBuf,
    },
    /// Derive the normal form (5) and the unknown-parameter structure.
    Derive {
        /// The model file (YAML).
        model: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value_t = DeriveFormat::Text)]
        format: DeriveFormat,
        /// Also print where the time went, stage by stage, on standard error.
        #[arg(long)]
        timings: bool,
    },
    /// The main job, end to end: check, derivation report, design, C and Rust sources,
    /// simulations with CSV and SVG for every scenario, SIL verification, a summary.
    Run {
        /// The model file (YAML).
        model: PathBuf,
        /// The output folder (replaced only when every stage succeeds).
        #[arg(long)]
        out: PathBuf,
    },
    /// Run one scenario many times, sampling the unknown parameters over their ranges (or at
    /// every corner of their box), on all cores; report the spread of the tracking error and
    /// the throughput.
    Sweep {
        /// The model file (YAML).
        model: PathBuf,
        /// The scenario.
        #[arg(long)]
        scenario: String,
        /// Number of runs (run 0 is the scenario as written), 1 to 100000.
        #[arg(long, default_value_t = 64,
              value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_SWEEP_RUNS))]
        runs: usize,
        /// Seed of the parameter samples.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Run the scenario as written and at every corner of the box of the unknown parameters
        /// it gives no true value (2^p runs for p of them, up to 10), instead of sampling.
        #[arg(long, conflicts_with_all = ["runs", "seed"])]
        corners: bool,
        /// Output format.
        #[arg(long, value_enum, default_value_t = SimFormat::Text)]
        format: SimFormat,
    },
    /// Simulate scenarios in closed loop with the reference controller.
    Simulate {
        /// The model file (YAML).
        model: PathBuf,
        /// The scenario to run (default: every scenario).
        #[arg(long)]
        scenario: Option<String>,
        /// Write the trace as CSV (one scenario only).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Write SVG plots of error, reference and output, input (with the verdict's limit
        /// cycle), and estimates (one scenario only).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Keep every k-th sample in the CSV and plots, k >= 1 (default: at most about 20000
        /// rows).
        #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
        every: Option<usize>,
        /// Override the projection of every scenario (`none` is the printed law).
        #[arg(long, value_enum)]
        projection: Option<ProjectionArg>,
        /// Metrics format.
        #[arg(long, value_enum, default_value_t = SimFormat::Text)]
        format: SimFormat,
    },
    /// Generate controller source (C: <model>.h and <model>.c; Rust: <model>.rs) into a folder.
    Generate {
        /// The model file (YAML).
        model: PathBuf,
        /// The target language (a code generation backend).
        #[arg(long, value_parser = backend_names())]
        lang: String,
        /// The floating-point type of the generated code.
        #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
        precision: PrecisionArg,
        /// The output folder (created if missing); nothing is written outside it.
        #[arg(long)]
        out: PathBuf,
    },
    /// Verify the generated C against the reference controller: replay of recorded inputs
    /// (f64 and f32) and closed-loop runs in the simulator, for every scenario.
    Verify {
        /// The model file (YAML).
        model: PathBuf,
        /// The scenario to verify (default: every scenario).
        #[arg(long)]
        scenario: Option<String>,
        /// Also replay on an emulated processor (cross compiler and qemu needed): the generated
        /// C bit for bit against the host, with its size, stack and instructions per step.
        #[arg(long, value_parser = target_names())]
        target: Option<String>,
    },
}

/// The `--target` values: the processors of `gearforge::target::TARGETS`.
fn target_names() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(
        gearforge::target::TARGETS
            .iter()
            .map(|t| clap::builder::PossibleValue::new(t.name).help(t.description)),
    )
}

/// The `--lang` values: the names of the code generation backends, and `fmu`.
fn backend_names() -> clap::builder::PossibleValuesParser {
    clap::builder::PossibleValuesParser::new(
        codegen::backends()
            .iter()
            .map(|b| clap::builder::PossibleValue::new(b.name()).help(b.description()))
            .chain(std::iter::once(
                clap::builder::PossibleValue::new("fmu")
                    .help("an FMI 2.0 Co-Simulation FMU of the controller (f64, built with cc)"),
            )),
    )
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PrecisionArg {
    F32,
    F64,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ProjectionArg {
    Auto,
    None,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SimFormat {
    Text,
    Json,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum DeriveFormat {
    Text,
    Json,
    Latex,
}

/// A failure: the one-line cause, then the located details; `output` is the report the
/// command still prints on stdout (a verdict that failed is shown in full).
struct Failure {
    cause: String,
    details: Vec<String>,
    output: String,
}

impl<E: Into<gearforge::Error>> From<E> for Failure {
    fn from(e: E) -> Failure {
        let e: gearforge::Error = e.into();
        Failure {
            cause: e.cause(),
            details: e.details(),
            output: String::new(),
        }
    }
}

impl Failure {
    /// A failure with only a cause.
    fn new(cause: String) -> Failure {
        Failure {
            cause,
            details: vec![],
            output: String::new(),
        }
    }

    /// The failure, with `output` printed on stdout before it.
    fn after(mut self, output: String) -> Failure {
        self.output = output;
        self
    }
}

/// The model at `path`, loaded for the rest of the process: it is never dropped, because
/// freeing a long train's derivation (thousands of expressions) took a tenth of `derive`'s time
/// at exit, and the process ends right after.
fn load(path: &Path) -> Result<&'static mut Project, Failure> {
    Ok(Box::leak(Box::new(Project::from_path(path)?)))
}

fn simulate_cmd(
    path: &Path,
    scenario: Option<String>,
    csv: Option<PathBuf>,
    plot: Option<PathBuf>,
    every: Option<usize>,
    projection: Option<ProjectionArg>,
    format: SimFormat,
) -> Result<String, Failure> {
    let project = load(path)?;
    if let Some(p) = projection {
        project.set_projection(match p {
            ProjectionArg::Auto => Projection::Auto,
            ProjectionArg::None => Projection::None,
        });
    }
    project.derivation()?;
    let names = project.select(scenario.as_deref())?;
    if names.len() != 1 && (csv.is_some() || plot.is_some()) {
        return Err(Failure::new(
            "--csv and --plot need one scenario: pass --scenario NAME".into(),
        ));
    }
    let mut report = Vec::new();
    let mut text = String::new();
    let mut lost = Vec::new();
    for name in &names {
        let (setup, trace) = gearforge::simulate(project, name, every)?;
        let verdict = setup.judge(&trace);
        if !verdict.passed() {
            lost.push((format!("scenario {name}"), verdict.to_string()));
        }
        if let Some(p) = &csv {
            write_one(p, job::csv(&trace))?;
        }
        if let Some(p) = &plot {
            write_one(p, job::svg(project, name, &trace, &verdict))?;
        }
        text.push_str(&job::simulation_text(name, &setup, &trace, &verdict));
        if let Some(h) = job::gap_hint(project, name, &verdict) {
            text.push_str(&format!("  {h}\n"));
        }
        report.push(serde_json::json!({
            "scenario": name,
            "diverged_at": trace.diverged_at,
            "metrics": trace.metrics,
            "estimates": trace.estimate_names,
            "passed": verdict.passed(),
            "verdict": verdict.to_string(),
            "limit_cycle": verdict.cycle(),
        }));
    }
    let out = match format {
        SimFormat::Text => text,
        SimFormat::Json => json_text(&report),
    };
    if lost.is_empty() {
        Ok(out)
    } else {
        Err(Failure::from(gearforge::Error::TrackingLost {
            model: project.name().to_owned(),
            lost,
        })
        .after(out))
    }
}

fn json_text(v: &impl serde::Serialize) -> String {
    let mut s = serde_json::to_string_pretty(v).unwrap_or_default();
    s.push('\n');
    s
}

fn sweep_cmd(
    path: &Path,
    scenario: &str,
    sampling: gearforge::sweep::Sampling,
    format: SimFormat,
) -> Result<String, Failure> {
    let project = load(path)?;
    let (m, d) = (project.model(), project.derivation()?);
    let failed = |e: String| Failure {
        cause: format!("the sweep of scenario `{scenario}` failed"),
        details: e.lines().map(str::to_owned).collect(),
        output: String::new(),
    };
    // The bar's length; a scenario that does not exist or cannot be swept is refused by the
    // sweep itself, with the scenario's located error.
    let runs = gearforge::sweep::planned_runs(m, scenario, sampling).unwrap_or(0);
    let bar = indicatif::ProgressBar::new(runs as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let progress = |k: usize| bar.set_position(k as u64);
    let report =
        gearforge::sweep::sweep(m, d, scenario, sampling, Some(&progress)).map_err(failed)?;
    bar.finish_and_clear();
    let at = |r: &gearforge::sweep::SweepRun| r.parameters_text(6);
    let lost: Vec<(String, String)> = report
        .runs
        .iter()
        .filter(|r| !r.passed)
        .map(|r| {
            (
                format!("scenario {scenario}, run {} ({})", r.index, at(r)),
                r.verdict.clone(),
            )
        })
        .collect();
    let done = |out: String| {
        if lost.is_empty() {
            Ok(out)
        } else {
            Err(Failure::from(gearforge::Error::TrackingLost {
                model: m.name.value.clone(),
                lost: lost.clone(),
            })
            .after(out))
        }
    };
    if let SimFormat::Json = format {
        return done(json_text(&report));
    }
    let mut late: Vec<f64> = report
        .runs
        .iter()
        .filter(|r| r.diverged_at.is_none())
        .map(|r| r.max_abs_e_after_settle)
        .collect();
    late.sort_by(f64::total_cmp);
    let q = |p: f64| {
        late.get(((late.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let diverged = report
        .runs
        .iter()
        .filter(|r| r.diverged_at.is_some())
        .count();
    let mut out = format!(
        "sweep of {}/{scenario}: {runs} runs on {} threads, {:.1} simulated s in {:.2} wall s ({:.0} simulated s per wall s)\n",
        m.name.value,
        report.threads,
        report.simulated_seconds,
        report.wall_seconds,
        report.simulated_seconds / report.wall_seconds.max(1e-9)
    );
    out.push_str(&format!(
        "  max|e| after settling: median {:.3e}, 95th percentile {:.3e}, max {:.3e}; diverged: {diverged}; failing the acceptance: {}\n",
        q(0.5),
        q(0.95),
        q(1.0),
        lost.len()
    ));
    if let Some(worst) = report.runs.iter().max_by(|a, b| {
        a.max_abs_e_after_settle
            .total_cmp(&b.max_abs_e_after_settle)
    }) {
        out.push_str(&format!("  worst run {}: {}\n", worst.index, at(worst)));
    }
    if sampling == gearforge::sweep::Sampling::Corners {
        // A handful of runs: each one, with its verdict.
        for r in &report.runs {
            out.push_str(&format!("  run {} ({}): {}\n", r.index, at(r), r.verdict));
        }
        // Where a corner loses the loop, the switching margin that keeps it, checked.
        if let Some(r) =
            gearforge::job::margin_remedy(project, d, scenario, report.runs.get(1..).unwrap_or(&[]))
        {
            out.push_str(&format!("  {r}\n"));
        }
    }
    done(out)
}

/// Writes one output file named on the command line. A regular file is replaced all or
/// nothing (through a temporary beside it); a symbolic link is followed, so the file it points
/// to is replaced and the link stays; a FIFO or device (`/dev/stdout`) is written to as it is,
/// never replaced.
fn write_one(path: &Path, contents: String) -> Result<(), Failure> {
    let cannot = |e: std::io::Error| Failure::new(format!("cannot write {}: {e}", path.display()));
    if let Ok(m) = std::fs::metadata(path)
        && !m.is_file()
        && !m.is_dir()
    {
        let mut out = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(cannot)?;
        return out
            .write_all(contents.as_bytes())
            .and_then(|()| out.flush())
            .map_err(cannot);
    }
    let resolved;
    let path = match std::fs::symlink_metadata(path) {
        // A dangling link is refused (canonicalize fails), not replaced by a file.
        Ok(m) if m.file_type().is_symlink() => {
            resolved = std::fs::canonicalize(path).map_err(cannot)?;
            resolved.as_path()
        }
        _ => path,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    codegen::write_files(dir, &[GeneratedFile::new(name, contents)])?;
    Ok(())
}

fn run(cli: Cli) -> Result<String, Failure> {
    match cli.command {
        Command::Generate {
            model,
            lang,
            precision,
            out,
        } => {
            let precision = match precision {
                PrecisionArg::F32 => Precision::F32,
                PrecisionArg::F64 => Precision::F64,
            };
            if lang == "fmu" {
                let project = load(&model)?;
                if precision == Precision::F32 {
                    return Err(Failure::new(
                        "an FMU computes in FMI's Real, a double: leave out `--precision f32`"
                            .to_owned(),
                    ));
                }
                let design = project.design()?;
                let path = gearforge::fmu::export(design, &gearforge::provenance(project), &out)
                    .map_err(|e| Failure::new(format!("cannot build the FMU: {e}")))?;
                return Ok(format!("wrote {}\n", path.display()));
            }
            let backend: &dyn Backend = codegen::backend(&lang)
                .ok_or_else(|| Failure::new(format!("no backend `{lang}`")))?;
            let files = gearforge::generate(load(&model)?, backend, precision)?;
            Ok(codegen::write_files(&out, &files)?.to_string())
        }
        Command::Verify {
            model,
            scenario,
            target,
        } => {
            let project = load(&model)?;
            let v = gearforge::verify::verify(project, scenario.as_deref())?;
            if !v.passed() {
                return Err(verification_failed(&v).after(v.to_string()));
            }
            let Some(name) = target else {
                return Ok(v.to_string());
            };
            let t = gearforge::target::find(&name)
                .ok_or_else(|| Failure::new(format!("no target `{name}`")))?;
            let tv = gearforge::target::verify(project, scenario.as_deref(), t)?;
            let text = format!("{v}\n{tv}");
            if tv.passed() {
                Ok(text)
            } else {
                Err(Failure::from(gearforge::Error::Failed {
                    model: tv.model.clone(),
                    failures: tv.failures(),
                })
                .after(text))
            }
        }
        Command::Simulate {
            model,
            scenario,
            csv,
            plot,
            every,
            projection,
            format,
        } => simulate_cmd(&model, scenario, csv, plot, every, projection, format),
        Command::Sweep {
            model,
            scenario,
            runs,
            seed,
            corners,
            format,
        } => {
            let sampling = if corners {
                gearforge::sweep::Sampling::Corners
            } else {
                gearforge::sweep::Sampling::Uniform { runs, seed }
            };
            sweep_cmd(&model, &scenario, sampling, format)
        }
        Command::Check { model } => {
            let project = load(&model)?;
            let mut text = gearforge::check(project)?.to_string();
            if let Ok(design) = project.design()
                && let Some(why) = codegen::f32_refusal(design)
            {
                if !text.ends_with('\n') {
                    text.push('\n');
                }
                text.push_str(&format!(
                    "  generated code: f64 only (f32 not generated: {why})\n"
                ));
            }
            Ok(text)
        }
        Command::Design { model } => Ok(load(&model)?.design()?.explain()),
        Command::Run { model, out } => {
            // Refused before the work, not after it: the folder could not be replaced anyway.
            codegen::replaceable_dir(&out)?;
            let job = job::run(load(&model)?)?;
            let written = codegen::replace_dir(&out, &job.files)?.written;
            let mut report = job.summary.clone();
            report.push_str(&format!(
                "\nwrote {} files into {}\n",
                written.len(),
                out.display()
            ));
            for f in &written {
                report.push_str(&format!("  {}\n", f.display()));
            }
            if job.passed() {
                Ok(report)
            } else if !job.verification.passed() {
                // Everything is written, the failure included, for the user to look at.
                Err(verification_failed(&job.verification).after(report))
            } else {
                Err(Failure::from(gearforge::Error::Failed {
                    model: job.verification.model.clone(),
                    failures: job.target_failures(),
                })
                .after(report))
            }
        }
        Command::Derive {
            model,
            format,
            timings,
        } => {
            let derive = || -> Result<String, Failure> {
                let project = load(&model)?;
                let d = project.derivation()?;
                Ok(timing::span(timing::Stage::Printing, || match format {
                    DeriveFormat::Text => reduce::to_text(d),
                    DeriveFormat::Json => reduce::to_json(d),
                    DeriveFormat::Latex => reduce::to_latex(d),
                }))
            };
            if timings {
                let (out, t) = timing::record(derive);
                let _ = write!(std::io::stderr().lock(), "{}", t.table());
                out
            } else {
                derive()
            }
        }
    }
}

fn verification_failed(v: &gearforge::verify::Verification) -> Failure {
    Failure::from(gearforge::Error::Failed {
        model: v.model.clone(),
        failures: v.failures(),
    })
}

/// The most runs `sweep` takes (each keeps its statistics in memory).
const MAX_SWEEP_RUNS: u64 = 100_000;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli) {
        Ok(out) => match write_stdout(&out) {
            Ok(()) => ExitCode::SUCCESS,
            Err(code) => code,
        },
        Err(f) => {
            // The failure is reported whether or not its partial output could be written.
            let _ = write_stdout(&f.output);
            let mut err = std::io::stderr().lock();
            let _ = writeln!(err, "error: {}", f.cause);
            for d in f.details {
                let _ = writeln!(err, "  {d}");
            }
            ExitCode::from(1)
        }
    }
}

/// Writes the command's output. A reader that went away (`| head -1`) ends the command
/// quietly with exit 1; any other write error (a full disk, `> /dev/full`) is reported on
/// standard error, exit 1. Never a panic.
fn write_stdout(text: &str) -> Result<(), ExitCode> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(ExitCode::from(1)),
        Err(e) => {
            let _ = writeln!(
                std::io::stderr().lock(),
                "error: cannot write the output: {e}"
            );
            Err(ExitCode::from(1))
        }
    }
}
