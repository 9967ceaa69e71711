use clap::Parser;

fn main() {
    if let Some(message) = cpu_mismatch() {
        eprintln!("marine-sitl: {message}");
        std::process::exit(1);
    }
    let cli = marine_sitl::cli::Cli::parse();
    if let Err(e) = marine_sitl::cli::run(cli) {
        eprintln!("marine-sitl: {e}");
        std::process::exit(1);
    }
}

/// Built for x86-64-v3 (`.cargo/config.toml`) on a CPU without it: said here, first, rather
/// than left to the first vector instruction's "Illegal instruction". Nothing when the build
/// is for another level (RUSTFLAGS) or another architecture. Read from CPUID itself:
/// `is_x86_feature_detected!` answers "yes" at compile time for a feature the build enables.
fn cpu_mismatch() -> Option<String> {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::__cpuid;
        // Each x86-64-v3 feature and its CPUID register shifted to put its bit at bit 0
        // (Intel SDM vol. 2A, CPUID: leaf 1 ECX, leaf 7 EBX, leaf 0x8000_0001 ECX).
        let (leaf1, leaf7, ext1) = (__cpuid(1), __cpuid(7), __cpuid(0x8000_0001));
        let features = [
            ("avx", leaf1.ecx >> 28),
            ("avx2", leaf7.ebx >> 5),
            ("bmi1", leaf7.ebx >> 3),
            ("bmi2", leaf7.ebx >> 8),
            ("f16c", leaf1.ecx >> 29),
            ("fma", leaf1.ecx >> 12),
            ("lzcnt", ext1.ecx >> 5),
            ("movbe", leaf1.ecx >> 22),
        ];
        let missing: Vec<&str> = features
            .iter()
            .filter(|(_, bits)| bits & 1 == 0)
            .map(|(name, _)| *name)
            .collect();
        if !missing.is_empty() {
            return Some(format!(
                "this build is for x86-64-v3 CPUs (.cargo/config.toml) and this CPU lacks {}; \
                 build for it with RUSTFLAGS=\"-C target-cpu=native\" cargo build --release",
                missing.join(", ")
            ));
        }
    }
    None
}
