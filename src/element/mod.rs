//! Element kernels: local residuals and tangents, no global data, no allocation.
//!
//! * [`hex8`]: the mixed Q1/P0 hexahedron for the incompressible tissue matrix;
//! * [`line`]: 1-D fibres embedded in a host hexahedron (tendon and active fibres).

pub mod hex8;
pub mod line;

/// Clears the upper halves of the vector registers (`vzeroupper`) where the CPU has AVX.
///
/// The element kernels are compiled for the baseline x86-64 (SSE2 instructions). After
/// AVX-512 code, faer's dense products among it, has left the upper register state
/// dirty, every SSE instruction on some CPUs carries a false dependency on the register's
/// upper half; measured on this project's AMD EPYC build machine, the hex8 kernel with its
/// tangent took 12.4 µs per element inside the reduced model's evaluation loop against
/// 2.9 µs with the state cleared first (the same inputs, the same compiled function).
/// Called at the entry of the hex8 kernel with its tangent and residual
/// (`hex8::hex8_with_geometric_pressure`, the path of every full-model element call and
/// of the reduced model's tangents); the reduced model's residual kernel runs compiled for
/// AVX2 (VEX-encoded, not affected). Costs a cycle or two; nothing on other architectures.
/// `examples/kernel_bench.rs` has a row that measures the kernel after a faer product.
#[inline(always)]
pub fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, the feature the function is compiled for.
            unsafe { vzeroupper() }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn vzeroupper() {
    std::arch::x86_64::_mm256_zeroupper()
}
