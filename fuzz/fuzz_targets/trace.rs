//! The trace reader (as `collide check` runs it) on arbitrary bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("collide-fuzz-{}.trace", std::process::id()));
    std::fs::write(&path, data).unwrap();
    let mut input = collide::physics::scene::Scene::new(10.0, 1.0, 3);
    input.push(2.0, 2.0, 0.0, 0.0);
    input.push(6.0, 6.0, 0.0, 0.0);
    let mut r = collide::format::read_trace(&path, &input).unwrap();
    let mut steps = 0;
    while let Ok(Some(_)) = r.next_step() {
        steps += 1;
        assert!(steps <= 3);
    }
});
