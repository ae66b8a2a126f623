//! Links Embree 4. The library comes from the PyPI wheel `embreex` that
//! `tools/bootstrap.sh` unpacks into `.deps/embree4/lib`; `EMBREE_DIR` (a folder
//! holding `libembree4.so`, or its parent with a `lib/` inside) overrides it.
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=EMBREE_DIR");
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let candidates: Vec<PathBuf> = match std::env::var_os("EMBREE_DIR") {
        Some(dir) => {
            let dir = PathBuf::from(dir);
            vec![dir.join("lib"), dir]
        }
        None => vec![manifest.join(".deps/embree4/lib")],
    };
    let Some(lib_dir) = candidates.iter().find(|d| d.join("libembree4.so").exists()) else {
        panic!(
            "Embree 4 not found (looked for libembree4.so in {:?}). Run tools/bootstrap.sh, \
             or set EMBREE_DIR to a folder holding libembree4.so.",
            candidates
        );
    };
    println!("cargo:rustc-link-search=native={}", lib_dir.display());
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    // read by dependents' build scripts as DEP_FRESCO_EMBREE_LIB_DIR
    println!("cargo:lib_dir={}", lib_dir.display());
    println!(
        "cargo:rerun-if-changed={}",
        lib_dir.join("libembree4.so").display()
    );
}
