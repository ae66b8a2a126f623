//! The running CPU against the instruction sets this binary was compiled
//! for (`.cargo/config.toml` builds for the building machine's CPU): a
//! binary copied to an older machine stops with a message naming what is
//! missing instead of dying on an illegal instruction mid-frame.

/// The x86-64 features the compiler may have used that the running CPU
/// lacks (empty elsewhere).
pub fn missing_features() -> Vec<&'static str> {
    let mut missing = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        macro_rules! check {
            ($($feature:tt),*) => {$(
                if cfg!(target_feature = $feature) && !std::arch::is_x86_feature_detected!($feature) {
                    missing.push($feature);
                }
            )*};
        }
        check!(
            "sse3", "ssse3", "sse4.1", "sse4.2", "popcnt", "avx", "avx2", "fma", "bmi1", "bmi2",
            "lzcnt", "f16c", "avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"
        );
    }
    missing
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_building_machine_has_what_it_compiled_for() {
        // the tests run where they were built
        assert_eq!(super::missing_features(), Vec::<&str>::new());
    }
}
