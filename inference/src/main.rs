use tracing_subscriber::EnvFilter;

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let result = inference::Args::parse(std::env::args().skip(1))
        .and_then(|args| args.load_config())
        .and_then(inference::run);
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("inference failed: {e:#}");
            eprintln!("inference: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
