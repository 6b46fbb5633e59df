//! Prints the one-frame evaluation benchmark as JSON:
//! `cargo run -p vinecs-eval --release --example bench_one_frame`.

fn main() {
    let v = vinecs_eval::bench_one_frame();
    println!("{}", serde_json::to_string_pretty(&v).expect("json"));
}
