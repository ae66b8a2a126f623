//! Gives the bench's executables the rpath to the Embree 4 library that
//! fresco's build script found (it links fresco, and with it Embree).

fn main() {
    let lib_dir = std::env::var("DEP_FRESCO_EMBREE_LIB_DIR")
        .expect("fresco's build script reports where Embree 4 is");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");
}
