//! `controller --config F [--prefix P]`: the robot program (see the library docs).

fn main() -> std::process::ExitCode {
    ipc_types::process::main("controller", |config| controller::run(&config))
}
