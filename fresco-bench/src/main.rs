fn main() -> std::process::ExitCode {
    fresco_bench::cli::main()
}
