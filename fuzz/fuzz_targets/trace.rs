//! The trace readers (as `collide check` runs them) on arbitrary bytes: the first byte picks
//! the format (text, `.npy`, `.xyz`), the rest is the file. A reader may refuse the file, at
//! its opening or at a step, but never panic, and never reads past the scene's steps.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, body)) = data.split_first() else {
        return;
    };
    let ext = ["trace", "npy", "xyz"][pick as usize % 3];
    let path = std::env::temp_dir().join(format!("collide-fuzz-{}.{ext}", std::process::id()));
    std::fs::write(&path, body).unwrap();
    let mut input = collide::physics::scene::Scene::new(10.0, 1.0, 3);
    input.push(2.0, 2.0, 0.0, 0.0);
    input.push(6.0, 6.0, 0.0, 0.0);
    let Ok(mut r) = collide::format::read_trace(&path, &input) else {
        return;
    };
    let mut steps = 0;
    while let Ok(Some(_)) = r.next_step() {
        steps += 1;
        assert!(steps <= 3);
    }
});
