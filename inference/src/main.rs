//! `inference --config F [--prefix P]`: the Q-network and the learner.

fn main() -> std::process::ExitCode {
    ipc_types::process::main("inference", inference::run)
}
