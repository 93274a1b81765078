//! The `master` binary (filled in by the foundation issue).

fn main() {
    eprintln!("master: not built yet");
    std::process::exit(1);
}
