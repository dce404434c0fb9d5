// mujoco-rs links libmujoco.so but sets no rpath; embed the set-up directory so that binaries and
// tests run without LD_LIBRARY_PATH. Shared with the dynagoal binary's package.
fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
