//! Rewrites the committed golden weight fixture from its generator:
//! `cargo run -p egodrive-runtime --example write_fixture`.
//! The golden test fails if the committed bytes and the generator ever disagree.

#[path = "../tests/support/mod.rs"]
mod support;

fn main() {
    let bytes = support::random_policy(&support::SMALL, 7);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/golden-small.policy");
    std::fs::write(path, &bytes[..]).expect("write fixture");
    println!("wrote {} bytes to {path}", bytes.len());
}
