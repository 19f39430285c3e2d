//! Puts `memory.x` on the linker search path, links with cortex-m-rt's `link.x`, and writes the
//! controller capacities `N`, `L`, `H` from `PWLCTL_PIL_N`, `PWLCTL_PIL_L`, `PWLCTL_PIL_H`
//! (defaults 2, 2, 1: the paper's actuator) into `$OUT_DIR/sizes.rs`.

use std::path::PathBuf;
use std::{env, fs};

/// The largest state dimension, region count and half-spaces per region a build accepts.
const MAX: [usize; 3] = [4, 4, 4];

fn size(var: &str, default: usize, max: usize) -> usize {
    println!("cargo:rerun-if-env-changed={var}");
    let v = match env::var(var) {
        Ok(s) => s
            .trim()
            .parse::<usize>()
            .unwrap_or_else(|_| panic!("{var}={s:?} is not a number")),
        Err(_) => default,
    };
    assert!(
        (1..=max).contains(&v),
        "{var}={v}: the PIL firmware supports 1 to {max}"
    );
    v
}

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::write(out.join("memory.x"), include_bytes!("memory.x")).expect("write memory.x");
    let n = size("PWLCTL_PIL_N", 2, MAX[0]);
    let l = size("PWLCTL_PIL_L", 2, MAX[1]);
    let h = size("PWLCTL_PIL_H", 1, MAX[2]);
    fs::write(
        out.join("sizes.rs"),
        format!(
            "/// States.\npub const N: usize = {n};\n/// Region capacity.\npub const L: usize = {l};\n\
             /// Half-space capacity per region.\npub const H: usize = {h};\n"
        ),
    )
    .expect("write sizes.rs");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
}
