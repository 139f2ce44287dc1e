//! Golden `$VBOX3i` / `$NEWCAN` frames built by an encoder written here from the protocol
//! reference alone (byte layout, scales, Racelogic's CRC pseudo-code) — independent of
//! roadlog's own encoder — and decoded by roadlog's framer. The CRC makes them self-checking.

use roadlog::core::decode::frame::GnssFrame;
use roadlog::core::decode::vbox3i::{VboxFramer, VboxOptions};

/// Racelogic's published loop: CRC ^= byte·256; 8× { CRC·2, XOR 4129 if bit 15 was set }.
fn racelogic_crc(data: &[u8]) -> u16 {
    let mut crc: u32 = 0;
    for &b in data {
        crc ^= (b as u32) * 256;
        crc %= 65536;
        for _ in 0..8 {
            if crc & 0x8000 != 0 {
                crc = ((crc * 2) ^ 4129) % 65536;
            } else {
                crc = (crc * 2) % 65536;
            }
        }
    }
    crc as u16
}

fn be(v: i64, n: usize) -> Vec<u8> {
    (0..n)
        .rev()
        .map(|i| ((v >> (8 * i)) & 0xff) as u8)
        .collect()
}

/// Every one of the 32 mask bits, in bit order, with the reference's sizes.
fn all_fields() -> Vec<u8> {
    let mut p = vec![];
    p.push(0x80 | 0x40 | 13); // DGPS + brake trigger + 13 satellites
    p.extend(be(4_523_456, 3)); // 12:33:54.56 in 10 ms ticks
    p.extend(be((12.9716 * 60.0 * 100_000.0_f64).round() as i64, 4)); // N positive
    p.extend(be((-77.5946 * 60.0 * 100_000.0_f64).round() as i64, 4)); // East is negative
    p.extend(be(2700, 2)); // 27.00 knots
    p.extend(be(9_000, 2)); // 90.00 deg
    p.extend(be(-1234, 3)); // -12.34 m, signed 24-bit
    p.extend(be(-56, 2)); // -0.56 m/s
    p.extend(be(-12, 2)); // 0x100: -0.12 g (longitudinal)
    p.extend(be(34, 2)); // 0x200: 0.34 g (lateral)
    p.extend(be(12_800 * 25, 4)); // brake distance 25 m
    p.extend(be(12_800 * 1000 + 6400, 4)); // distance 1000.5 m
    for x in [1.5f32, -2.25, 100.0, 0.125] {
        p.extend(x.to_be_bytes()); // analogue 1-4
    }
    p.push(7); // GLONASS sats
    p.push(6); // GPS sats
    p.extend([0; 6]); // three reserved words
    p.extend(be(31_337, 2)); // serial number
    p.extend(be(0x113D, 2)); // Kalman status, masked to 12 bits
    p.extend(be(4, 2)); // solution type: RTK fixed
    p.extend(be(55, 4)); // velocity quality (raw)
    p.extend(be(99, 4)); // temperature (raw)
    p.extend(be(3, 2)); // CF buffer
    p.extend(be(490_000, 3)); // RAM address
    p.extend(12.75f32.to_be_bytes()); // event time 1, s
    p.extend(be(8, 2)); // event time 2 (raw)
    p.extend(be(1200, 2)); // battery 1 (raw)
    p.extend(be(1300, 2)); // battery 2 (raw)
    p
}

fn frame(header: &[u8], mask: u32, second_word: Option<u32>, payload: &[u8]) -> Vec<u8> {
    let mut f = header.to_vec();
    f.extend(mask.to_be_bytes());
    if let Some(w) = second_word {
        f.extend(w.to_be_bytes());
    }
    f.push(b',');
    f.extend_from_slice(payload);
    let crc = racelogic_crc(&f);
    f.extend(crc.to_be_bytes());
    f
}

#[test]
fn crc_matches_the_published_check_value() {
    assert_eq!(racelogic_crc(b"123456789"), 0x31C3);
}

#[test]
fn all_32_mask_bits_decode_to_the_reference_values() {
    let f = frame(b"$VBOX3i,", 0xffff_ffff, Some(0), &all_fields());
    let mut fr = VboxFramer::new(VboxOptions::default());
    fr.push(&f);
    let Some(GnssFrame::Fix(x)) = fr.next_frame() else {
        panic!("not decoded: {:?}", fr.counters)
    };
    assert_eq!(x.satellites, Some(13));
    assert_eq!(
        (x.dgps, x.brake_trigger, x.dual_antenna),
        (Some(true), Some(true), Some(false))
    );
    assert!((x.time_of_day_s.unwrap() - 45_234.56).abs() < 1e-9);
    assert!((x.latitude_deg.unwrap() - 12.9716).abs() < 1e-7);
    assert!(
        (x.longitude_deg.unwrap() - 77.5946).abs() < 1e-7,
        "Bengaluru is East positive"
    );
    assert!((x.speed_mps.unwrap() - 27.0 * 1852.0 / 3600.0).abs() < 1e-9);
    assert_eq!(x.heading_deg, Some(90.0));
    assert!((x.height_m.unwrap() + 12.34).abs() < 1e-9);
    assert!((x.vertical_velocity_mps.unwrap() + 0.56).abs() < 1e-9);
    assert!((x.longitudinal_accel_g.unwrap() + 0.12).abs() < 1e-9);
    assert!((x.lateral_accel_g.unwrap() - 0.34).abs() < 1e-9);
    assert_eq!(x.distance_m, Some(1000.5));
    let e = &x.extra;
    assert_eq!(e["brake_distance_m"], 25.0);
    assert_eq!(
        [
            e["analogue1"],
            e["analogue2"],
            e["analogue3"],
            e["analogue4"]
        ],
        [1.5, -2.25, 100.0, 0.125]
    );
    assert_eq!((e["glonass_satellites"], e["gps_satellites"]), (7.0, 6.0));
    assert_eq!(e["serial_number"], 31_337.0);
    assert_eq!(e["kalman_status"], 0x13D as f64);
    assert_eq!(e["solution_type"], 4.0);
    assert_eq!(e["ram_address"], 490_000.0);
    assert_eq!(e["event_time_1_s"], 12.75);
    assert_eq!((e["battery_1_raw"], e["battery_2_raw"]), (1200.0, 1300.0));
    assert_eq!(fr.counters.frames, 1);
    assert_eq!(fr.pending(), 0, "the length came out of the mask exactly");
}

#[test]
fn accel_order_is_configurable() {
    let mut p = vec![];
    p.extend(be(-12, 2));
    p.extend(be(34, 2));
    let f = frame(b"$VBOX3i,", 0x300, Some(0), &p);
    let mut fr = VboxFramer::new(VboxOptions {
        accel_0x100_longitudinal: false,
    });
    fr.push(&f);
    let Some(GnssFrame::Fix(x)) = fr.next_frame() else {
        panic!()
    };
    assert_eq!(x.lateral_accel_g, Some(-0.12));
    assert_eq!(x.longitudinal_accel_g, Some(0.34));
}

#[test]
fn newcan_frame_and_labelled_resync_cases() {
    let nc = frame(
        b"$NEWCAN,",
        0b1011,
        None,
        &[1.0f32, 2.5, -3.0]
            .iter()
            .flat_map(|x| x.to_be_bytes())
            .collect::<Vec<_>>(),
    );
    let sats_only = frame(b"$VBOX3i,", 0x1, Some(0), &[9]);
    let mut bad_crc = sats_only.clone();
    *bad_crc.last_mut().unwrap() ^= 1;
    let reserved = frame(b"$VBOX3i,", 0x1, Some(5), &[9]);
    // (label, bytes, good frames expected)
    let cases: Vec<(&str, Vec<u8>, usize)> = vec![
        ("newcan", nc.clone(), 1),
        (
            "garbage before",
            [b"\xff\xfe$$V".to_vec(), sats_only.clone()].concat(),
            1,
        ),
        (
            "bad crc then good",
            [bad_crc.clone(), sats_only.clone()].concat(),
            1,
        ),
        (
            "reserved word set",
            [reserved.clone(), sats_only.clone()].concat(),
            1,
        ),
        (
            "fake header in payload",
            {
                // a payload byte run that spells a header: the CRC rejects the fake
                let mut p = b"$VBOX3i,".to_vec();
                p.extend([0, 0, 0, 1, 0, 0, 0, 0, b',', 3]);
                [
                    frame(b"$VBOX3i,", 0x8000_0000, Some(0), &p[..2]),
                    sats_only.clone(),
                    p,
                    sats_only.clone(),
                ]
                .concat()
            },
            3,
        ),
        ("split header", sats_only.clone(), 1),
    ];
    for (label, bytes, want) in cases {
        for split in [1, 3, bytes.len()] {
            let mut fr = VboxFramer::new(VboxOptions::default());
            let mut got = 0;
            for c in bytes.chunks(split) {
                fr.push(c);
                while fr.next_frame().is_some() {
                    got += 1;
                }
            }
            assert_eq!(got, want, "{label}, split {split}");
        }
    }
    let mut fr = VboxFramer::new(VboxOptions::default());
    fr.push(&nc);
    match fr.next_frame() {
        Some(GnssFrame::NewCan { mask, values }) => {
            assert_eq!(mask, 0b1011);
            assert_eq!(values, vec![(0, 1.0), (1, 2.5), (3, -3.0)]);
        }
        other => panic!("{other:?}"),
    }
}
