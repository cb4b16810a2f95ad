//! The scene reader on arbitrary bytes: a scene or an error, never a panic or a hang.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(s) = collide::format::parse_scene(std::path::Path::new("fuzz.in"), &text) {
        assert!(s.x.iter().chain(&s.vx).all(|v| v.is_finite()));
    }
});
