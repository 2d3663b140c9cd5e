//! Instructions per `act` on Cortex-M cores without the M4F's FPU model: the int8 controller on M0/M3/M4F and the f32 one in soft float on M0/M3, fitted to QEMU counts.
//!
//! Two terms, read off QEMU `-icount` counts of the golden controllers
//! (`tests/integration/firmware_qemu.rs`, 2026-12-18, release builds):
//!
//! - **int8** (`gpo_runtime::quant`): a per-MAC cost (the blocked kernel
//!   with its requantisation, spread over the MACs it serves) and a
//!   per-input cost (the f32 observation quantised in software, clamped and
//!   copied into the window). Fitted exactly to `mlp-int8` (4 736 MACs, 8
//!   inputs) and `history-int8` (112 MACs, 6 window inputs) on each core.
//! - **f32 in soft float**: one cost per MAC (the libgcc/compiler-builtins
//!   `__aeabi_fmul`/`__aeabi_fadd` pair dominates; the activations' share
//!   is folded in), the mean of the four f32 goldens' per-MAC counts, each
//!   within 10 % of it. The M4F's FPU build has its own model ([`crate::m4f`]).
//!
//! `firmware_qemu` checks every golden's estimate against its measurement on
//! every core (within 15 %), so a kernel change that moves the counts
//! fails the test until the constants here move with it. Counts are
//! instructions, not cycles.

use serde::Serialize;

/// A Cortex-M core of the firmware tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Mcu {
    /// Cortex-M0 (Thumb-1, no FPU).
    M0,
    /// Cortex-M3 (Thumb-2, no FPU).
    M3,
    /// Cortex-M4F (single-precision FPU).
    M4F,
}

impl Mcu {
    /// Every core, smallest first.
    pub const ALL: [Mcu; 3] = [Mcu::M0, Mcu::M3, Mcu::M4F];

    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Mcu::M0 => "Cortex-M0",
            Mcu::M3 => "Cortex-M3",
            Mcu::M4F => "Cortex-M4F",
        }
    }
}

/// `(per MAC, per input)` instructions of the int8 controller.
fn int8_terms(mcu: Mcu) -> (f64, f64) {
    match mcu {
        Mcu::M0 => (10.46, 821.0),
        Mcu::M3 => (4.01, 542.0),
        Mcu::M4F => (4.00, 204.0),
    }
}

/// Estimated instructions per `act` of an int8 controller of `macs`
/// multiply-accumulates that reads `inputs` f32 values (the whole window of
/// a history controller).
pub fn int8_instructions(macs: usize, inputs: usize, mcu: Mcu) -> u64 {
    let (per_mac, per_input) = int8_terms(mcu);
    (per_mac * macs as f64 + per_input * inputs as f64).round() as u64
}

/// Estimated instructions per `act` of an f32 controller of `macs`
/// multiply-accumulates built for an FPU-less core (soft float); `None`
/// for the M4F, whose FPU build [`crate::m4f`] estimates.
pub fn soft_float_instructions(macs: usize, mcu: Mcu) -> Option<u64> {
    let per_mac = match mcu {
        Mcu::M0 => 298.0,
        Mcu::M3 => 172.0,
        Mcu::M4F => return None,
    };
    Some((per_mac * macs as f64).round() as u64)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn the_fits_reproduce_the_counts_they_were_read_from() {
        // (MACs, inputs, measured M0, M3, M4F) of mlp-int8 and history-int8.
        for (macs, inputs, counts) in [
            (4736, 8, [56_118.0, 23_326.0, 20_574.0]),
            (112, 6, [6_100.0, 3_703.0, 1_673.0]),
        ] {
            for (mcu, measured) in Mcu::ALL.into_iter().zip(counts) {
                let e = int8_instructions(macs, inputs, mcu) as f64;
                assert!(
                    (e / measured - 1.0).abs() < 0.01,
                    "{mcu:?}: {e} vs {measured}"
                );
            }
        }
        assert_eq!(soft_float_instructions(100, Mcu::M4F), None);
        assert!(
            soft_float_instructions(4736, Mcu::M3).unwrap()
                > 100 * int8_instructions(4736, 8, Mcu::M3) / 4
        );
    }
}
