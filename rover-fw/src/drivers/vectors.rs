//! Loads the test vectors (`spec/vectors/*.json`, the in-repo copy of data computed from the specs).

use std::path::PathBuf;

/// Reads and parses one vector file; a missing or broken file fails the test loudly.
pub fn load(name: &str) -> serde_json::Value {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../spec/vectors")).join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read test vectors {}: {e}", path.display()));
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("test vectors {} are not JSON: {e}", path.display()))
}

/// Decodes a hex string of a vector into bytes.
pub fn hex(text: &str) -> Vec<u8> {
    assert!(
        text.len().is_multiple_of(2),
        "odd-length hex in vectors: {text}"
    );
    (0..text.len())
        .step_by(2)
        .map(|i| {
            u8::from_str_radix(&text[i..i + 2], 16)
                .unwrap_or_else(|e| panic!("bad hex {text}: {e}"))
        })
        .collect()
}
