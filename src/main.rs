fn main() -> std::process::ExitCode {
    fresco::cli::main()
}
