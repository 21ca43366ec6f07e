//! Processor-in-the-loop: the generated C cross-compiled for a microcontroller, run bare-metal
//! under an emulator, replaying recorded inputs (docs/architecture.md, "Targets").
//!
//! A [`Target`] names the cross compiler and its flags, the emulated machine and what the chip
//! computes in hardware. [`run`] builds the generated controller with a small harness (a vector
//! table and startup, a linker script, semihosting file I/O: `harness/*.c`), replays a
//! [`Recording`]'s inputs through it under the emulator and returns the outputs with what the
//! target costs: the controller object's .text/.data/.bss, the stack of one step (painted and
//! scanned), and the instructions of one step (counted from a one-instruction-per-block
//! execution trace of samples from the middle of the replay, run on from the state the replay
//! reached there, the step and every helper it calls). Adding a target
//! is one more entry of [`TARGETS`].

use crate::codegen::{self, Precision, backend::C};
use crate::core::control::Design;
use crate::sil::SilError;
use crate::verify::{Outputs, Recording};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A processor the generated C is verified on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Its name on the command line (`--target`).
    pub name: &'static str,
    /// What it is.
    pub description: &'static str,
    /// The cross compiler, and the prefix of its binutils (`<prefix>size`, `<prefix>nm`).
    pub cc: &'static str,
    /// See `cc`.
    pub binutils: &'static str,
    /// The compiler flags: the core, its floating-point unit and ABI, and the flags that
    /// reproduce the verified arithmetic (no contraction of a * b + c).
    pub cflags: &'static [&'static str],
    /// The emulator, its machine and CPU.
    pub qemu: &'static str,
    /// See `qemu`.
    pub machine: &'static str,
    /// See `qemu`.
    pub cpu: &'static str,
    /// Where the machine has code and RAM (origin, length), for the linker script.
    pub code: (u32, u32),
    /// See `code`.
    pub ram: (u32, u32),
    /// Whether the FPU computes in double precision (else f64 runs in software).
    pub double_fpu: bool,
    /// The clock the cycle budget is estimated at, Hz (a typical part).
    pub clock_hz: f64,
    /// A typical part, for the budget's wording.
    pub part: &'static str,
    /// The Debian packages that provide the tools.
    pub packages: &'static str,
}

/// The targets `verify --target` knows.
pub const TARGETS: &[Target] = &[
    Target {
        name: "cortex-m4f",
        description: "Arm Cortex-M4 with the single-precision FPU (FPv4-SP), emulated as an MPS2 AN386 board",
        cc: "arm-none-eabi-gcc",
        binutils: "arm-none-eabi-",
        cflags: &[
            "-mcpu=cortex-m4",
            "-mthumb",
            "-mfloat-abi=hard",
            "-mfpu=fpv4-sp-d16",
            "-O2",
            "-std=c99",
            "-ffp-contract=off",
        ],
        qemu: "qemu-system-arm",
        machine: "mps2-an386",
        cpu: "cortex-m4",
        code: (0x0000_0000, 0x0040_0000),
        ram: (0x2000_0000, 0x0040_0000),
        double_fpu: false,
        clock_hz: 168.0e6,
        part: "an STM32F4 at 168 MHz",
        packages: "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm",
    },
    Target {
        name: "cortex-m7",
        description: "Arm Cortex-M7 with the double-precision FPU (FPv5-D16), emulated as an MPS2 AN500 board",
        cc: "arm-none-eabi-gcc",
        binutils: "arm-none-eabi-",
        cflags: &[
            "-mcpu=cortex-m7",
            "-mthumb",
            "-mfloat-abi=hard",
            "-mfpu=fpv5-d16",
            "-O2",
            "-std=c99",
            "-ffp-contract=off",
        ],
        qemu: "qemu-system-arm",
        machine: "mps2-an500",
        cpu: "cortex-m7",
        code: (0x0000_0000, 0x0040_0000),
        ram: (0x2000_0000, 0x0040_0000),
        double_fpu: true,
        clock_hz: 480.0e6,
        part: "an STM32H7 at 480 MHz",
        packages: "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm",
    },
];

/// The target called `name`.
pub fn find(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

/// The samples whose instructions are counted (a one-instruction trace is slow).
pub const COUNTED_SAMPLES: usize = 100;

/// The longest an emulator run may take before it is stopped.
const RUN_LIMIT: Duration = Duration::from_secs(300);

/// What one replay on the target gave.
#[derive(Clone, Debug)]
pub struct PilReport {
    /// The precision of the generated code.
    pub precision: Precision,
    /// The controller object's sections, bytes.
    pub text: u64,
    /// See `text`.
    pub data: u64,
    /// See `text`.
    pub bss: u64,
    /// The stack one step uses, bytes (below the caller's stack pointer).
    pub stack: u64,
    /// The instructions of one step, averaged over the counted samples.
    pub instructions: f64,
    /// Whether f64 arithmetic runs in software on this target.
    pub soft_float: bool,
    /// The replayed outputs.
    pub outputs: Outputs,
}

impl PilReport {
    /// The step's time at one instruction per cycle at the target's clock, s.
    pub fn step_time(&self, t: &Target) -> f64 {
        self.instructions / t.clock_hz
    }
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> SilError {
    let what = what.into();
    move |source| SilError::Io { what, source }
}

/// Runs a tool in `dir`; its output, or the error with its diagnostics (or the packages that
/// provide it).
fn tool(dir: &Path, program: &str, args: &[String], packages: &str) -> Result<String, SilError> {
    let label = format!("{program} (Debian packages: {packages})");
    crate::sil::run_program(dir, program, &label, args)
}

/// The linker script for `t`'s memory map.
fn linker_script(t: &Target) -> String {
    format!(
        "MEMORY {{\n  CODE (rx) : ORIGIN = {:#010x}, LENGTH = {:#x}\n  RAM (rwx) : ORIGIN = {:#010x}, LENGTH = {:#x}\n}}\n{}",
        t.code.0,
        t.code.1,
        t.ram.0,
        t.ram.1,
        include_str!("harness/link.ld")
    )
}

/// The replay driver for the target: reads (w[n+1], x[inputs]) as doubles per sample from
/// `in.bin` over semihosting, runs the step and writes u, s, the estimates and the faults as
/// doubles to `out.bin`; before the first sample it measures the stack of one step on a copy
/// of the state and writes it to `stack.bin`.
fn driver(
    prefix: &str,
    precision: Precision,
    n: usize,
    inputs: usize,
    m: usize,
    shifts: bool,
) -> String {
    let real = codegen::Backend::real(&C, precision);
    let (nshift, rebase) = crate::sil::shift_rows(prefix, precision, n, inputs, shifts);
    include_str!("harness/driver.c")
        .replace("REBASE", &rebase)
        .replace("N_SHIFT", &nshift.to_string())
        .replace("PREFIX", prefix)
        .replace("REAL", real)
        .replace("N_W", &(n + 1).to_string())
        .replace("N_X", &inputs.to_string())
        .replace("N_EST", &m.to_string())
}

/// Runs the emulator on `elf` in `dir` with `extra` arguments; its exit status must be 0.
fn emulate(t: &Target, dir: &Path, elf: &str, extra: &[&str]) -> Result<(), SilError> {
    let mut child = Command::new(t.qemu)
        .args([
            "-machine",
            t.machine,
            "-cpu",
            t.cpu,
            "-nographic",
            "-monitor",
            "none",
            "-serial",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-kernel",
            elf,
        ])
        .args(extra)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| SilError::NoCompiler {
            compiler: format!("{} (Debian packages: {})", t.qemu, t.packages),
            source,
        })?;
    let start = Instant::now();
    loop {
        match child
            .try_wait()
            .map_err(io("cannot wait for the emulator"))?
        {
            Some(status) if status.success() => return Ok(()),
            Some(status) => {
                return Err(SilError::Driver(format!(
                    "the replay on {} failed ({status}; 2: a file could not be opened, 3: a write failed, 70: a processor fault)",
                    t.name
                )));
            }
            None if start.elapsed() > RUN_LIMIT => {
                let _ = child.kill();
                return Err(SilError::Driver(format!(
                    "the replay on {} did not finish within {} s",
                    t.name,
                    RUN_LIMIT.as_secs()
                )));
            }
            None => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// `(address, size)` of the function `name` in `elf` (from `nm -S`).
fn symbol(t: &Target, dir: &Path, elf: &str, name: &str) -> Result<(u64, u64), SilError> {
    let nm = format!("{}nm", t.binutils);
    let out = tool(dir, &nm, &["-S".into(), elf.into()], t.packages)?;
    out.lines()
        .find_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            match f.as_slice() {
                [addr, size, _, sym] if *sym == name => Some((
                    u64::from_str_radix(addr, 16).ok()?,
                    u64::from_str_radix(size, 16).ok()?,
                )),
                _ => None,
            }
        })
        .ok_or_else(|| SilError::Load(format!("`{name}` is not in the target build")))
}

/// The instructions executed from each entry into `step` until control is back in one of its
/// callers, and the number of entries, from a qemu `-d exec` trace with one instruction per
/// block.
fn count_instructions(trace: &str, step: (u64, u64), callers: &[(u64, u64)]) -> (u64, u64) {
    let (mut inside, mut count, mut entries) = (false, 0u64, 0u64);
    for line in trace.lines() {
        // `Trace 0: 0x... [cs_base/pc/flags/cflags] symbol`
        let Some(pc) = line
            .split_once('[')
            .and_then(|(_, r)| r.split('/').nth(1))
            .and_then(|pc| u64::from_str_radix(pc, 16).ok())
        else {
            continue;
        };
        let pc = pc & !1;
        if !inside && pc == step.0 {
            inside = true;
            entries += 1;
        } else if inside && callers.iter().any(|c| (c.0..c.0 + c.1).contains(&pc)) {
            inside = false;
        }
        if inside {
            count += 1;
        }
    }
    (count, entries)
}

/// Writes the harness's startup, semihosting and linker script into `d` and links `elf` for
/// `t` from them and `inputs` (sources, objects and libraries, in order) with the target's
/// flags.
fn link_bare_metal(t: &Target, d: &Path, elf: &str, inputs: &[&str]) -> Result<(), SilError> {
    let write = |name: &str, text: &str| {
        std::fs::write(d.join(name), text).map_err(io(format!("cannot write {name}")))
    };
    write("startup.c", include_str!("harness/startup.c"))?;
    write("semihost.c", include_str!("harness/semihost.c"))?;
    write("link.ld", &linker_script(t))?;
    let mut args: Vec<String> = t.cflags.iter().map(|s| s.to_string()).collect();
    args.extend(
        [
            "-nostartfiles",
            "-T",
            "link.ld",
            "-o",
            elf,
            "startup.c",
            "semihost.c",
        ]
        .map(String::from),
    );
    args.extend(inputs.iter().map(|s| s.to_string()));
    args.extend(["--specs=nano.specs", "--specs=nosys.specs"].map(String::from));
    tool(d, t.cc, &args, t.packages).map(|_| ())
}

/// Builds the generated C of `design` in `precision` for `t` with the harness, replays `rec`'s
/// inputs under the emulator and measures the step (see the module notes).
pub fn run(
    t: &Target,
    design: &Design,
    precision: Precision,
    rec: &Recording,
) -> Result<PilReport, SilError> {
    let prov = codegen::Provenance::new(env!("CARGO_PKG_VERSION"), "target.yaml", b"");
    let files = codegen::generate(design, &C, precision, &prov)?;
    let prefix = &design.model;
    let (n, m) = (rec.n, rec.m);
    let dir = tempfile::tempdir().map_err(io("cannot make a temporary folder"))?;
    let d = dir.path();
    codegen::write_files(d, &files)?;
    let write = |name: &str, text: &str| {
        std::fs::write(d.join(name), text).map_err(io(format!("cannot write {name}")))
    };
    write(
        "driver.c",
        &driver(prefix, precision, n, rec.nx, m, !rec.rebases.is_empty()),
    )?;
    let mut obj: Vec<String> = t.cflags.iter().map(|s| s.to_string()).collect();
    obj.extend(
        [
            "-Wall",
            "-Wextra",
            "-Werror",
            "-c",
            &format!("{prefix}.c"),
            "-o",
            "controller.o",
        ]
        .map(String::from),
    );
    tool(d, t.cc, &obj, t.packages)?;
    link_bare_metal(t, d, "harness.elf", &["driver.c", "controller.o", "-lm"])?;
    // Berkeley format: text data bss dec hex filename.
    let size = tool(
        d,
        &format!("{}size", t.binutils),
        &["controller.o".into()],
        t.packages,
    )?;
    let sections: Vec<u64> = size
        .lines()
        .nth(1)
        .unwrap_or("")
        .split_whitespace()
        .take(3)
        .filter_map(|v| v.parse().ok())
        .collect();
    let [text, data, bss] = sections[..] else {
        return Err(SilError::Driver(format!(
            "cannot read the sizes from `size`: {size}"
        )));
    };
    let input = |samples| crate::sil::replay_input(rec, samples);
    std::fs::write(d.join("in.bin"), input(0..rec.len())).map_err(io("cannot write in.bin"))?;
    emulate(t, d, "harness.elf", &[])?;
    let bytes = std::fs::read(d.join("out.bin")).map_err(io("cannot read out.bin"))?;
    let outputs = crate::sil::replay_output(&bytes, rec.len(), m);
    if outputs.len() != rec.len() {
        return Err(SilError::Driver(format!(
            "the target replayed {} of {} samples",
            outputs.len(),
            rec.len()
        )));
    }
    let stack = std::fs::read(d.join("stack.bin")).map_err(io("cannot read stack.bin"))?;
    let stack = u64::from(u32::from_ne_bytes(
        stack
            .get(..4)
            .and_then(|s| s.try_into().ok())
            .unwrap_or([0; 4]),
    ));
    // The instruction count: a window from the middle of the run, traced one instruction per
    // block, from the state the run reached there (the samples before it replayed untraced;
    // software floating point costs less on the zeros of a drive at rest at its start).
    let counted = COUNTED_SAMPLES.min(rec.len());
    let from = (rec.len() - counted) / 2;
    if from > 0 {
        std::fs::write(d.join("in.bin"), input(0..from)).map_err(io("cannot write in.bin"))?;
        emulate(t, d, "harness.elf", &[])?;
        std::fs::rename(d.join("state_out.bin"), d.join("state.bin"))
            .map_err(io("cannot keep the run's state"))?;
    }
    std::fs::write(d.join("in.bin"), input(from..from + counted))
        .map_err(io("cannot write in.bin"))?;
    emulate(
        t,
        d,
        "harness.elf",
        &["-singlestep", "-d", "exec,nochain", "-D", "trace.log"],
    )?;
    let trace =
        std::fs::read_to_string(d.join("trace.log")).map_err(io("cannot read the trace"))?;
    let step = symbol(t, d, "harness.elf", &format!("{prefix}_step"))?;
    let main = symbol(t, d, "harness.elf", "main")?;
    let measure = symbol(t, d, "harness.elf", "step_stack")?;
    let (count, entries) = count_instructions(&trace, step, &[main, measure]);
    // One entry is the stack measurement's.
    if entries != counted as u64 + 1 {
        return Err(SilError::Driver(format!(
            "the trace shows {entries} entries into the step for {} calls",
            counted + 1
        )));
    }
    Ok(PilReport {
        precision,
        text,
        data,
        bss,
        stack,
        instructions: count as f64 / entries as f64,
        soft_float: precision == Precision::F64 && !t.double_fpu,
        outputs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_s_differences_fall_below_one_and_its_sequence_is_fixed() {
        let ops = probe_operands();
        assert_eq!(ops.len(), 4 * PROBE_CASES);
        assert_eq!(ops, probe_operands());
        // Every third case of + and -: a just above 1, the result just below it, b 2^-20 ..
        // 2^-51 (the aligned operand shifted by 20 to 52 bits).
        let mut below = 0;
        let crossing = (ops.iter().enumerate())
            .filter(|(k, o)| (k % PROBE_CASES).is_multiple_of(3) && o.0 < 2);
        for (k, (op, a, b)) in crossing.clone() {
            let r = if *op == 0 { a + b } else { a - b };
            // At the smallest b the sum may round back to 1.
            assert!(*a >= 1.0 && r <= 1.0, "{k}: {a:e} {b:e}");
            below += usize::from(r < 1.0);
            assert!(
                (2f64.powi(-52)..2f64.powi(-19)).contains(&b.abs()),
                "{k}: {b:e}"
            );
        }
        assert!(below * 10 > crossing.count() * 9, "{below}");
        assert!(
            ops.iter()
                .all(|(_, a, b)| a.is_finite() && b.is_finite() && *b != 0.0)
        );
    }

    #[test]
    fn the_trace_counts_the_step_and_its_helpers_until_main() {
        // main at 0x100 (0x40 long), the step at 0x200, a helper at 0x300.
        let line = |pc: u64| format!("Trace 0: 0x7f00 [00800408/{pc:08x}/00000110/ff000201] f\n");
        let mut trace = String::new();
        for pc in [
            0x100, 0x104, 0x200, 0x202, 0x300, 0x302, 0x204, 0x108, 0x201, 0x10c,
        ] {
            trace += &line(pc);
        }
        let (count, entries) = count_instructions(&trace, (0x200, 0x10), &[(0x100, 0x40)]);
        // 0x200 0x202 0x300 0x302 0x204, then 0x201 (the Thumb bit cleared).
        assert_eq!((count, entries), (6, 2));
    }

    #[test]
    fn every_target_has_a_unique_name_and_reproducible_flags() {
        for t in TARGETS {
            assert_eq!(find(t.name), Some(t));
            assert!(t.cflags.contains(&"-ffp-contract=off"), "{}", t.name);
        }
    }
}

/// The cases of each operation (+, -, *, /) in [`probe_arithmetic`].
pub const PROBE_CASES: usize = 1000;

/// How the target's double arithmetic compares with IEEE 754 (the host's): where f64 runs in
/// software, its library's rounding decides whether the generated f64 step can match the
/// reference bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct ArithmeticProbe {
    /// The operations probed.
    pub cases: usize,
    /// Those whose result differs from the correctly rounded one.
    pub wrong: usize,
    /// The first of them: the operation, its operands, the target's result and IEEE 754's.
    pub first: Option<(char, f64, f64, f64, f64)>,
}

impl std::fmt::Display for ArithmeticProbe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.first {
            Some((op, a, b, got, want)) => write!(
                f,
                "{} of {} results not correctly rounded, e.g. {a:e} {op} {b:e} = {got:e}, where \
                 IEEE 754 gives {want:e}",
                self.wrong, self.cases
            ),
            None => write!(f, "all {} results correctly rounded", self.cases),
        }
    }
}

/// The operands of [`probe_arithmetic`]: for each of +, -, * and / [`PROBE_CASES`] pairs from
/// a fixed pseudo-random sequence, a third of them differences across a binade (a just above 1
/// less a b of 2^-20 .. 2^-51 larger than a's excess: the result falls below 1, and its last
/// bit comes from the aligned operand's shifted-out bits), the rest of arbitrary magnitudes
/// and signs.
pub fn probe_operands() -> Vec<(u8, f64, f64)> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        // xorshift64*: a fixed sequence, the same on every host.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        let v = state.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (v >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::with_capacity(4 * PROBE_CASES);
    for op in 0..4u8 {
        for k in 0..PROBE_CASES {
            let (a, b) = if k % 3 == 0 {
                let b = (1.0 + next()) * 2f64.powi(-20 - (next() * 32.0) as i32);
                let a = 1.0 + next() * b;
                (a, if op == 0 { -b } else { b })
            } else {
                let mut draw = || {
                    let m = (1.0 + next()) * 2f64.powi((next() * 80.0) as i32 - 40);
                    if next() < 0.5 { -m } else { m }
                };
                let a = draw();
                (a, draw())
            };
            out.push((op, a, b));
        }
    }
    out
}

/// Runs [`probe_operands`] through `t`'s double arithmetic (`harness/probe.c`, built with the
/// target's flags) and compares each result with the host's.
pub fn probe_arithmetic(t: &Target) -> Result<ArithmeticProbe, SilError> {
    let dir = tempfile::tempdir().map_err(io("cannot make a temporary folder"))?;
    let d = dir.path();
    std::fs::write(d.join("probe.c"), include_str!("harness/probe.c"))
        .map_err(io("cannot write probe.c"))?;
    link_bare_metal(t, d, "probe.elf", &["probe.c"])?;
    let ops = probe_operands();
    let bytes: Vec<u8> = ops
        .iter()
        .flat_map(|(op, a, b)| [f64::from(*op), *a, *b])
        .flat_map(f64::to_ne_bytes)
        .collect();
    std::fs::write(d.join("ops.bin"), bytes).map_err(io("cannot write ops.bin"))?;
    emulate(t, d, "probe.elf", &[])?;
    let res = std::fs::read(d.join("res.bin")).map_err(io("cannot read res.bin"))?;
    let got: Vec<f64> = res
        .chunks_exact(8)
        .map(|c| f64::from_ne_bytes(c.try_into().unwrap_or([0; 8])))
        .collect();
    if got.len() != ops.len() {
        return Err(SilError::Driver(format!(
            "the target computed {} of {} probes",
            got.len(),
            ops.len()
        )));
    }
    let mut probe = ArithmeticProbe {
        cases: ops.len(),
        wrong: 0,
        first: None,
    };
    for ((op, a, b), g) in ops.iter().zip(&got) {
        let (sym, want) = match op {
            0 => ('+', a + b),
            1 => ('-', a - b),
            2 => ('*', a * b),
            _ => ('/', a / b),
        };
        if want.to_bits() != g.to_bits() {
            probe.wrong += 1;
            probe.first.get_or_insert((sym, *a, *b, *g, want));
        }
    }
    Ok(probe)
}

/// The samples of each scenario replayed on a target (the emulator is slower than the host).
pub const MAX_TARGET_SAMPLES: usize = 20_000;

/// One scenario and precision replayed on a target.
#[derive(Clone, Debug)]
pub struct TargetReplay {
    /// The scenario.
    pub scenario: String,
    /// What the target gave and cost.
    pub report: PilReport,
    /// Against what it was compared: the reference controller (f64) or the host's build of
    /// the same C (f32).
    pub against: &'static str,
    /// Samples whose u, s or estimates differ in some bit, and fault-flag mismatches.
    pub differ: usize,
    /// See `differ`.
    pub fault_mismatches: usize,
    /// The largest deviation of u, s or an estimate relative to its range
    /// ([`crate::verify::Deviation::max`]): how far the differing bits reach.
    pub deviation: f64,
    /// The samples replayed.
    pub samples: usize,
}

/// Every scenario and generated precision of a model replayed on a target.
#[derive(Clone, Debug)]
pub struct TargetVerification {
    /// The model.
    pub model: String,
    /// The target.
    pub target: &'static Target,
    /// The sample time, s (for the budget).
    pub sample_time: f64,
    /// The replays.
    pub replays: Vec<TargetReplay>,
    /// Where an f64 replay in software differs: the target's double arithmetic, probed
    /// ([`probe_arithmetic`]; `Err`: the probe could not run).
    pub arithmetic: Option<Result<ArithmeticProbe, String>>,
}

impl TargetVerification {
    /// Whether every replay matched bit for bit and every step fits the sample time.
    pub fn passed(&self) -> bool {
        self.failures().is_empty()
    }

    /// The precisions whose step takes longer than the sample time on the target's clock even
    /// at one instruction per cycle (a lower bound: it cannot fit).
    pub fn over_budget(&self) -> Vec<&PilReport> {
        let mut out: Vec<&PilReport> = Vec::new();
        for r in &self.replays {
            let p = &r.report;
            if p.step_time(self.target) > self.sample_time
                && !out.iter().any(|q| q.precision == p.precision)
            {
                out.push(p);
            }
        }
        out
    }

    /// The replays that differ from what they were compared with, one line each.
    pub fn mismatches(&self) -> Vec<String> {
        self.replays
            .iter()
            .filter(|r| r.differ != 0 || r.fault_mismatches != 0)
            .map(|r| {
                let cause = match (&self.arithmetic, r.report.soft_float) {
                    (Some(Ok(p)), true) if p.wrong > 0 => format!(
                        "; f64 runs in software here, and the toolchain's double arithmetic is \
                         not IEEE 754's ({p}), so no f64 step matches the reference bit for bit \
                         on this target: deploy f32, or a chip with a double-precision FPU"
                    ),
                    (Some(Ok(p)), true) => format!(
                        "; the target's double arithmetic has {p} in its probe, so the \
                         difference is the generated code's"
                    ),
                    (Some(Err(e)), true) => format!("; the arithmetic probe failed: {e}"),
                    _ => String::new(),
                };
                format!(
                    "scenario {}: {} {} on {} differs from {} in {} of {} samples, by up to \
                     {:.3e} of its range ({} fault-flag mismatches){cause}",
                    r.scenario,
                    self.model,
                    r.report.precision.name(),
                    self.target.name,
                    r.against,
                    r.differ,
                    r.samples,
                    r.deviation,
                    r.fault_mismatches
                )
            })
            .collect()
    }

    /// Whether some generated precision's step fits the sample time at one instruction per
    /// cycle (then a precision over the budget is a warning: deploy the one that fits).
    pub fn some_precision_fits(&self) -> bool {
        self.replays
            .iter()
            .any(|r| r.report.step_time(self.target) <= self.sample_time)
    }

    /// The failures, one line each: the mismatches, then each precision over the budget when
    /// no precision fits.
    pub fn failures(&self) -> Vec<String> {
        let over = if self.some_precision_fits() {
            Vec::new()
        } else {
            self.over_budget()
        };
        let budget = over.into_iter().map(|p| {
            format!(
                "{} {} needs at least {:.1} us per step on {} ({:.0} instructions at one per cycle{}), more than the sample time of {} us",
                self.model,
                p.precision.name(),
                p.step_time(self.target) * 1e6,
                self.target.part,
                p.instructions,
                if p.soft_float {
                    ", f64 in software"
                } else {
                    ""
                },
                self.sample_time * 1e6
            )
        });
        let mut out = self.mismatches();
        out.extend(budget);
        out
    }
}

impl std::fmt::Display for TargetVerification {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = self.target;
        writeln!(
            f,
            "target {} ({}), built with {} {}",
            t.name,
            t.description,
            t.cc,
            t.cflags.join(" ")
        )?;
        for r in &self.replays {
            let p = &r.report;
            let verdict = if r.differ == 0 && r.fault_mismatches == 0 {
                format!("bit-identical to {}", r.against)
            } else {
                format!(
                    "DIFFERS from {} in {} samples, by up to {:.3e} of its range, {} fault-flag \
                     mismatches",
                    r.against, r.differ, r.deviation, r.fault_mismatches
                )
            };
            writeln!(
                f,
                "  scenario {} {}: {} samples {verdict}",
                r.scenario,
                p.precision.name(),
                r.samples
            )?;
        }
        match &self.arithmetic {
            Some(Ok(p)) => writeln!(
                f,
                "  the target's double arithmetic, probed where an f64 replay in software differs: {p}"
            )?,
            Some(Err(e)) => writeln!(
                f,
                "  the target's double arithmetic could not be probed: {e}"
            )?,
            None => {}
        }
        // The costs do not depend on the scenario: once per precision.
        let mut seen = Vec::new();
        for r in &self.replays {
            let p = &r.report;
            if seen.contains(&p.precision) {
                continue;
            }
            seen.push(p.precision);
            let time = p.step_time(t);
            writeln!(
                f,
                "  {} {}: .text {} B, .data {} B, .bss {} B, stack of a step {} B, {:.0} instructions per step (over {COUNTED_SAMPLES} samples from the middle of the replay; about {:.2} us on {} at one instruction per cycle, {:.1} % of the {} us sample time)",
                self.model,
                p.precision.name(),
                p.text,
                p.data,
                p.bss,
                p.stack,
                p.instructions,
                time * 1e6,
                t.part,
                100.0 * time / self.sample_time,
                self.sample_time * 1e6
            )?;
            if p.soft_float {
                writeln!(
                    f,
                    "  warning: {} has no double-precision FPU: f64 runs in software here ({:.0} instructions per step); generate f32 for this target{}",
                    t.name,
                    p.instructions,
                    if self
                        .replays
                        .iter()
                        .any(|r| r.report.precision == Precision::F32)
                    {
                        ""
                    } else {
                        " (this model's estimator needs f64, so f32 is not generated)"
                    }
                )?;
            }
            if time > self.sample_time && self.some_precision_fits() {
                writeln!(
                    f,
                    "  warning: {} {} does not fit the {} us sample time on {} even at one instruction per cycle; deploy a precision that fits",
                    self.model,
                    p.precision.name(),
                    self.sample_time * 1e6,
                    t.part
                )?;
            }
        }
        if self.passed() {
            writeln!(f, "  verdict: ok")
        } else {
            writeln!(f, "  verdict: FAILED")?;
            for line in self.failures() {
                writeln!(f, "    - {line}")?;
            }
            Ok(())
        }
    }
}

/// Replays every scenario `only` selects (all for `None`), truncated to
/// [`MAX_TARGET_SAMPLES`], on `target` in every precision the model generates: f64 against the
/// reference controller, f32 against the host's build of the same C (both must match bit for
/// bit: the flags forbid contraction, and IEEE 754 arithmetic is the same on both).
pub fn verify(
    project: &crate::Project,
    only: Option<&str>,
    target: &'static Target,
) -> Result<TargetVerification, crate::verify::VerifyError> {
    use crate::verify::VerifyError;
    let mut replays = Vec::new();
    let mut sample_time = 0.0;
    for name in project.select(only)? {
        let mut setup = project.scenario(&name)?;
        sample_time = setup.design.sample_time;
        let (mut rec, _) =
            crate::verify::record(&mut setup).map_err(|message| VerifyError::Run {
                scenario: name.clone(),
                message,
            })?;
        rec.truncate(MAX_TARGET_SAMPLES);
        for &precision in codegen::precisions(&setup.design) {
            let build = |error| VerifyError::Build {
                scenario: name.clone(),
                precision,
                error,
            };
            let report = run(target, &setup.design, precision, &rec).map_err(build)?;
            let (expected, against) = match precision {
                Precision::F64 => (rec.out.clone(), "the reference controller"),
                Precision::F32 => (
                    crate::sil::run_driver(&setup.design, precision, &rec, &[]).map_err(build)?,
                    "the host's f32 build",
                ),
            };
            let d = crate::verify::compare(&report.outputs, &expected);
            replays.push(TargetReplay {
                scenario: name.clone(),
                against,
                differ: d.bit_mismatches,
                fault_mismatches: d.fault_mismatches,
                deviation: d.max(),
                samples: rec.len(),
                report,
            });
        }
    }
    let arithmetic = replays
        .iter()
        .any(|r| r.report.soft_float && r.differ != 0)
        .then(|| probe_arithmetic(target).map_err(|e| e.to_string()));
    Ok(TargetVerification {
        model: project.name().to_owned(),
        target,
        sample_time,
        replays,
        arithmetic,
    })
}
