//! The golden controllers on a Cortex-M4F (QEMU `mps2-an386`) compute the host's bits, and their ELF has no panic machinery.
//!
//! Builds `fixtures/firmware` for `thumbv7em-none-eabihf`, runs it under QEMU
//! with `-icount shift=0` (one instruction per virtual nanosecond), compares
//! every printed action with the host's generated code and interpreter, and
//! derives instructions per inference from SysTick, calibrated in the same
//! run against a loop of known length. The figures are printed and written
//! to `target/firmware/figures.txt`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod support;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gpo_export::interp::{Action, Interpreter};
use gpo_export::model::Model;
use gpo_runtime::Policy;
use object::{Object, ObjectSection, ObjectSymbol};

const TARGET: &str = "thumbv7em-none-eabihf";

fn target_dir() -> PathBuf {
    support::root().join("target/firmware")
}

fn build_firmware(features: &[&str]) -> PathBuf {
    let dir = support::fixture("firmware");
    let out = Command::new(env!("CARGO"))
        .args(["build", "--release", "--locked"])
        .args(features.iter().flat_map(|f| ["--features", f]))
        .current_dir(&dir)
        // Separate directories per feature set: the tests run in parallel.
        .env("CARGO_TARGET_DIR", target_dir().join(features.join("+")))
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "firmware build failed (is the target installed? `rustup target add {TARGET}`):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    target_dir()
        .join(features.join("+"))
        .join(TARGET)
        .join("release/gpo-firmware")
}

fn run_qemu(elf: &Path) -> String {
    let mut child = Command::new("qemu-system-arm")
        .args(["-cpu", "cortex-m4", "-machine", "mps2-an386", "-nographic"])
        .args(["-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-kernel"])
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("qemu-system-arm not found: `apt-get install -y qemu-system-arm` (QEMU ≥ 7.2 has mps2-an386)");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(300) {
            child.kill().unwrap();
            panic!("QEMU did not finish within 300 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stdout = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert!(
        status.success(),
        "firmware exited with {status}:\n{stdout}\n{stderr}"
    );
    assert!(
        stdout.lines().any(|l| l == "done"),
        "firmware output incomplete:\n{stdout}"
    );
    stdout
}

fn bits(words: &[&str]) -> Vec<f32> {
    words
        .iter()
        .map(|w| f32::from_bits(u32::from_str_radix(w, 16).unwrap()))
        .collect()
}

/// Panic machinery that must not be linked: any of these in a symbol name
/// means some code path of the controller (or runtime) can panic.
const PANIC_SYMBOLS: [&str; 9] = [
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

/// Symbols that name panic machinery; asserts the symbol table is there to read.
fn panic_symbols(file: &object::File<'_>) -> Vec<String> {
    assert!(
        file.symbols().count() > 50,
        "the ELF keeps its symbol table (not stripped)"
    );
    file.symbols()
        .filter_map(|s| s.name().ok().map(str::to_owned))
        .filter(|n| PANIC_SYMBOLS.iter().any(|p| n.contains(p)))
        .collect()
}

#[test]
fn panic_scan_detects_a_bounds_check() {
    let elf = build_firmware(&["panic-probe"]);
    let data = std::fs::read(&elf).unwrap();
    let found = panic_symbols(&object::File::parse(&*data).unwrap());
    assert!(
        found.iter().any(|n| n.contains("panic_bounds_check")),
        "scan missed the probe: {found:?}"
    );
}

#[test]
fn firmware_matches_host_bits_and_has_no_panics() {
    let elf = build_firmware(&[]);
    let output = run_qemu(&elf);

    // 1. Bits: every firmware action equals the host's generated code and interpreter.
    let mlp_model = Model::load(&support::golden_dir("mlp").join("model.json")).unwrap();
    let gru_model = Model::load(&support::golden_dir("gru").join("model.json")).unwrap();
    let mut mlp_interp = Interpreter::new(&mlp_model).unwrap();
    let mut gru_interp = Interpreter::new(&gru_model).unwrap();
    let mut gru_host = fixture_gru::Controller::new();
    let (mut calib, mut times) = (None, vec![]);
    let (mut n_mlp, mut n_gru) = (0, 0);
    for line in output.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["calib", instr, ticks] => {
                calib = Some((instr.parse::<f64>().unwrap(), ticks.parse::<f64>().unwrap()))
            }
            ["mlp", rest @ ..] => {
                let (obs, act) = rest.split_at(fixture_mlp::OBS_DIM);
                let obs: [f32; fixture_mlp::OBS_DIM] = bits(obs).try_into().unwrap();
                let firmware: Vec<u32> = bits(&act[1..]).iter().map(|v| v.to_bits()).collect();
                let host: Vec<u32> = fixture_mlp::Controller::new()
                    .act(&obs)
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
                let interp: Vec<u32> = mlp_interp
                    .act(&obs)
                    .unwrap()
                    .to_vec()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
                assert_eq!(firmware, host, "mlp {line}");
                assert_eq!(firmware, interp, "mlp {line}");
                n_mlp += 1;
            }
            ["gru", "reset"] => {
                gru_host.reset();
                gru_interp.reset();
            }
            ["gru", rest @ ..] => {
                let (obs, act) = rest.split_at(fixture_gru::OBS_DIM);
                let obs: [f32; fixture_gru::OBS_DIM] = bits(obs).try_into().unwrap();
                let firmware: usize = act[1].parse().unwrap();
                assert_eq!(firmware, gru_host.act(&obs), "gru {line}");
                assert_eq!(
                    Action::Discrete(firmware),
                    gru_interp.act(&obs).unwrap(),
                    "gru {line}"
                );
                n_gru += 1;
            }
            ["time", name, calls, ticks, empty] => times.push((
                name.to_string(),
                calls.parse::<f64>().unwrap(),
                ticks.parse::<f64>().unwrap(),
                empty.parse::<f64>().unwrap(),
            )),
            _ => {}
        }
    }
    assert!(
        n_mlp >= 20 && n_gru >= 20,
        "compared {n_mlp} mlp and {n_gru} gru steps"
    );

    // 2. Instructions per inference, from SysTick calibrated in the same run.
    let (calib_instr, calib_ticks) = calib.expect("calibration line");
    let per_tick = calib_instr / calib_ticks;
    assert!(
        (per_tick - 40.0).abs() < 1.0,
        "expected 40 instructions per 25 MHz tick with -icount shift=0, got {per_tick}"
    );
    let mut figures = format!("instructions per SysTick tick (calibrated): {per_tick:.2}\n");
    for (name, calls, ticks, empty) in &times {
        let macs = if name == "mlp" {
            fixture_mlp::MACS
        } else {
            fixture_gru::MACS
        } as f64;
        let per_inference = (ticks - empty) * per_tick / calls;
        let per_mac = per_inference / macs;
        figures += &format!(
            "{name}: {per_inference:.0} instructions per inference, {macs} MACs, {per_mac:.2} instructions per MAC\n"
        );
        // A guard against regressions (and against a measurement that reads nothing).
        assert!(
            (1.0..12.0).contains(&per_mac),
            "{name}: {per_mac} instructions per MAC"
        );
    }

    // 3. No panic machinery anywhere in the ELF.
    let data = std::fs::read(&elf).unwrap();
    let file = object::File::parse(&*data).unwrap();
    let panicky = panic_symbols(&file);
    assert!(
        panicky.is_empty(),
        "panic machinery linked into the firmware: {panicky:?}"
    );

    // 4. Section sizes next to the export report.
    let size = |name: &str| file.section_by_name(name).map_or(0, |s| s.size());
    let (text, rodata, data_, bss) = (size(".text"), size(".rodata"), size(".data"), size(".bss"));
    figures += &format!(
        "ELF: .text {text} B, .rodata {rodata} B, .data {data_} B, .bss {bss} B (flash = text + rodata + data = {} B)\n",
        text + rodata + data_
    );
    figures += &format!(
        "export report: mlp weights {} B, RAM {} B; gru weights {} B, RAM {} B (weights sum {} B)\n",
        fixture_mlp::WEIGHT_BYTES,
        fixture_mlp::RAM_BYTES,
        fixture_gru::WEIGHT_BYTES,
        fixture_gru::RAM_BYTES,
        fixture_mlp::WEIGHT_BYTES + fixture_gru::WEIGHT_BYTES
    );
    // Weights are `static`s in flash; LLVM moves small ones (normaliser,
    // limits, alphas) into literal pools in .text, so compare with all of flash.
    assert!(
        (text + rodata) as usize >= fixture_mlp::WEIGHT_BYTES + fixture_gru::WEIGHT_BYTES,
        "{figures}"
    );
    print!("{figures}");
    std::fs::write(target_dir().join("figures.txt"), &figures).unwrap();
}
