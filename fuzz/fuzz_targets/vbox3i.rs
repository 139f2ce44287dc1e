//! The `$VBOX3i`/`$NEWCAN` framer on arbitrary bytes, fed whole and in pieces: no panic, and
//! chunking never changes what comes out.
#![no_main]
use libfuzzer_sys::fuzz_target;
use roadlog_core::decode::vbox3i::{VboxFramer, VboxOptions};

fuzz_target!(|data: &[u8]| {
    let run = |split: usize| {
        let mut f = VboxFramer::new(VboxOptions::default());
        let mut out = vec![];
        for c in data.chunks(split.max(1)) {
            f.push(c);
            while let Some(x) = f.next_frame() {
                out.push(format!("{x:?}"));
            }
        }
        out
    };
    let whole = run(data.len());
    let split = data.first().map_or(1, |&b| b as usize % 17 + 1);
    assert_eq!(whole, run(split));
});
