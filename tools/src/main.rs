fn main() -> std::process::ExitCode {
    qpick_tools::cli::main()
}
