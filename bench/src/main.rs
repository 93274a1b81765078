//! The `bench` command: latency and throughput benches (filled in by the bench issue).

fn main() {
    println!("bench: no benches yet");
}
