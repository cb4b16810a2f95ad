//! The study-file parser on arbitrary bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("collide-fuzz-{}.toml", std::process::id()));
    std::fs::write(&path, data).unwrap();
    let _ = collide_lab::experiment::study::Study::load(&path);
});
