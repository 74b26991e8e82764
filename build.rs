//! `cfg(has_avx512)` where the compiler has the AVX-512 intrinsics (stable since Rust 1.89;
//! the crate's minimum is older): the fused kernel's AVX-512 variant is compiled only then,
//! and AVX-512 machines otherwise run its AVX2 + FMA variant (the same numbers).

use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rustc-check-cfg=cfg(has_avx512)");
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let version = Command::new(rustc)
        .arg("--version")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .unwrap_or_default();
    // "rustc 1.95.0 (…)": the minor version of a 1.x compiler.
    let minor = version
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.split('.').nth(1))
        .and_then(|m| m.parse::<u32>().ok())
        .unwrap_or(0);
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    if arch == "x86_64" && minor >= 89 {
        println!("cargo:rustc-cfg=has_avx512");
    }
}
