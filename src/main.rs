use clap::Parser;

fn main() {
    let cli = marine_sitl::cli::Cli::parse();
    if let Err(e) = marine_sitl::cli::run(cli) {
        eprintln!("marine-sitl: {e}");
        std::process::exit(1);
    }
}
