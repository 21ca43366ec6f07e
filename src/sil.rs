//! Software in the loop: generated C compiled with the system C compiler and run as a
//! [`Controller`], either loaded into this process ([`CLibrary`]) or as a standalone driver
//! program that replays recorded inputs ([`run_driver`], used for sanitizer builds: an
//! AddressSanitizer-instrumented shared library cannot be `dlopen`ed into an uninstrumented
//! process, because the ASan runtime must come first in the initial library list).
//!
//! The compiler is `$CC`, else `cc`. Generated files are written to a temporary folder that
//! lives as long as the library.

// Loading a shared library and calling its C functions needs `unsafe`; it is confined to this
// module. Soundness rests on the generated C API, whose signatures this module spells out
// exactly (`<prefix>_init`, `_step`, `_estimates`, `_surface`, `_faults`, and with a reference
// filter `_reference_init` and `_reference_step`), on state buffers of `sizeof(<prefix>_state)`
// and `sizeof(<prefix>_reference_state)` bytes reported by a compiled shim, aligned to 8 bytes,
// and on the
// `Library` outliving every function pointer taken from it (it is held in an `Arc` by each
// controller).
#![allow(unsafe_code)]

use crate::codegen::backend::C;
use crate::codegen::{self, CodegenError, Precision, Provenance, WriteError};
use crate::core::control::Design;
use crate::core::sim::Controller;
use crate::verify::{Outputs, Recording};
use libloading::Library;
use std::ffi::c_void;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

/// The flags every SIL build uses (before the caller's). `-ffp-contract=off` is GCC's default
/// under `-std=c99` and what the generated `.mk` asks for; clang needs it said.
pub const BASE_CFLAGS: &[&str] = &["-std=c99", "-O2", "-ffp-contract=off"];

/// The provenance used for SIL builds (the bytes do not matter for behaviour).
fn sil_provenance() -> Provenance {
    Provenance::new(env!("CARGO_PKG_VERSION"), "sil.yaml", b"")
}

/// The C compiler: `$CC` or `cc`.
pub fn compiler() -> String {
    std::env::var("CC")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "cc".to_owned())
}

/// Why generated C could not be built, loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum SilError {
    /// Code generation refused the design.
    #[error("cannot generate the C: {0}")]
    Generate(#[from] CodegenError),
    /// A file or folder could not be written or read.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The generated files could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The C compiler could not be started.
    #[error("cannot run the C compiler `{compiler}`: {source}")]
    NoCompiler {
        /// The compiler.
        compiler: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The C compiler rejected the code; `output` is its diagnostics.
    #[error("`{command}` failed:\n{output}")]
    Compile {
        /// The command line.
        command: String,
        /// What the compiler printed.
        output: String,
    },
    /// The compiled library could not be loaded, or lacks a symbol.
    #[error("{0}")]
    Load(String),
    /// The replay driver failed or printed diagnostics (sanitizer reports).
    #[error("{0}")]
    Driver(String),
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> SilError {
    let what = what.into();
    move |source| SilError::Io { what, source }
}

/// Runs the C compiler with `args` in `dir`; the error carries its diagnostics.
pub fn run_cc(dir: &Path, args: &[String]) -> Result<(), SilError> {
    let cc = compiler();
    run_program(dir, &cc, &cc, args).map(|_| ())
}

/// Runs `program` with `args` in `dir` and returns what it printed on stdout; the error names
/// it as `label` (where to get it) or carries its diagnostics.
pub(crate) fn run_program(
    dir: &Path,
    program: &str,
    label: &str,
    args: &[String],
) -> Result<String, SilError> {
    let out = Command::new(program)
        .args(args)
        .current_dir(dir)
        .output()
        .map_err(|source| SilError::NoCompiler {
            compiler: label.to_owned(),
            source,
        })?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(SilError::Compile {
            command: format!("{program} {}", args.join(" ")),
            output: format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            ),
        })
    }
}

type StepF64 = unsafe extern "C" fn(*mut c_void, *const f64, *const f64) -> f64;
type StepF32 = unsafe extern "C" fn(*mut c_void, *const f32, *const f32) -> f32;
type EstF64 = unsafe extern "C" fn(*const c_void) -> *const f64;
type EstF32 = unsafe extern "C" fn(*const c_void) -> *const f32;
type SurfF64 = unsafe extern "C" fn(*const c_void) -> f64;
type SurfF32 = unsafe extern "C" fn(*const c_void) -> f32;
type Init = unsafe extern "C" fn(*mut c_void);
type Faults = unsafe extern "C" fn(*const c_void) -> u32;
type Size = unsafe extern "C" fn() -> usize;
type RefStepF64 = unsafe extern "C" fn(*mut c_void, f64, *mut f64);
type RebaseF64 = unsafe extern "C" fn(*mut c_void, *const f64);
type RebaseF32 = unsafe extern "C" fn(*mut c_void, *const f32);

#[derive(Clone, Copy, Debug)]
enum Api {
    F64(StepF64, EstF64, SurfF64),
    F32(StepF32, EstF32, SurfF32),
}

/// `<prefix>_rebase`, where the design's readings' frame may move.
#[derive(Clone, Copy, Debug)]
enum Rebase {
    F64(RebaseF64),
    F32(RebaseF32),
}

/// The generated C of one design, compiled into a shared library and loaded.
#[derive(Debug)]
pub struct CLibrary {
    lib: Arc<Library>,
    _dir: tempfile::TempDir,
    api: Api,
    init: Init,
    faults: Faults,
    state_size: usize,
    n: usize,
    inputs: usize,
    names: Vec<String>,
    precision: Precision,
    /// `<prefix>_reference_init`, `_reference_step` and the size of their state (f64 builds of
    /// a design with a reference filter).
    reference: Option<(Init, RefStepF64, usize)>,
    rebase: Option<Rebase>,
}

impl CLibrary {
    /// Generates the C of `design` in `precision`, compiles it with
    /// `cc -std=c99 -O2 -fPIC -shared <extra>` and loads it.
    pub fn build(
        design: &Design,
        precision: Precision,
        extra: &[&str],
    ) -> Result<CLibrary, SilError> {
        let files = codegen::generate(design, &C, precision, &sil_provenance())?;
        let prefix = &design.model;
        let dir = tempfile::tempdir().map_err(io("cannot make a temporary folder"))?;
        codegen::write_files(dir.path(), &files)?;
        let mut shim = format!(
            "#include <stddef.h>\n#include \"{prefix}.h\"\nsize_t gearforge_sil_state_size(void);\nsize_t gearforge_sil_state_size(void) {{ return sizeof({prefix}_state); }}\n"
        );
        if design.reference_filter.is_some() {
            shim.push_str(&format!(
                "size_t gearforge_sil_reference_state_size(void);\nsize_t gearforge_sil_reference_state_size(void) {{ return sizeof({prefix}_reference_state); }}\n"
            ));
        }
        std::fs::write(dir.path().join("gearforge_sil_shim.c"), shim)
            .map_err(io("cannot write the shim"))?;
        let so = dir.path().join(format!("lib{prefix}.so"));
        let mut args: Vec<String> = BASE_CFLAGS.iter().map(|s| s.to_string()).collect();
        args.extend(["-fPIC", "-shared"].map(String::from));
        args.extend(extra.iter().map(|s| s.to_string()));
        args.extend([
            "-o".to_owned(),
            so.display().to_string(),
            format!("{prefix}.c"),
            "gearforge_sil_shim.c".to_owned(),
            "-lm".to_owned(),
        ]);
        run_cc(dir.path(), &args)?;
        Self::load(&so, dir, design, precision)
    }

    fn load(
        so: &Path,
        dir: tempfile::TempDir,
        design: &Design,
        precision: Precision,
    ) -> Result<CLibrary, SilError> {
        let prefix = &design.model;
        // SAFETY: the library is the one just compiled from generated code; its initialisers
        // are those of a plain C99 translation unit (none).
        let lib = unsafe { Library::new(so) }
            .map_err(|e| SilError::Load(format!("cannot load {}: {e}", so.display())))?;
        fn sym<T: Copy>(lib: &Library, name: &str) -> Result<T, SilError> {
            // SAFETY: every `T` this module asks for is the exact signature of the generated
            // function `name` (see the module comment).
            unsafe { lib.get::<T>(name.as_bytes()) }
                .map(|s| *s)
                .map_err(|e| SilError::Load(format!("symbol {name} missing: {e}")))
        }
        let api = match precision {
            Precision::F64 => Api::F64(
                sym(&lib, &format!("{prefix}_step"))?,
                sym(&lib, &format!("{prefix}_estimates"))?,
                sym(&lib, &format!("{prefix}_surface"))?,
            ),
            Precision::F32 => Api::F32(
                sym(&lib, &format!("{prefix}_step"))?,
                sym(&lib, &format!("{prefix}_estimates"))?,
                sym(&lib, &format!("{prefix}_surface"))?,
            ),
        };
        let init: Init = sym(&lib, &format!("{prefix}_init"))?;
        let faults: Faults = sym(&lib, &format!("{prefix}_faults"))?;
        let size: Size = sym(&lib, "gearforge_sil_state_size")?;
        // SAFETY: the shim takes no arguments and returns sizeof the state struct.
        let state_size = unsafe { size() };
        let reference = match (&design.reference_filter, precision) {
            (Some(_), Precision::F64) => {
                let size: Size = sym(&lib, "gearforge_sil_reference_state_size")?;
                Some((
                    sym(&lib, &format!("{prefix}_reference_init"))?,
                    sym(&lib, &format!("{prefix}_reference_step"))?,
                    // SAFETY: as for the state size.
                    unsafe { size() },
                ))
            }
            _ => None,
        };
        let rebase = match (design.rebase_refusal(), precision) {
            (Some(_), _) => None,
            (None, Precision::F64) => Some(Rebase::F64(sym(&lib, &format!("{prefix}_rebase"))?)),
            (None, Precision::F32) => Some(Rebase::F32(sym(&lib, &format!("{prefix}_rebase"))?)),
        };
        Ok(CLibrary {
            lib: Arc::new(lib),
            _dir: dir,
            api,
            init,
            faults,
            state_size,
            n: design.order,
            inputs: design.inputs(),
            names: design.estimates.iter().map(|e| e.name.clone()).collect(),
            precision,
            reference,
            rebase,
        })
    }

    /// The generated reference filter, at rest (f64 builds of a design with one; `None`
    /// otherwise).
    pub fn reference_filter(&self) -> Option<CReferenceFilter> {
        let (init, step, size) = self.reference?;
        let mut f = CReferenceFilter {
            _lib: Arc::clone(&self.lib),
            init,
            step,
            state: vec![0u64; size.div_ceil(8).max(1)],
            order: self.n + 1,
        };
        f.reset();
        Some(f)
    }

    /// A controller running this library's code, at its initial state.
    pub fn controller(&self) -> CController {
        let mut c = CController {
            _lib: Arc::clone(&self.lib),
            api: self.api,
            init: self.init,
            faults_fn: self.faults,
            state: vec![0u64; self.state_size.div_ceil(8).max(1)],
            n: self.n,
            inputs: self.inputs,
            names: self.names.clone(),
            est: vec![0.0; self.names.len()],
            w32: vec![0.0; self.n + 1],
            x32: vec![0.0; self.inputs],
            rebase: self.rebase,
        };
        c.reset();
        c
    }

    /// The precision the library was generated in.
    pub fn precision(&self) -> Precision {
        self.precision
    }
}

/// One instance of a [`CLibrary`]'s generated reference filter (its own state buffer).
#[derive(Debug)]
pub struct CReferenceFilter {
    _lib: Arc<Library>,
    init: Init,
    step: RefStepF64,
    state: Vec<u64>,
    order: usize,
}

impl CReferenceFilter {
    /// Back at rest at 0 (`<prefix>_reference_init`).
    pub fn reset(&mut self) {
        // SAFETY: the buffer holds at least sizeof(<prefix>_reference_state) bytes, 8-aligned.
        unsafe { (self.init)(self.state.as_mut_ptr().cast()) };
    }

    /// One sample (`<prefix>_reference_step`): `w` (n + 1 entries) gets this sample's
    /// w .. w^(n), then the filter takes the set-point `r`.
    pub fn step(&mut self, r: f64, w: &mut [f64]) {
        assert!(w.len() >= self.order, "w needs n+1 entries");
        // SAFETY: the state is initialised and w holds the n + 1 entries written.
        unsafe { (self.step)(self.state.as_mut_ptr().cast(), r, w.as_mut_ptr()) };
    }
}

/// One controller instance of a [`CLibrary`] (its own state buffer).
#[derive(Debug)]
pub struct CController {
    _lib: Arc<Library>,
    api: Api,
    init: Init,
    faults_fn: Faults,
    state: Vec<u64>,
    n: usize,
    // The length of the measurement: n, or 1 with an estimator.
    inputs: usize,
    names: Vec<String>,
    est: Vec<f64>,
    w32: Vec<f32>,
    x32: Vec<f32>,
    rebase: Option<Rebase>,
}

impl CController {
    fn st(&mut self) -> *mut c_void {
        self.state.as_mut_ptr().cast()
    }

    /// The C `<prefix>_faults` of the last step.
    pub fn faults(&self) -> u32 {
        // SAFETY: the state buffer is initialised (`reset` runs in `controller`).
        unsafe { (self.faults_fn)(self.state.as_ptr().cast()) }
    }

    fn refresh(&mut self) {
        let m = self.est.len();
        if m == 0 {
            return;
        }
        let st = self.state.as_ptr().cast();
        // SAFETY: `_estimates` returns a pointer to the m estimates inside the state buffer,
        // which is alive and not mutated while the slice is read.
        unsafe {
            match self.api {
                Api::F64(_, est, _) => {
                    let p = est(st);
                    self.est.copy_from_slice(std::slice::from_raw_parts(p, m));
                }
                Api::F32(_, est, _) => {
                    let p = est(st);
                    for (d, s) in self.est.iter_mut().zip(std::slice::from_raw_parts(p, m)) {
                        *d = f64::from(*s);
                    }
                }
            }
        }
    }
}

impl Controller for CController {
    fn order(&self) -> usize {
        self.n
    }

    fn estimate_names(&self) -> Vec<String> {
        self.names.clone()
    }

    fn reset(&mut self) {
        let st = self.st();
        // SAFETY: the buffer holds at least sizeof(<prefix>_state) bytes, 8-aligned.
        unsafe { (self.init)(st) };
        self.refresh();
    }

    fn step(&mut self, w: &[f64], x: &[f64]) -> f64 {
        let n = self.n;
        assert!(
            w.len() > n && x.len() >= self.inputs,
            "w needs n+1 entries and x the measurement's"
        );
        let st = self.st();
        // SAFETY: w and x hold at least n+1 values and the measurement's (checked above), the
        // state is valid.
        let u = unsafe {
            match self.api {
                Api::F64(step, _, _) => step(st, w.as_ptr(), x.as_ptr()),
                Api::F32(step, _, _) => {
                    for (d, s) in self.w32.iter_mut().zip(w) {
                        *d = *s as f32;
                    }
                    for (d, s) in self.x32.iter_mut().zip(x) {
                        *d = *s as f32;
                    }
                    f64::from(step(st, self.w32.as_ptr(), self.x32.as_ptr()))
                }
            }
        };
        self.refresh();
        u
    }

    fn surface(&self) -> f64 {
        let st = self.state.as_ptr().cast();
        // SAFETY: the state is valid.
        unsafe {
            match self.api {
                Api::F64(_, _, s) => s(st),
                Api::F32(_, _, s) => f64::from(s(st)),
            }
        }
    }

    fn estimates(&self) -> &[f64] {
        &self.est
    }

    fn rebase(&mut self, shift: &[f64]) -> Result<(), String> {
        let Some(rebase) = self.rebase else {
            return Err(
                "the generated code has no `rebase` (its law depends on the absolute \
                        angle, or it is given the state)"
                    .to_owned(),
            );
        };
        if shift.len() != self.inputs {
            return Err(format!(
                "a frame shift takes {} value(s), one per reading",
                self.inputs
            ));
        }
        let st = self.st();
        // SAFETY: shift holds one value per reading (checked above), the state is valid.
        unsafe {
            match rebase {
                Rebase::F64(f) => f(st, shift.as_ptr()),
                Rebase::F32(f) => {
                    for (d, s) in self.x32.iter_mut().zip(shift) {
                        *d = *s as f32;
                    }
                    f(st, self.x32.as_ptr());
                }
            }
        }
        Ok(())
    }
}

/// The replay drivers' frame shifts (host and target): with `shifts`, a sample's row of
/// (w[n+1], x[inputs]) ends with one shift per reading, applied by `<prefix>_rebase` (exact
/// for zeros) before its step. The number of shifts per row and the C statement that applies
/// them (empty without), its continuation lines indented for a loop body at 8 spaces.
pub(crate) fn shift_rows(
    prefix: &str,
    precision: Precision,
    n: usize,
    inputs: usize,
    shifts: bool,
) -> (usize, String) {
    if !shifts {
        return (0, String::new());
    }
    let real = codegen::Backend::real(&C, precision);
    (
        inputs,
        format!(
            "for (i = 0; i < {inputs}; i++) {{\n            x[i] = ({real})in[{at} + i];\n        }}\n        {prefix}_rebase(&st, x);",
            at = n + 1 + inputs
        ),
    )
}

/// The C source of a standalone driver: it reads samples of (w[n+1], x[inputs]) as
/// native-endian doubles from the file `argv[1]`, runs `<prefix>_step` on each and writes u, s,
/// the m estimates and the fault flags (as doubles) per sample to the file `argv[2]`. `inputs`
/// is n (the state), or 1 (the sensor reading) with an estimator.
pub fn driver_source(
    prefix: &str,
    precision: Precision,
    n: usize,
    inputs: usize,
    m: usize,
    shifts: bool,
) -> String {
    let real = codegen::Backend::real(&C, precision);
    let (nshift, rebase) = shift_rows(prefix, precision, n, inputs, shifts);
    let rebase = if rebase.is_empty() {
        rebase
    } else {
        format!("        {rebase}\n")
    };
    format!(
        r#"#include <stdio.h>
#include "{prefix}.h"
int main(int argc, char **argv)
{{
    double in[{inn}], out[{outn}];
    {real} w[{n1}], x[{inputs}];
    {prefix}_state st;
    FILE *fi, *fo;
    int i;
    if (argc != 3) return 2;
    fi = fopen(argv[1], "rb");
    fo = fopen(argv[2], "wb");
    if (!fi || !fo) return 2;
    {prefix}_init(&st);
    while (fread(in, sizeof(double), {inn}, fi) == {inn}) {{
{rebase}        for (i = 0; i < {n1}; i++) w[i] = ({real})in[i];
        for (i = 0; i < {inputs}; i++) x[i] = ({real})in[{n1} + i];
        out[0] = (double){prefix}_step(&st, w, x);
        out[1] = (double){prefix}_surface(&st);
        for (i = 0; i < {m}; i++) out[2 + i] = (double){prefix}_estimates(&st)[i];
        out[{mf}] = (double){prefix}_faults(&st);
        if (fwrite(out, sizeof(double), {outn}, fo) != {outn}) return 3;
    }}
    fclose(fi);
    return fclose(fo) == 0 ? 0 : 3;
}}
"#,
        inn = n + 1 + inputs + nshift,
        outn = m + 3,
        n1 = n + 1,
        mf = m + 2,
    )
}

/// The replay drivers' input file: (w[n+1], x[nx]) as native-endian doubles per sample, and
/// the sample's frame shift (nx) where the recording has any, for the `samples` of `rec`.
pub(crate) fn replay_input(rec: &Recording, samples: std::ops::Range<usize>) -> Vec<u8> {
    let mut b = Vec::with_capacity(samples.len() * (rec.n + 1 + 2 * rec.nx) * 8);
    for k in samples {
        let shift = rec.shift(k);
        for v in rec
            .w(k)
            .iter()
            .chain(rec.x(k))
            .chain(shift.iter().flatten())
        {
            b.extend_from_slice(&v.to_ne_bytes());
        }
    }
    b
}

/// The replay drivers' output file read back: u, s, the `m` estimates and the faults as
/// native-endian doubles per sample (`capacity` samples expected).
pub(crate) fn replay_output(bytes: &[u8], capacity: usize, m: usize) -> Outputs {
    let vals: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_ne_bytes(c.try_into().unwrap_or([0; 8])))
        .collect();
    let mut o = Outputs::with_capacity(capacity, m);
    for row in vals.chunks_exact(m + 3) {
        o.push(row[0], row[1], &row[2..2 + m], row[2 + m] as u32);
    }
    o
}

/// Generates the C of `design`, builds it with a standalone replay driver
/// (`cc -std=c99 -O2 <extra>`, e.g. sanitizer flags), replays `rec`'s inputs through it and
/// returns the outputs. The driver's stderr (sanitizer reports) makes the run fail.
pub fn run_driver(
    design: &Design,
    precision: Precision,
    rec: &Recording,
    extra: &[&str],
) -> Result<Outputs, SilError> {
    let files = codegen::generate(design, &C, precision, &sil_provenance())?;
    let prefix = &design.model;
    let (n, m) = (rec.n, rec.m);
    let dir = tempfile::tempdir().map_err(io("cannot make a temporary folder"))?;
    codegen::write_files(dir.path(), &files)?;
    std::fs::write(
        dir.path().join("driver.c"),
        driver_source(prefix, precision, n, rec.nx, m, !rec.rebases.is_empty()),
    )
    .map_err(io("cannot write the driver"))?;
    let exe: PathBuf = dir.path().join("driver");
    let mut args: Vec<String> = BASE_CFLAGS.iter().map(|s| s.to_string()).collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    args.extend([
        "-o".to_owned(),
        exe.display().to_string(),
        format!("{prefix}.c"),
        "driver.c".to_owned(),
        "-lm".to_owned(),
    ]);
    run_cc(dir.path(), &args)?;
    let input = replay_input(rec, 0..rec.len());
    let (fin, fout) = (dir.path().join("in.bin"), dir.path().join("out.bin"));
    std::fs::write(&fin, input).map_err(io("cannot write the replay input"))?;
    let out = Command::new(&exe)
        .arg(&fin)
        .arg(&fout)
        .env("ASAN_OPTIONS", "detect_leaks=1:abort_on_error=0")
        .env("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1")
        .output()
        .map_err(io("cannot run the driver"))?;
    if !out.status.success() || !out.stderr.is_empty() {
        return Err(SilError::Driver(format!(
            "the replay driver failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )));
    }
    let bytes = std::fs::read(&fout).map_err(io("cannot read the replay output"))?;
    let o = replay_output(&bytes, rec.len(), m);
    if o.len() != rec.len() {
        return Err(SilError::Driver(format!(
            "the driver replayed {} of {} samples",
            o.len(),
            rec.len()
        )));
    }
    Ok(o)
}
