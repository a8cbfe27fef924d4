//! `sim-server --config F [--prefix P]`: the simulated UR5 cell and camera.

fn main() -> std::process::ExitCode {
    ipc_types::process::main("sim-server", |config| sim_server::run(&config))
}
