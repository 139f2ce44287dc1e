//! `roadlog bench gnss`, the u-blox part: the UBX framer and NAV-PVT decoding beside Python's
//! pyubx2 (`UBXReader`, checksums validated) on the same bytes in the same run.

use super::{best_of, report};
use crate::core::decode::ubx::UbxFramer;
use crate::core::decode::ubx_messages::{NavPvt, UbxMessage};
use crate::core::event::GnssFix;

/// The fixes as NAV-PVT frames, as a u-blox sends them.
pub fn ubx_of(fixes: &[GnssFix]) -> Vec<u8> {
    fixes
        .iter()
        .enumerate()
        .flat_map(|(i, f)| {
            let mut f = f.clone();
            f.utc_ns = Some(1_765_800_000_000_000_000 + i as u64 * 10_000_000);
            NavPvt::from_fix(&f, (i * 10) as u32).frame()
        })
        .collect()
}

/// Decode `bytes` with roadlog's framer, then with pyubx2; print both.
pub fn run(bytes: &[u8]) {
    let (n, secs) = best_of(5, || {
        let mut fr = UbxFramer::default();
        let mut n = 0;
        for c in bytes.chunks(4096) {
            fr.push(c);
            while let Some(m) = fr.next_message() {
                n += matches!(m, UbxMessage::Fix(_)) as u64;
            }
        }
        n
    });
    report("roadlog UBX NAV-PVT", bytes.len(), n, secs);
    pyubx2(bytes);
}

/// The peer: pyubx2 reading the same bytes, timed inside Python (best of 3: it is slow).
fn pyubx2(bytes: &[u8]) {
    let script = r#"
import io, sys, time
from pyubx2 import UBXReader, UBX_PROTOCOL
data = open(sys.argv[1], 'rb').read()
best = 1e9
for _ in range(3):
    t = time.perf_counter(); ok = 0
    for raw, msg in UBXReader(io.BytesIO(data), protfilter=UBX_PROTOCOL, validate=1, quitonerror=0):
        ok += msg is not None and msg.identity == 'NAV-PVT'
    best = min(best, time.perf_counter() - t)
print(ok, best)
"#;
    match super::python_peer(script, bytes, "ubx") {
        Ok((ok, secs)) => report("pyubx2 UBXReader", bytes.len(), ok, secs),
        Err(why) => {
            println!("pyubx2: not measured ({why}); install it with `pip install pyubx2==1.4.0`")
        }
    }
}
