//! The `gearforge` command line.
//!
//! Exit codes: 0 success, 1 the model or a check is wrong, 2 usage errors. Data goes to stdout,
//! diagnostics to stderr.

use clap::{Parser, Subcommand, ValueEnum};
use gearforge::core::model::{self, Model, ModelErrors};
use gearforge::core::reduce;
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
    /// Derive the normal form (5) and the unknown-parameter structure.
    Derive {
        /// The model file (YAML).
        model: PathBuf,
        /// Output format.
        #[arg(long, value_enum, default_value_t = DeriveFormat::Text)]
        format: DeriveFormat,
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
    /// Run one scenario many times, sampling the unknown parameters over their ranges, on all
    /// cores; report the spread of the tracking error and the throughput.
    Sweep {
        /// The model file (YAML).
        model: PathBuf,
        /// The scenario.
        #[arg(long)]
        scenario: String,
        /// Number of runs (run 0 is the scenario as written).
        #[arg(long, default_value_t = 64)]
        runs: usize,
        /// Seed of the parameter samples.
        #[arg(long, default_value_t = 1)]
        seed: u64,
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
        /// Write SVG plots of error, reference and output, and estimates (one scenario only).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Keep every k-th sample in the CSV and plots (default: at most about 20000 rows).
        #[arg(long)]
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
        /// The target language.
        #[arg(long, value_enum)]
        lang: LangArg,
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
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum LangArg {
    C,
    Rust,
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

/// A failure: the one-line cause, then the located details.
pub(crate) struct Failure {
    cause: String,
    details: Vec<String>,
}

impl Failure {
    fn from_errors(cause: &str, errors: &ModelErrors) -> Failure {
        Failure {
            cause: cause.to_owned(),
            details: errors.iter().map(|e| e.to_string()).collect(),
        }
    }
}

fn load(path: &Path) -> Result<Model, Failure> {
    model::load(path).map_err(|e| {
        let n = e.len();
        Failure::from_errors(
            &format!(
                "{} is not a valid model ({n} error{})",
                path.display(),
                if n == 1 { "" } else { "s" }
            ),
            &e,
        )
    })
}

fn derive(m: &Model) -> Result<reduce::Derivation, Failure> {
    reduce::derive(m).map_err(|e| {
        Failure::from_errors(
            &format!(
                "the normal form of model `{}` cannot be derived",
                m.name.value
            ),
            &e,
        )
    })
}

fn check(path: &Path) -> Result<String, Failure> {
    check_model(path).map(|(_, _, summary)| summary)
}

/// Loads, derives and runs every later stage's checks; the model, its derivation and the
/// summary `check` prints.
fn check_model(path: &Path) -> Result<(Model, reduce::Derivation, String), Failure> {
    let m = load(path)?;
    let d = derive(&m)?;
    // Every later stage's checks: the design, and each scenario's set-up.
    let design = generate_cmd::design(&m, &d)?;
    for name in m.scenarios.keys() {
        gearforge::core::scenario::setup(&m, &d, name).map_err(|e| {
            Failure::from_errors(&format!("scenario `{name}` cannot be set up"), &e)
        })?;
    }
    // Code generation's own checks (identifiers, constants), in memory.
    let prov = gearforge::codegen::Provenance::new(
        env!("CARGO_PKG_VERSION"),
        &path.display().to_string(),
        b"",
    );
    for lang in [gearforge::codegen::Lang::C, gearforge::codegen::Lang::Rust] {
        for precision in [
            gearforge::codegen::Precision::F64,
            gearforge::codegen::Precision::F32,
        ] {
            gearforge::codegen::generate(&design, lang, precision, &prov).map_err(|e| Failure {
                cause: format!("cannot generate code for model `{}`", m.name.value),
                details: vec![e.to_string()],
            })?;
        }
    }
    let (known, unknown): (Vec<_>, Vec<_>) = m.parameters.values().partition(|p| p.is_known());
    let names = |v: &[&model::Parameter]| {
        v.iter()
            .map(|p| p.name.value.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = format!("model {} ({}): ok\n", m.name.value, path.display());
    out.push_str(&format!(
        "  parameters: {} known ({}), {} unknown ({})\n",
        known.len(),
        names(&known),
        unknown.len(),
        names(&unknown)
    ));
    match &m.plant {
        model::Plant::Train(t) => {
            out.push_str(&format!(
                "  train: {} bodies ({}), {} coupling{}, input {}, output {}\n",
                t.bodies.len(),
                t.bodies
                    .iter()
                    .map(|b| b.name.value.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                t.couplings.len(),
                if t.couplings.len() == 1 { "" } else { "s" },
                t.input.value,
                t.output.value
            ));
        }
        model::Plant::Equations(e) => {
            out.push_str(&format!(
                "  equations: {} coordinates, output {}\n",
                e.coordinates.len(),
                e.output.value
            ));
        }
        model::Plant::NormalForm(_) => out.push_str("  normal form given directly\n"),
    }
    let nf = &d.normal_form;
    out.push_str(&format!(
        "  normal form: order {}, {} lumped unknown{} ({})\n",
        nf.order,
        nf.lumped.len(),
        if nf.lumped.len() == 1 { "" } else { "s" },
        nf.lumped
            .iter()
            .map(|l| format!("{} = {}", l.name, l.expr))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    out.push_str(&format!(
        "  controller: {} estimate{} ({}), sample time {} s\n",
        design.estimates.len(),
        if design.estimates.len() == 1 { "" } else { "s" },
        design
            .estimates
            .iter()
            .map(|e| e.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        design.sample_time
    ));
    out.push_str(&format!(
        "  scenarios: {} ({})\n",
        m.scenarios.len(),
        m.scenarios.keys().cloned().collect::<Vec<_>>().join(", ")
    ));
    Ok((m, d, out))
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
    let mut m = load(path)?;
    if let Some(p) = projection {
        let p = match p {
            ProjectionArg::Auto => model::Projection::Auto,
            ProjectionArg::None => model::Projection::None,
        };
        for s in m.scenarios.values_mut() {
            s.projection = Some(p);
        }
    }
    let d = derive(&m)?;
    let names: Vec<String> = match scenario {
        Some(s) => vec![s],
        None => m.scenarios.keys().cloned().collect(),
    };
    if names.len() != 1 && (csv.is_some() || plot.is_some()) {
        return Err(Failure {
            cause: "--csv and --plot need one scenario: pass --scenario NAME".into(),
            details: vec![],
        });
    }
    let mut report = Vec::new();
    let mut text = String::new();
    for name in &names {
        let (setup, trace) = run_scenario(&m, &d, name, every)?;
        if let Some(p) = &csv {
            write_atomic(p, &csv_bytes(&trace)?)?;
        }
        if let Some(p) = &plot {
            let svg = gearforge::plot::svg(&trace, &format!("{} / {name}", m.name.value));
            write_atomic(p, svg.as_bytes())?;
        }
        let mt = &trace.metrics;
        text.push_str(&format!(
            "scenario {name}: {} samples{}\n  max|e| {:.4e}, rms e {:.4e}, max|e| after {:.3} s {}\n  max|u| {:.4e}, rms u {:.4e}\n",
            mt.samples,
            trace
                .diverged_at
                .map(|t| format!(", DIVERGED at t = {t:.4} s"))
                .unwrap_or_default(),
            mt.max_abs_e,
            mt.rms_e,
            setup.cfg.settle_time,
            if mt.samples_after_settle == 0 {
                "n/a (not reached)".to_owned()
            } else {
                format!("{:.4e}", mt.max_abs_e_after_settle)
            },
            mt.max_abs_u,
            mt.rms_u,
        ));
        for (nm, (lo, hi)) in trace.estimate_names.iter().zip(&mt.estimate_ranges) {
            text.push_str(&format!("  hat_{nm} in [{lo:.4e}, {hi:.4e}]\n"));
        }
        report.push(serde_json::json!({
            "scenario": name,
            "diverged_at": trace.diverged_at,
            "metrics": mt,
            "estimates": trace.estimate_names,
        }));
    }
    Ok(match format {
        SimFormat::Text => text,
        SimFormat::Json => {
            let mut s = serde_json::to_string_pretty(&report).unwrap_or_default();
            s.push('\n');
            s
        }
    })
}

fn sweep_cmd(
    path: &Path,
    scenario: &str,
    runs: usize,
    seed: u64,
    format: SimFormat,
) -> Result<String, Failure> {
    let m = load(path)?;
    let d = derive(&m)?;
    let bar = indicatif::ProgressBar::new(runs as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let progress = |k: usize| bar.set_position(k as u64);
    let report =
        gearforge::sweep::sweep(&m, &d, scenario, runs, seed, Some(&progress)).map_err(|e| {
            Failure {
                cause: format!("the sweep of scenario `{scenario}` failed"),
                details: e.lines().map(str::to_owned).collect(),
            }
        })?;
    bar.finish_and_clear();
    if let SimFormat::Json = format {
        let mut s = serde_json::to_string_pretty(&report).unwrap_or_default();
        s.push('\n');
        return Ok(s);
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
        "  max|e| after settling: median {:.3e}, 95th percentile {:.3e}, max {:.3e}; diverged: {diverged}\n",
        q(0.5),
        q(0.95),
        q(1.0)
    ));
    if let Some(worst) = report.runs.iter().max_by(|a, b| {
        a.max_abs_e_after_settle
            .total_cmp(&b.max_abs_e_after_settle)
    }) {
        out.push_str(&format!(
            "  worst run {}: {}\n",
            worst.index,
            worst
                .parameters
                .iter()
                .map(|(p, v)| format!("{p} = {v:.6e}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(out)
}

/// Runs scenario `name` with the reference controller, keeping every `every`-th sample in the
/// trace (default: at most about 20,000 rows).
pub(crate) fn run_scenario(
    m: &Model,
    d: &reduce::Derivation,
    name: &str,
    every: Option<usize>,
) -> Result<
    (
        gearforge::core::scenario::Setup,
        gearforge::core::sim::Trace,
    ),
    Failure,
> {
    let mut setup = gearforge::core::scenario::setup(m, d, name)
        .map_err(|e| Failure::from_errors(&format!("scenario `{name}` cannot be set up"), &e))?;
    let samples = (setup.cfg.duration / setup.cfg.sample_time).round() as usize;
    let every = every.unwrap_or_else(|| samples.div_ceil(20_000).max(1));
    let trace = setup.run_reference(every).map_err(|e| Failure {
        cause: format!("scenario `{name}` failed to run"),
        details: vec![e],
    })?;
    Ok((setup, trace))
}

/// The trace as CSV bytes.
pub(crate) fn csv_bytes(trace: &gearforge::core::sim::Trace) -> Result<Vec<u8>, Failure> {
    let mut buf = Vec::new();
    trace.write_csv(&mut buf).map_err(|e| Failure {
        cause: "cannot format the CSV".into(),
        details: vec![e.to_string()],
    })?;
    Ok(buf)
}

/// Writes `bytes` to `path` through a temporary file in the same folder, then renames it.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    let fail = |e: std::io::Error| Failure {
        cause: format!("cannot write {}", path.display()),
        details: vec![e.to_string()],
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.gearforge-tmp"));
    std::fs::write(&tmp, bytes).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        fail(e)
    })
}

mod generate_cmd;
mod run_cmd;

fn run(cli: Cli) -> Result<String, Failure> {
    match cli.command {
        Command::Generate {
            model,
            lang,
            precision,
            out,
        } => {
            let lang = match lang {
                LangArg::C => gearforge::codegen::Lang::C,
                LangArg::Rust => gearforge::codegen::Lang::Rust,
            };
            let precision = match precision {
                PrecisionArg::F32 => gearforge::codegen::Precision::F32,
                PrecisionArg::F64 => gearforge::codegen::Precision::F64,
            };
            let m = load(&model)?;
            let d = derive(&m)?;
            generate_cmd::generate(&model, &m, &d, lang, precision, &out)
        }
        Command::Verify { model, scenario } => {
            let m = load(&model)?;
            let d = derive(&m)?;
            generate_cmd::verify(&m, &d, scenario)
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
            format,
        } => sweep_cmd(&model, &scenario, runs, seed, format),
        Command::Check { model } => check(&model),
        Command::Run { model, out } => {
            let (m, d, summary) = check_model(&model)?;
            run_cmd::run(&model, &m, &d, summary, &out)
        }
        Command::Derive { model, format } => {
            let m = load(&model)?;
            let d = derive(&m)?;
            Ok(match format {
                DeriveFormat::Text => reduce::to_text(&d),
                DeriveFormat::Json => reduce::to_json(&d),
                DeriveFormat::Latex => reduce::to_latex(&d),
            })
        }
    }
}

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
        Ok(out) => {
            print!("{out}");
            ExitCode::SUCCESS
        }
        Err(f) => {
            eprintln!("error: {}", f.cause);
            for d in f.details {
                eprintln!("  {d}");
            }
            ExitCode::from(1)
        }
    }
}
