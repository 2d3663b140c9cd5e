//! Firmware on Cortex-M cores under QEMU, from the host: build it, run it, read what it printed, and inspect its ELF.
//!
//! The firmware speaks `gpo-board`'s line protocol (`fixtures/firmware/board`):
//! `calib`, samples `<name> <obs bits> -> <action>`, `<name> reset`, `time`,
//! `done`. QEMU runs with `-icount shift=0`, one instruction per virtual
//! nanosecond, so SysTick counts (calibrated in the same run against a loop
//! of known length) give instructions per inference. The default core is the
//! Cortex-M4F (`mps2-an386`); [`Core`] names the FPU-less ones, where f32
//! arithmetic is the compiler's soft-float routines (IEEE-754 exact, so the
//! same bits).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use object::{Object, ObjectSection, ObjectSymbol};

/// The default firmware target triple (the Cortex-M4F's).
pub const TARGET: &str = "thumbv7em-none-eabihf";

/// The QEMU command line before `-kernel ELF` (the Cortex-M4F's).
pub const QEMU_ARGS: [&str; 9] = [
    "-cpu",
    "cortex-m4",
    "-machine",
    "mps2-an386",
    "-nographic",
    "-semihosting-config",
    "enable=on,target=native",
    "-icount",
    "shift=0",
];

/// A core the firmware is built for and the QEMU board that runs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Core {
    /// Cortex-M4F with its single-precision FPU: `thumbv7em-none-eabihf` on `mps2-an386`.
    M4F,
    /// Cortex-M3, no FPU (soft float): `thumbv7m-none-eabi` on `mps2-an385`
    /// (the same memory map as the an386).
    M3,
    /// Cortex-M0, no FPU, Thumb-1 only (soft float): `thumbv6m-none-eabi` on
    /// `microbit` (256 KiB flash, 16 KiB RAM; the firmware crate's
    /// `microbit` feature selects that memory map).
    M0,
}

impl Core {
    /// Every core, M4F first.
    pub const ALL: [Core; 3] = [Core::M4F, Core::M3, Core::M0];

    /// The Rust target triple.
    pub fn target(self) -> &'static str {
        match self {
            Core::M4F => TARGET,
            Core::M3 => "thumbv7m-none-eabi",
            Core::M0 => "thumbv6m-none-eabi",
        }
    }

    /// QEMU's `-cpu` and `-machine`.
    pub fn qemu_board(self) -> (&'static str, &'static str) {
        match self {
            Core::M4F => ("cortex-m4", "mps2-an386"),
            Core::M3 => ("cortex-m3", "mps2-an385"),
            Core::M0 => ("cortex-m0", "microbit"),
        }
    }

    /// Firmware crate features the board needs.
    pub fn features(self) -> &'static [&'static str] {
        match self {
            Core::M0 => &["microbit"],
            _ => &[],
        }
    }

    /// The core's SysTick clock under `-icount shift=0`, as instructions per
    /// tick (QEMU clocks the mps2 boards at 25 MHz, the microbit at 16 MHz).
    pub fn instructions_per_tick(self) -> f64 {
        match self {
            Core::M0 => 62.5,
            _ => 40.0,
        }
    }

    /// A short name for reports (`M4F`, `M3`, `M0`).
    pub fn name(self) -> &'static str {
        match self {
            Core::M4F => "M4F",
            Core::M3 => "M3",
            Core::M0 => "M0",
        }
    }
}

/// What went wrong, with what to do about it.
#[derive(Debug, thiserror::Error)]
pub enum FirmwareError {
    /// The Rust target is not installed.
    #[error("the {target} target is not installed; install it with `rustup target add {target}`")]
    MissingTarget {
        /// The target triple.
        target: &'static str,
    },
    /// `qemu-system-arm` cannot be run.
    #[error("qemu-system-arm could not be run ({reason}); install it with `sudo apt-get install -y qemu-system-arm` (Debian/Ubuntu; QEMU ≥ 7.2 has mps2-an386) or `brew install qemu` (macOS), or set GPO_QEMU to its path")]
    MissingQemu {
        /// Why it could not be started.
        reason: String,
    },
    /// `cargo build` failed.
    #[error("{}: building the firmware failed:\n{stderr}", dir.display())]
    Build {
        /// The firmware crate.
        dir: PathBuf,
        /// cargo's stderr (the end of it).
        stderr: String,
    },
    /// QEMU ran but the firmware did not finish well.
    #[error("{}: the firmware {reason}\n{output}", elf.display())]
    Run {
        /// The ELF.
        elf: PathBuf,
        /// What happened.
        reason: String,
        /// What it printed.
        output: String,
    },
    /// The ELF could not be read.
    #[error("{}: {reason}", path.display())]
    Elf {
        /// The ELF.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// The QEMU executable: `$GPO_QEMU` if set, else `qemu-system-arm` on the `PATH`.
pub fn qemu_program() -> std::ffi::OsString {
    std::env::var_os("GPO_QEMU").unwrap_or_else(|| "qemu-system-arm".into())
}

/// Whether the standard library for [`TARGET`] is in the active toolchain's sysroot.
pub fn target_installed() -> bool {
    target_installed_for(Core::M4F)
}

/// Whether the standard library for `core`'s target is in the active toolchain's sysroot.
pub fn target_installed_for(core: Core) -> bool {
    let Ok(out) = Command::new("rustc").args(["--print", "sysroot"]).output() else {
        return false;
    };
    let sysroot = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    Path::new(&sysroot)
        .join("lib/rustlib")
        .join(core.target())
        .join("lib")
        .is_dir()
}

/// QEMU's version line, or why it cannot be run.
pub fn qemu() -> Result<String, FirmwareError> {
    match Command::new(qemu_program()).arg("--version").output() {
        Ok(o) if o.status.success() => Ok(String::from_utf8_lossy(&o.stdout)
            .lines()
            .next()
            .unwrap_or("")
            .to_owned()),
        Ok(o) => Err(FirmwareError::MissingQemu {
            reason: format!("`qemu-system-arm --version` exited with {}", o.status),
        }),
        Err(e) => Err(FirmwareError::MissingQemu {
            reason: e.to_string(),
        }),
    }
}

/// Builds the firmware crate in `dir` (`cargo build --release`; its
/// `.cargo/config.toml` selects the target) into `target_dir`, and returns
/// the path of the ELF named `bin`; `extra` goes to cargo (`--locked`, `--features F`).
pub fn build(
    dir: &Path,
    target_dir: &Path,
    bin: &str,
    extra: &[&str],
) -> Result<PathBuf, FirmwareError> {
    build_for(Core::M4F, dir, target_dir, bin, extra)
}

/// [`build`] for `core`: `--target` and the board's features are added, and
/// the linker script is passed for targets the crate's config does not name.
pub fn build_for(
    core: Core,
    dir: &Path,
    target_dir: &Path,
    bin: &str,
    extra: &[&str],
) -> Result<PathBuf, FirmwareError> {
    if !target_installed_for(core) {
        return Err(FirmwareError::MissingTarget {
            target: core.target(),
        });
    }
    let mut cmd = Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    cmd.args(["build", "--release", "--target", core.target()])
        .args(extra)
        .args(core.features().iter().flat_map(|f| ["--features", f]))
        .current_dir(dir)
        .env("CARGO_TARGET_DIR", target_dir)
        // Host flags (coverage, sanitizers) must not leak into the firmware.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET");
    if core != Core::M4F {
        // The crate's `.cargo/config.toml` gives `-Tlink.x` for its default target only.
        let var = format!(
            "CARGO_TARGET_{}_RUSTFLAGS",
            core.target().to_uppercase().replace('-', "_")
        );
        cmd.env(var, "-C link-arg=-Tlink.x");
    }
    let out = cmd.output().map_err(|e| FirmwareError::Build {
        dir: dir.to_owned(),
        stderr: format!("cannot run cargo: {e}"),
    })?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = stderr.lines().rev().take(40).collect();
        return Err(FirmwareError::Build {
            dir: dir.to_owned(),
            stderr: tail.into_iter().rev().collect::<Vec<_>>().join("\n"),
        });
    }
    Ok(target_dir.join(core.target()).join("release").join(bin))
}

/// Runs `elf` under QEMU until it exits (at most `timeout`) and returns its
/// stdout; a non-zero exit or a missing `done` line is an error.
pub fn run(elf: &Path, timeout: Duration) -> Result<String, FirmwareError> {
    run_on(Core::M4F, elf, timeout)
}

/// [`run`] on `core`'s QEMU board.
pub fn run_on(core: Core, elf: &Path, timeout: Duration) -> Result<String, FirmwareError> {
    let (cpu, machine) = core.qemu_board();
    let mut child = Command::new(qemu_program())
        .args(["-cpu", cpu, "-machine", machine])
        .args(&QEMU_ARGS[4..])
        .arg("-kernel")
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| FirmwareError::MissingQemu {
            reason: e.to_string(),
        })?;
    let fail = |reason: String, output: String| FirmwareError::Run {
        elf: elf.to_owned(),
        reason,
        output,
    };
    // Read stdout on a thread so a chatty firmware cannot fill the pipe and stall.
    let mut stdout = child.stdout.take();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(o) = stdout.as_mut() {
            let _ = o.read_to_string(&mut s);
        }
        s
    });
    let start = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break s,
            Ok(None) if start.elapsed() > timeout => {
                let _ = child.kill();
                let _ = child.wait();
                let output = reader.join().unwrap_or_default();
                return Err(fail(
                    format!("did not finish within {} s", timeout.as_secs()),
                    output,
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(fail(format!("could not be waited for: {e}"), String::new())),
        }
    };
    let output = reader.join().unwrap_or_default();
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut stderr);
    }
    if !status.success() {
        return Err(fail(
            format!("exited with {status}"),
            format!("{output}{stderr}"),
        ));
    }
    if !output.lines().any(|l| l == "done") {
        return Err(fail("stopped before printing `done`".into(), output));
    }
    Ok(output)
}

/// One `<name> <obs> -> <action>` record.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The record's name.
    pub name: String,
    /// The observation.
    pub obs: Vec<f32>,
    /// The action: f32 values, or one discrete index as `f32`.
    pub action: Vec<f32>,
    /// A discrete index rather than f32 bits.
    pub discrete: bool,
    /// The controller was reset (a `<name> reset` record) just before.
    pub after_reset: bool,
}

/// One `time` record.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// The record's name.
    pub name: String,
    /// Calls timed.
    pub calls: f64,
    /// SysTick ticks for the calls.
    pub ticks: f64,
    /// Ticks for the same number of empty calls.
    pub empty: f64,
}

/// Everything a run printed, parsed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Output {
    /// `(loop instructions, ticks)`.
    pub calib: Option<(f64, f64)>,
    /// Samples in order.
    pub samples: Vec<Sample>,
    /// Timings in order.
    pub timings: Vec<Timing>,
    /// `stack <name> <bytes>`: the stack high-water mark of one call, in order.
    pub stacks: Vec<(String, u32)>,
}

fn word_bits(w: &str) -> Option<f32> {
    (w.len() == 8)
        .then(|| u32::from_str_radix(w, 16).ok())
        .flatten()
        .map(f32::from_bits)
}

impl Output {
    /// Parses the protocol; lines it does not know are ignored.
    ///
    /// ```
    /// use gpo_verify::firmware::Output;
    /// let text = "calib 200000 5000\nact 3f800000 -> bf000000\ntime act 200 4000 40\ndone\n";
    /// let out = Output::parse(text);
    /// assert_eq!(out.samples[0].obs, [1.0]);
    /// assert_eq!(out.samples[0].action, [-0.5]);
    /// // 40 instructions per tick; (4000 − 40) ticks over 200 calls.
    /// assert_eq!(out.instructions("act"), Some(792.0));
    /// ```
    pub fn parse(text: &str) -> Output {
        let mut out = Output::default();
        let mut reset = std::collections::BTreeSet::new();
        for line in text.lines() {
            let words: Vec<&str> = line.split_whitespace().collect();
            match words.as_slice() {
                ["calib", i, t] => {
                    if let (Ok(i), Ok(t)) = (i.parse(), t.parse()) {
                        out.calib = Some((i, t));
                    }
                }
                ["time", name, c, t, e] => {
                    if let (Ok(calls), Ok(ticks), Ok(empty)) = (c.parse(), t.parse(), e.parse()) {
                        out.timings.push(Timing {
                            name: (*name).to_owned(),
                            calls,
                            ticks,
                            empty,
                        });
                    }
                }
                ["stack", name, b] => {
                    if let Ok(b) = b.parse() {
                        out.stacks.push(((*name).to_owned(), b));
                    }
                }
                [name, "reset"] => {
                    reset.insert((*name).to_owned());
                }
                [name, rest @ ..] => {
                    let Some(arrow) = rest.iter().position(|w| *w == "->") else {
                        continue;
                    };
                    let (obs, action) = (&rest[..arrow], &rest[arrow + 1..]);
                    let Some(obs) = obs.iter().map(|w| word_bits(w)).collect::<Option<Vec<_>>>()
                    else {
                        continue;
                    };
                    let (action, discrete) = match action {
                        [one] if one.len() != 8 => match one.parse::<u32>() {
                            Ok(i) => (vec![i as f32], true),
                            Err(_) => continue,
                        },
                        words => match words.iter().map(|w| word_bits(w)).collect() {
                            Some(a) => (a, false),
                            None => continue,
                        },
                    };
                    out.samples.push(Sample {
                        name: (*name).to_owned(),
                        obs,
                        action,
                        discrete,
                        after_reset: reset.remove(*name),
                    });
                }
                _ => {}
            }
        }
        out
    }

    /// Instructions per SysTick tick, from the calibration record.
    pub fn instructions_per_tick(&self) -> Option<f64> {
        self.calib.filter(|c| c.1 > 0.0).map(|(i, t)| i / t)
    }

    /// The stack high-water mark printed for `name`, in bytes.
    pub fn stack(&self, name: &str) -> Option<u32> {
        self.stacks.iter().find(|(n, _)| n == name).map(|(_, b)| *b)
    }

    /// Instructions per call of the timed code named `name`, net of the empty loop.
    pub fn instructions(&self, name: &str) -> Option<f64> {
        let per_tick = self.instructions_per_tick()?;
        let t = self.timings.iter().find(|t| t.name == name)?;
        Some((t.ticks - t.empty) * per_tick / t.calls)
    }
}

/// Panic machinery that must not be linked: any of these in a symbol name
/// means some code path of the controller (or runtime) can panic.
pub const PANIC_SYMBOLS: [&str; 9] = [
    "panicking",
    "panic_bounds_check",
    "panic_fmt",
    "slice_index_order_fail",
    "slice_end_index_len_fail",
    "slice_start_index_len_fail",
    "unwrap_failed",
    "expect_failed",
    "panic_const",
];

/// Section sizes and panic symbols of a firmware ELF.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ElfReport {
    /// `.text` bytes (code, and small constants in literal pools).
    pub text: u64,
    /// `.rodata` bytes (weights).
    pub rodata: u64,
    /// `.data` bytes (initialised RAM, stored in flash too).
    pub data: u64,
    /// `.bss` bytes (zeroed RAM).
    pub bss: u64,
    /// Symbols naming panic machinery (should be empty).
    pub panic_symbols: Vec<String>,
}

impl ElfReport {
    /// Flash: `.text + .rodata + .data`.
    pub fn flash(&self) -> u64 {
        self.text + self.rodata + self.data
    }

    /// Reads `path`; an ELF without a symbol table is an error (the panic
    /// scan would see nothing and prove nothing).
    pub fn read(path: &Path) -> Result<ElfReport, FirmwareError> {
        let err = |reason: String| FirmwareError::Elf {
            path: path.to_owned(),
            reason,
        };
        let data = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        let file = object::File::parse(&*data).map_err(|e| err(e.to_string()))?;
        if file.symbols().count() < 50 {
            return Err(err(
                "has (almost) no symbol table; build without stripping".into()
            ));
        }
        let size = |name: &str| file.section_by_name(name).map_or(0, |s| s.size());
        Ok(ElfReport {
            text: size(".text"),
            rodata: size(".rodata"),
            data: size(".data"),
            bss: size(".bss"),
            panic_symbols: file
                .symbols()
                .filter_map(|s| s.name().ok().map(str::to_owned))
                .filter(|n| PANIC_SYMBOLS.iter().any(|p| n.contains(p)))
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_protocol() {
        let text = "calib 200000 5000\nmlp 3f800000 c0000000 -> 3f000000\ngru reset\ngru 00000000 -> 2\ngru 3f800000 -> 1\ntime mlp 200 1000 10\nstack mlp 712\nstack gru x\nnoise\nmlp zz -> 1\ndone\n";
        let o = Output::parse(text);
        assert_eq!(o.calib, Some((200000.0, 5000.0)));
        assert_eq!(o.stack("mlp"), Some(712));
        assert_eq!(o.stack("gru"), None, "a malformed record is skipped");
        assert_eq!(o.samples.len(), 3);
        assert_eq!(o.samples[0].obs, vec![1.0, -2.0]);
        assert_eq!(
            (o.samples[0].action.clone(), o.samples[0].discrete),
            (vec![0.5], false)
        );
        assert!(o.samples[1].after_reset && !o.samples[2].after_reset);
        assert_eq!(
            (o.samples[1].action.clone(), o.samples[1].discrete),
            (vec![2.0], true)
        );
        assert_eq!(o.instructions_per_tick(), Some(40.0));
        assert_eq!(o.instructions("mlp"), Some((1000.0 - 10.0) * 40.0 / 200.0));
        assert_eq!(o.instructions("gru"), None);
    }
}
