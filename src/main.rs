//! The `servo` binary: a thin shell over `servo-cli`.
fn main() -> std::process::ExitCode {
    servo_cli::main()
}
