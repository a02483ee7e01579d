//! With the `ompl` feature: compiles the OMPL harness of `benches/ompl.rs` and links it,
//! with OMPL 1.5 (Debian: libompl-dev), into the benches only.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    #[cfg(feature = "ompl")]
    ompl();
}

#[cfg(feature = "ompl")]
fn ompl() {
    let harness = "benches/ompl/harness.cpp";
    println!("cargo::rerun-if-changed={harness}");
    let include = std::env::var("OMPL_INCLUDE").unwrap_or("/usr/include/ompl-1.5".into());
    cc::Build::new()
        .cpp(true)
        .std("c++17")
        .opt_level(3)
        .file(harness)
        .include(&include)
        .include("/usr/include/eigen3")
        .cargo_metadata(false)
        .compile("nmf_ompl_harness");
    let out = std::env::var("OUT_DIR").unwrap();
    println!("cargo::rustc-link-arg-benches={out}/libnmf_ompl_harness.a");
    println!("cargo::rustc-link-arg-benches=-lompl");
    println!("cargo::rustc-link-arg-benches=-lstdc++");
}
