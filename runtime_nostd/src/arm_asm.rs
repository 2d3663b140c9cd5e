//! Cortex-M4F inline assembly for the 16-output dense block (feature `arm-asm`): `vldmia` loads eight weights in one instruction.
//!
//! The arithmetic is the portable kernel's, instruction for instruction:
//! each output starts from its bias and gets `vmla.f32 acc, w, x` for
//! `i = 0, 1, …`; on this core `vmla` rounds the product before the add, so
//! it is `acc + fl(w·x)` rounded, exactly what `acc += w * x` compiles to
//! without the feature. What changes is the loads: LLVM issues one `vldr` per
//! weight (about 2.25 instructions per multiply-accumulate), this issues one
//! `vldmia` per eight (about 1.3). `tests/integration/firmware_qemu.rs` checks the bits
//! against the host, which runs the portable kernel.
//!
//! Rust's `sreg` operand classes need the `vfp2` target feature, which
//! `thumbv7em-none-eabihf` does not declare (its FPU is single precision
//! only), so the block uses no FP operands: it saves the FP registers it
//! touches (`s0`–`s25`) on the stack, works in them, stores the results to
//! memory and restores them. The compiler sees only pointer operands.
#![allow(unsafe_code)]

use core::arch::asm;

/// `y[k] = b[k] + Σ_i w[16·i + k]·x[i]` for `i` in `0..x.len()`, `k` in `0..16`.
///
/// Does nothing unless `w` holds at least `16·x.len()` values.
#[inline(always)]
pub fn block16(w: &[f32], b: &[f32; 16], x: &[f32], y: &mut [f32; 16]) {
    let n = x.len();
    if n == 0 {
        *y = *b;
        return;
    }
    if w.len() < 16 * n {
        return;
    }
    // SAFETY: reads 16·n values from `w` (checked above), n from `x` and 16
    // from `b`, writes 16 to `y`, all in bounds of the borrowed slices; the
    // FP registers it uses are pushed first and popped last (104 bytes of
    // stack, 8-aligned); flags are clobbered (not declared preserved).
    unsafe {
        asm!(
            "vpush {{s0-s25}}",
            "vldmia {b}, {{s0-s15}}",
            "2:",
            "vldmia {x}!, {{s24}}",
            "vldmia {w}!, {{s16-s23}}",
            "vmla.f32 s0, s16, s24",
            "vmla.f32 s1, s17, s24",
            "vmla.f32 s2, s18, s24",
            "vmla.f32 s3, s19, s24",
            "vmla.f32 s4, s20, s24",
            "vmla.f32 s5, s21, s24",
            "vmla.f32 s6, s22, s24",
            "vmla.f32 s7, s23, s24",
            "vldmia {w}!, {{s16-s23}}",
            "vmla.f32 s8, s16, s24",
            "vmla.f32 s9, s17, s24",
            "vmla.f32 s10, s18, s24",
            "vmla.f32 s11, s19, s24",
            "vmla.f32 s12, s20, s24",
            "vmla.f32 s13, s21, s24",
            "vmla.f32 s14, s22, s24",
            "vmla.f32 s15, s23, s24",
            "subs {n}, {n}, #1",
            "bne 2b",
            "vstmia {y}, {{s0-s15}}",
            "vpop {{s0-s25}}",
            b = in(reg) b.as_ptr(),
            y = in(reg) y.as_mut_ptr(),
            x = inout(reg) x.as_ptr() => _,
            w = inout(reg) w.as_ptr() => _,
            n = inout(reg) n => _,
        );
    }
}
