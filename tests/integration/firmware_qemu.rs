//! The golden controllers (two from seeded random-weight checkpoints with 0 env steps, `tests/support`'s fixture generator; two imported from PyTorch-made ONNX files) on a Cortex-M4F (QEMU `mps2-an386`), and in soft float on a Cortex-M3 (`mps2-an385`) and a Cortex-M0 (`microbit`), compute the host's bits, and their ELF has no panic machinery.
//!
//! Builds `fixtures/firmware` for each core's target, runs it under QEMU
//! with `-icount shift=0` (one instruction per virtual nanosecond), compares
//! every printed action with the host's generated code and interpreter, and
//! derives instructions per inference from SysTick, calibrated in the same
//! run against a loop of known length. The figures are printed and written
//! to `target/firmware/figures-<build>.txt`: for the M4F's portable build,
//! for the runtime's `arm-asm` feature, and for `m3` and `m0`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::support;

use std::path::PathBuf;
use std::time::Duration;

use gpo_export::interp::{Action, Interpreter};
use gpo_export::mcu_cost::{self, Mcu};
use gpo_export::model::Model;
use gpo_export::report::ExportReport;
use gpo_runtime::Policy;
use gpo_verify::firmware::{self, Core, ElfReport, Output};

fn target_dir() -> PathBuf {
    support::root().join("target/firmware")
}

fn build_firmware(core: Core, features: &[&str]) -> PathBuf {
    let mut extra = vec!["--locked"];
    extra.extend(features.iter().flat_map(|f| ["--features", f]));
    // Separate directories per core and feature set: the tests run in parallel.
    let dir = if core == Core::M4F {
        features.join("+")
    } else {
        core.name().to_lowercase()
    };
    firmware::build_for(
        core,
        &support::fixture("firmware"),
        &target_dir().join(dir),
        "gpo-firmware",
        &extra,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn panic_scan_detects_a_bounds_check() {
    let elf = build_firmware(Core::M4F, &["panic-probe"]);
    let found = ElfReport::read(&elf).unwrap().panic_symbols;
    assert!(
        found.iter().any(|n| n.contains("panic_bounds_check")),
        "scan missed the probe: {found:?}"
    );
}

#[test]
fn firmware_matches_host_bits_and_has_no_panics() {
    check_firmware(Core::M4F, &[]);
}

/// Without an FPU the same crate builds in soft float (the compiler's
/// IEEE-754 routines), so the bits are the host's; the cost per MAC is what
/// an FPU-less part pays for an f32 controller (`docs/firmware.md`): about
/// 170 instructions on the M3, about 290 on the M0 (Thumb-1 only).
#[test]
fn soft_float_cortex_m3_matches_host_bits_and_has_no_panics() {
    check_soft_float(Core::M3, 400.0);
}

/// The Cortex-M0 (Thumb-1 only, 16 KiB RAM on the microbit): the same bits.
#[test]
fn soft_float_cortex_m0_matches_host_bits_and_has_no_panics() {
    check_soft_float(Core::M0, 600.0);
}

/// [`check_firmware`] on an FPU-less `core`, with its instructions per MAC
/// between 20 (an FPU could not do better than a few) and `max`.
fn check_soft_float(core: Core, max: f64) {
    if !support::firmware_available_for(core) {
        return;
    }
    for (name, v) in check_firmware(core, &[]) {
        assert!(
            (20.0..max).contains(&v),
            "{name}: {v:.1} instructions per MAC on the {}",
            core.name()
        );
    }
}

/// The runtime's `arm-asm` dense block (`vldmia` weight loads) computes the
/// same bits, and brings the MLP fixtures to at most 3 instructions per MAC.
#[test]
fn arm_asm_firmware_matches_host_bits_and_has_no_panics() {
    let per_mac = check_firmware(Core::M4F, &["arm-asm"]);
    for name in ["mlp", "onnx-mlp"] {
        let v = per_mac.iter().find(|(n, _)| n == name).unwrap().1;
        assert!(
            v <= 3.0,
            "{name}: {v:.2} instructions per MAC with arm-asm (issue 10's bound is 3)"
        );
    }
}

/// Builds the firmware for `core` with `features`, checks every printed
/// action against the host, the ELF for panic machinery and (on the M4F,
/// which the export report estimates) the instructions and stack against the
/// export report, and returns instructions per MAC by fixture.
fn check_firmware(core: Core, features: &[&str]) -> Vec<(String, f64)> {
    let elf = build_firmware(core, features);
    let output =
        firmware::run_on(core, &elf, Duration::from_secs(300)).unwrap_or_else(|e| panic!("{e}"));
    let parsed = Output::parse(&output);

    // 1. Bits: every firmware action equals the host's generated code and interpreter.
    let mlp_model = Model::load(&support::golden_dir("mlp").join("model.json")).unwrap();
    let gru_model = Model::load(&support::golden_dir("gru").join("model.json")).unwrap();
    let mut mlp_interp = Interpreter::new(&mlp_model).unwrap();
    let mut gru_interp = Interpreter::new(&gru_model).unwrap();
    let mut gru_host = fixture_gru::Controller::new();
    // Imported from PyTorch's ONNX exports (fixtures/onnx): import → no_std → M4F.
    let onnx_mlp_model = Model::load(&support::golden_dir("onnx-mlp").join("model.json")).unwrap();
    let onnx_gru_model = Model::load(&support::golden_dir("onnx-gru").join("model.json")).unwrap();
    let mut onnx_mlp_interp = Interpreter::new(&onnx_mlp_model).unwrap();
    let mut onnx_gru_interp = Interpreter::new(&onnx_gru_model).unwrap();
    let mut onnx_gru_host = fixture_onnx_gru::Controller::new();
    // The int8 golden: integer kernels, the same on every core.
    let int8_model =
        gpo_export::qmodel::QModel::load(&support::golden_dir("mlp-int8").join("qmodel.json"))
            .unwrap();
    let mut int8_interp = gpo_export::qinterp::QInterpreter::new(&int8_model).unwrap();
    let history_int8_model =
        gpo_export::qmodel::QModel::load(&support::golden_dir("history-int8").join("qmodel.json"))
            .unwrap();
    let mut history_int8_interp =
        gpo_export::qinterp::QInterpreter::new(&history_int8_model).unwrap();
    let mut history_int8_host = fixture_history_int8::Controller::new();
    let (mut n_mlp, mut n_gru, mut n_onnx_mlp, mut n_onnx_gru, mut n_int8) = (0, 0, 0, 0, 0);
    let mut n_history_int8 = 0;
    for sample in &parsed.samples {
        match sample.name.as_str() {
            "mlp" => {
                let obs: [f32; fixture_mlp::OBS_DIM] = sample.obs.clone().try_into().unwrap();
                let firmware: Vec<u32> = sample.action.iter().map(|v| v.to_bits()).collect();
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
                assert!(!sample.discrete);
                assert_eq!(firmware, host, "mlp {sample:?}");
                assert_eq!(firmware, interp, "mlp {sample:?}");
                n_mlp += 1;
            }
            "gru" => {
                if sample.after_reset {
                    gru_host.reset();
                    gru_interp.reset();
                }
                let obs: [f32; fixture_gru::OBS_DIM] = sample.obs.clone().try_into().unwrap();
                assert!(sample.discrete);
                let firmware = sample.action[0] as usize;
                assert_eq!(firmware, gru_host.act(&obs), "gru {sample:?}");
                assert_eq!(
                    Action::Discrete(firmware),
                    gru_interp.act(&obs).unwrap(),
                    "gru {sample:?}"
                );
                n_gru += 1;
            }
            "onnx-mlp" => {
                let obs: [f32; fixture_onnx_mlp::OBS_DIM] = sample.obs.clone().try_into().unwrap();
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
                let firmware = bits(&sample.action);
                let host = bits(&fixture_onnx_mlp::Controller::new().act(&obs));
                let interp = bits(&onnx_mlp_interp.act(&obs).unwrap().to_vec());
                assert_eq!(firmware, host, "onnx-mlp {sample:?}");
                assert_eq!(firmware, interp, "onnx-mlp {sample:?}");
                n_onnx_mlp += 1;
            }
            "onnx-gru" => {
                if sample.after_reset {
                    onnx_gru_host.reset();
                    onnx_gru_interp.reset();
                }
                let obs: [f32; fixture_onnx_gru::OBS_DIM] = sample.obs.clone().try_into().unwrap();
                let firmware = sample.action[0] as usize;
                assert_eq!(firmware, onnx_gru_host.act(&obs), "onnx-gru {sample:?}");
                assert_eq!(
                    Action::Discrete(firmware),
                    onnx_gru_interp.act(&obs).unwrap(),
                    "onnx-gru {sample:?}"
                );
                n_onnx_gru += 1;
            }
            "mlp-int8" => {
                let obs: [f32; fixture_mlp_int8::OBS_DIM] = sample.obs.clone().try_into().unwrap();
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
                let firmware = bits(&sample.action);
                let host = bits(&fixture_mlp_int8::Controller::new().act(&obs));
                let interp = bits(&int8_interp.act(&obs).unwrap().to_vec());
                assert_eq!(firmware, host, "mlp-int8 {sample:?}");
                assert_eq!(firmware, interp, "mlp-int8 {sample:?}");
                n_int8 += 1;
            }
            "history-int8" => {
                if sample.after_reset {
                    history_int8_host.reset();
                    history_int8_interp.reset();
                }
                let obs: [f32; fixture_history_int8::OBS_DIM] =
                    sample.obs.clone().try_into().unwrap();
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
                let firmware = bits(&sample.action);
                let host = bits(&history_int8_host.act(&obs));
                let interp = bits(&history_int8_interp.act(&obs).unwrap().to_vec());
                assert_eq!(firmware, host, "history-int8 {sample:?}");
                assert_eq!(firmware, interp, "history-int8 {sample:?}");
                n_history_int8 += 1;
            }
            other => panic!("unexpected record {other}"),
        }
    }
    assert!(
        n_mlp >= 20
            && n_gru >= 20
            && n_onnx_mlp >= 20
            && n_onnx_gru >= 20
            && n_int8 >= 20
            && n_history_int8 >= 20,
        "compared {n_mlp} mlp, {n_gru} gru, {n_onnx_mlp} onnx-mlp, {n_onnx_gru} onnx-gru, {n_int8} mlp-int8 and {n_history_int8} history-int8 steps"
    );
    assert_eq!(
        parsed.samples.iter().filter(|s| s.after_reset).count(),
        9,
        "each gru and the history-int8 are reset every 8 of their 24 steps"
    );

    // 2. Instructions per inference, from SysTick calibrated in the same run.
    let per_tick = parsed.instructions_per_tick().expect("calibration line");
    assert!(
        (per_tick - core.instructions_per_tick()).abs() < 1.0,
        "expected {} instructions per SysTick tick on the {} with -icount shift=0, got {per_tick}",
        core.instructions_per_tick(),
        core.name()
    );
    let build = match (core, features.is_empty()) {
        (Core::M4F, true) => "portable".to_owned(),
        (Core::M4F, false) => features.join("+"),
        (other, _) => other.name().to_lowercase(),
    };
    let mut figures =
        format!("[{build}] instructions per SysTick tick (calibrated): {per_tick:.2}\n");
    let mut per_mac_all = Vec::new();
    // The int8 controller against the f32 one on the same network.
    let int8 = parsed.instructions("mlp-int8").expect("timing line");
    let f32_mlp = parsed.instructions("mlp").expect("timing line");
    let int8_stack = parsed.stack("mlp-int8").expect("stack line");
    figures += &format!(
        "mlp-int8: {int8:.0} instructions per inference, {} MACs, {:.2} instructions per MAC (the f32 mlp takes {:.1}x as many); stack high-water mark {int8_stack} B; flash for parameters {} B (f32: {} B)\n",
        fixture_mlp_int8::MACS,
        int8 / fixture_mlp_int8::MACS as f64,
        f32_mlp / int8,
        fixture_mlp_int8::WEIGHT_BYTES,
        fixture_mlp::WEIGHT_BYTES,
    );
    let history_int8 = parsed.instructions("history-int8").expect("timing line");
    let history_int8_stack = parsed.stack("history-int8").expect("stack line");
    figures += &format!(
        "history-int8: {history_int8:.0} instructions per inference, {} MACs, {:.2} instructions per MAC; stack high-water mark {history_int8_stack} B; flash for parameters {} B\n",
        fixture_history_int8::MACS,
        history_int8 / fixture_history_int8::MACS as f64,
        fixture_history_int8::WEIGHT_BYTES,
    );
    // The export report's int8 estimates (gpo_export::mcu_cost), fitted to these counts.
    let mcu = match core {
        Core::M0 => Mcu::M0,
        Core::M3 => Mcu::M3,
        Core::M4F => Mcu::M4F,
    };
    for (name, measured, macs, inputs) in [
        (
            "mlp-int8",
            int8,
            fixture_mlp_int8::MACS,
            fixture_mlp_int8::OBS_DIM,
        ),
        (
            "history-int8",
            history_int8,
            fixture_history_int8::MACS,
            fixture_history_int8::INPUT_DIM,
        ),
    ] {
        let estimate = mcu_cost::int8_instructions(macs, inputs, mcu) as f64;
        figures += &format!(
            "  {name}: export report estimates {estimate:.0} instructions ({:+.1} %)\n",
            100.0 * (estimate / measured - 1.0)
        );
        assert!(
            (estimate / measured - 1.0).abs() <= 0.15,
            "{name} [{build}]: estimate {estimate:.0} vs {measured:.0} measured"
        );
    }
    // Thumb-1's eight low registers make the M0 spill the block's accumulators.
    let int8_max = if core == Core::M0 { 16.0 } else { 8.0 };
    assert!(
        (1.0..int8_max).contains(&(int8 / fixture_mlp_int8::MACS as f64)),
        "mlp-int8: {int8} instructions on the {}",
        core.name()
    );
    for (name, macs) in [
        ("mlp", fixture_mlp::MACS),
        ("gru", fixture_gru::MACS),
        ("onnx-mlp", fixture_onnx_mlp::MACS),
        ("onnx-gru", fixture_onnx_gru::MACS),
    ] {
        let per_inference = parsed.instructions(name).expect("timing line");
        let per_mac = per_inference / macs as f64;
        let stack = parsed.stack(name).expect("stack line");
        figures += &format!(
            "{name}: {per_inference:.0} instructions per inference, {macs} MACs, {per_mac:.2} instructions per MAC; stack high-water mark {stack} B\n"
        );
        per_mac_all.push((name.to_owned(), per_mac));
        assert!(stack >= 64, "{name}: the painted stack shows {stack} B");
        if let Some(estimate) = mcu_cost::soft_float_instructions(macs, mcu) {
            // Soft float: the export report's per-MAC estimate.
            let estimate = estimate as f64;
            figures += &format!(
                "  export report: {estimate:.0} instructions estimated in soft float ({:+.1} %)\n",
                100.0 * (estimate / per_inference - 1.0)
            );
            assert!(
                (estimate / per_inference - 1.0).abs() <= 0.15,
                "{name} [{build}]: soft-float estimate {estimate:.0} vs {per_inference:.0} measured"
            );
            continue;
        }
        // The export report's M4F estimates, calibrated against these counts.
        let report =
            ExportReport::new(&Model::load(&support::golden_dir(name).join("model.json")).unwrap())
                .unwrap();
        let k = usize::from(!features.is_empty());
        let estimate = report.m4f_total[k] as f64;
        figures += &format!(
            "  export report: {estimate:.0} instructions estimated ({:+.1} %), stack at most {} B\n",
            100.0 * (estimate / per_inference - 1.0),
            report.stack_bytes[k]
        );
        assert!(
            (estimate / per_inference - 1.0).abs() <= 0.15,
            "{name} [{build}]: estimate {estimate:.0} vs {per_inference:.0} measured"
        );
        assert!(
            stack as usize <= report.stack_bytes[k],
            "{name} [{build}]: stack {stack} B above the report's {} B",
            report.stack_bytes[k]
        );
        // A guard against regressions (and against a measurement that reads nothing).
        assert!(
            (1.0..12.0).contains(&per_mac),
            "{name}: {per_mac} instructions per MAC"
        );
    }

    // 3. No panic machinery anywhere in the ELF.
    let elf_report = ElfReport::read(&elf).unwrap();
    assert!(
        elf_report.panic_symbols.is_empty(),
        "panic machinery linked into the firmware: {:?}",
        elf_report.panic_symbols
    );

    // 4. Section sizes next to the export report.
    let ElfReport {
        text,
        rodata,
        data,
        bss,
        ..
    } = elf_report;
    figures += &format!(
        "ELF: .text {text} B, .rodata {rodata} B, .data {data} B, .bss {bss} B (flash = text + rodata + data = {} B)\n",
        text + rodata + data
    );
    figures += &format!(
        "export report: mlp weights {} B, RAM {} B; gru weights {} B, RAM {} B; onnx-mlp weights {} B, RAM {} B; onnx-gru weights {} B, RAM {} B\n",
        fixture_mlp::WEIGHT_BYTES,
        fixture_mlp::RAM_BYTES,
        fixture_gru::WEIGHT_BYTES,
        fixture_gru::RAM_BYTES,
        fixture_onnx_mlp::WEIGHT_BYTES,
        fixture_onnx_mlp::RAM_BYTES,
        fixture_onnx_gru::WEIGHT_BYTES,
        fixture_onnx_gru::RAM_BYTES,
    );
    // Weights are `static`s in flash; LLVM moves small ones (normaliser,
    // limits, alphas) into literal pools in .text, so compare with all of flash.
    assert!(
        (text + rodata) as usize
            >= fixture_mlp::WEIGHT_BYTES
                + fixture_gru::WEIGHT_BYTES
                + fixture_onnx_mlp::WEIGHT_BYTES
                + fixture_onnx_gru::WEIGHT_BYTES
                + fixture_mlp_int8::WEIGHT_BYTES,
        "{figures}"
    );
    print!("{figures}");
    std::fs::write(target_dir().join(format!("figures-{build}.txt")), &figures).unwrap();
    per_mac_all
}
