//! `perception --config F [--prefix P]`: RGB-D frames in, heightmaps out.

fn main() -> std::process::ExitCode {
    ipc_types::process::main("perception", perception::run)
}
