//! The instruction-set check that runs before anything else: `.cargo/config.toml` builds with
//! `target-cpu=native`, so a binary built on one machine (a cluster's login node, say) may use
//! instructions another machine (a compute node) lacks, and would die there of SIGILL at its
//! first vectorised loop. This turns that into an error that says what to do.
//!
//! The check itself is compiled with the same flags, so it must not give the compiler anything
//! to vectorise: CPUID words go through `black_box` into scalar bit tests on one `u64`, and the
//! report is written piece by piece through the standard library (which is compiled for the
//! baseline x86-64, whatever our flags). Checked on an AMD EPYC Zen 3 with a binary built for
//! `target-cpu=sapphirerapids` (docs/implementation-notes.md, "Builds for the compiling CPU").

/// The x86 extensions `target-cpu=native` may enable that a CPU of another kind can lack,
/// each with where CPUID reports it: `(name, leaf, subleaf, register, bit)`, the register as
/// 0..4 for EAX, EBX, ECX, EDX. Kept to extensions the compiler uses in general code; the AMX
/// kernel detects its own at run time.
#[cfg(target_arch = "x86_64")]
const FEATURES: [(&str, u32, u32, u8, u32); 28] = [
    ("sse3", 1, 0, 2, 0),
    ("ssse3", 1, 0, 2, 9),
    ("fma", 1, 0, 2, 12),
    ("sse4.1", 1, 0, 2, 19),
    ("sse4.2", 1, 0, 2, 20),
    ("movbe", 1, 0, 2, 22),
    ("popcnt", 1, 0, 2, 23),
    ("avx", 1, 0, 2, 28),
    ("f16c", 1, 0, 2, 29),
    ("bmi1", 7, 0, 1, 3),
    ("avx2", 7, 0, 1, 5),
    ("bmi2", 7, 0, 1, 8),
    ("avx512f", 7, 0, 1, 16),
    ("avx512dq", 7, 0, 1, 17),
    ("avx512ifma", 7, 0, 1, 21),
    ("avx512cd", 7, 0, 1, 28),
    ("avx512bw", 7, 0, 1, 30),
    ("avx512vl", 7, 0, 1, 31),
    ("avx512vbmi", 7, 0, 2, 1),
    ("avx512vbmi2", 7, 0, 2, 6),
    ("gfni", 7, 0, 2, 8),
    ("vaes", 7, 0, 2, 9),
    ("vpclmulqdq", 7, 0, 2, 10),
    ("avx512vnni", 7, 0, 2, 11),
    ("avx512bitalg", 7, 0, 2, 12),
    ("avx512vpopcntdq", 7, 0, 2, 14),
    ("avx512bf16", 7, 1, 0, 5),
    ("lzcnt", 0x8000_0001, 0, 2, 5),
];

/// Bit `i` set when this binary was compiled to assume `FEATURES[i]`.
#[cfg(target_arch = "x86_64")]
const COMPILED: u64 = {
    macro_rules! mask {
        ($($index:expr => $feature:tt),* $(,)?) => {
            0 $(| if cfg!(target_feature = $feature) { 1 << $index } else { 0 })*
        };
    }
    mask!(0 => "sse3", 1 => "ssse3", 2 => "fma", 3 => "sse4.1", 4 => "sse4.2", 5 => "movbe",
        6 => "popcnt", 7 => "avx", 8 => "f16c", 9 => "bmi1", 10 => "avx2", 11 => "bmi2",
        12 => "avx512f", 13 => "avx512dq", 14 => "avx512ifma", 15 => "avx512cd",
        16 => "avx512bw", 17 => "avx512vl", 18 => "avx512vbmi", 19 => "avx512vbmi2",
        20 => "gfni", 21 => "vaes", 22 => "vpclmulqdq", 23 => "avx512vnni",
        24 => "avx512bitalg", 25 => "avx512vpopcntdq", 26 => "avx512bf16", 27 => "lzcnt")
};

/// One CPUID register, 0 where the leaf is beyond what the CPU reports.
#[cfg(target_arch = "x86_64")]
fn cpuid_register(leaf: u32, subleaf: u32, register: u8) -> u32 {
    use std::arch::x86_64::__cpuid_count;
    use std::hint::black_box;
    let highest = if leaf >= 0x8000_0000 {
        black_box(__cpuid_count(0x8000_0000, 0).eax)
    } else {
        black_box(__cpuid_count(0, 0).eax)
    };
    if leaf > highest {
        return 0;
    }
    if leaf == 7 && subleaf > black_box(__cpuid_count(7, 0).eax) {
        return 0;
    }
    let words = __cpuid_count(leaf, subleaf);
    black_box(match register {
        0 => words.eax,
        1 => words.ebx,
        2 => words.ecx,
        _ => words.edx,
    })
}

/// Bit `i` set when the CPU has `FEATURES[i]`.
#[cfg(target_arch = "x86_64")]
fn present() -> u64 {
    let mut mask = 0u64;
    let mut index = 0;
    while index < FEATURES.len() {
        let (_, leaf, subleaf, register, bit) = FEATURES[index];
        if std::hint::black_box(cpuid_register(leaf, subleaf, register)) & (1 << bit) != 0 {
            mask |= 1 << index;
        }
        index += 1;
    }
    mask
}

/// Checks that this CPU has every extension the binary was compiled for; where it lacks any,
/// writes the error (names and fixes) to stderr and returns false.
pub fn built_for_this_cpu() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        let missing = std::hint::black_box(COMPILED & !present());
        if missing != 0 {
            report(missing);
            return false;
        }
    }
    true
}

#[cfg(target_arch = "x86_64")]
fn report(missing: u64) {
    use std::io::Write;
    let mut stderr = std::io::stderr();
    let mut write = |text: &str| {
        let _ = stderr.write_all(text.as_bytes());
    };
    write("error: this dynagoal binary was built for a CPU with");
    let mut index = 0;
    while index < FEATURES.len() {
        if missing & (1 << index) != 0 {
            write(" ");
            write(FEATURES[index].0);
        }
        index += 1;
    }
    write(MISMATCH_ADVICE);
}

#[cfg(target_arch = "x86_64")]
const MISMATCH_ADVICE: &str = " (target-cpu=native in .cargo/config.toml builds for the \
    machine that compiles it), which this CPU lacks: rebuild on this machine (`cargo build \
    --release`), or build one binary for every x86-64 machine with AVX2 with `RUSTFLAGS=\"-C \
    target-cpu=x86-64-v3\" cargo build --release` (the AMX kernel is chosen at run time \
    either way)\n";

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn the_machine_that_built_the_tests_passes_its_own_check() {
        // The test binary is built with the same flags on the machine that runs it.
        assert!(built_for_this_cpu());
        assert_eq!(COMPILED & !present(), 0);
    }

    /// CPUID agrees with the standard library's detection wherever the latter really asks
    /// the CPU: `is_x86_feature_detected!` answers `true` unasked for any extension the binary
    /// was compiled for, which is why the check reads CPUID itself.
    #[test]
    fn cpuid_bits_agree_with_run_time_detection() {
        macro_rules! detected {
            ($($feature:tt),*) => {
                [$(($feature, std::arch::is_x86_feature_detected!($feature))),*]
            };
        }
        let detected = detected!(
            "sse3",
            "ssse3",
            "fma",
            "sse4.1",
            "sse4.2",
            "movbe",
            "popcnt",
            "avx",
            "f16c",
            "bmi1",
            "avx2",
            "bmi2",
            "avx512f",
            "avx512dq",
            "avx512ifma",
            "avx512cd",
            "avx512bw",
            "avx512vl",
            "avx512vbmi",
            "avx512vbmi2",
            "gfni",
            "vaes",
            "vpclmulqdq",
            "avx512vnni",
            "avx512bitalg",
            "avx512vpopcntdq",
            "avx512bf16",
            "lzcnt"
        );
        let present = present();
        for (index, ((name, ..), (detected_name, detected))) in
            FEATURES.iter().zip(detected).enumerate()
        {
            assert_eq!(*name, detected_name, "FEATURES and the test list differ");
            if COMPILED & (1 << index) == 0 {
                assert_eq!(present & (1 << index) != 0, detected, "{name}");
            }
        }
        assert!(present & 1 != 0, "every x86-64 CPU this runs on has SSE3");
    }
}
