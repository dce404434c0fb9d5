// The wheel carries MuJoCo's library in dynagoal/_vendor/lib/ (scripts/python_install.sh puts it
// there), so the extension finds it relative to itself wherever pip installs it; no
// LD_LIBRARY_PATH, no absolute path from the build machine.
fn main() {
    println!("cargo::rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN/_vendor/lib");
}
