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
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum DeriveFormat {
    Text,
    Json,
    Latex,
}

/// A failure: the one-line cause, then the located details.
struct Failure {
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
    let m = load(path)?;
    let d = derive(&m)?;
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
                "  train: {} bodies ({}), {} couplings, input {}, output {}\n",
                t.bodies.len(),
                t.bodies
                    .iter()
                    .map(|b| b.name.value.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                t.couplings.len(),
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
        "  scenarios: {} ({})\n",
        m.scenarios.len(),
        m.scenarios.keys().cloned().collect::<Vec<_>>().join(", ")
    ));
    Ok(out)
}

fn run(cli: Cli) -> Result<String, Failure> {
    match cli.command {
        Command::Check { model } => check(&model),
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
