//! Unit tests of the UBX framer and NAV-PVT mapping (the real captures and pyubx2 are checked
//! in the root package's tests/it/ubx.rs).

use super::*;
use crate::decode::ubx_messages::{NavPvt, UbxMessage};

fn pvt(itow_ms: u32) -> NavPvt {
    NavPvt {
        itow_ms,
        year: 2026,
        month: 12,
        day: 21,
        hour: 10,
        min: 20,
        sec: 30,
        valid: 0x37,
        t_acc_ns: 25,
        nano_ns: -12_345,
        fix_type: 3,
        flags: 0x03,
        flags2: 0xE0,
        num_sv: 17,
        lon_e7: -22_428_333,
        lat_e7: 534_508_454,
        height_mm: 86_000,
        h_msl_mm: 37_100,
        h_acc_mm: 2_140,
        v_acc_mm: 3_300,
        vel_n_mmps: 8_100,
        vel_e_mmps: -5_900,
        vel_d_mmps: 120,
        g_speed_mmps: 10_021,
        head_mot_e5: 32_393_000,
        s_acc_mmps: 180,
        head_acc_e5: 912_000,
        p_dop_e2: 131,
        flags3: 0,
        head_veh_e5: 0,
    }
}

fn fixes(framer: &mut UbxFramer) -> Vec<GnssFix> {
    let mut out = vec![];
    while let Some(m) = framer.next_message() {
        if let UbxMessage::Fix(f) = m {
            out.push(*f);
        }
    }
    out
}

use crate::event::GnssFix;

#[test]
fn nav_pvt_maps_to_a_fix_with_every_field() {
    let p = pvt(1000);
    assert_eq!(NavPvt::parse(&p.payload()), Some(p));
    let mut f = UbxFramer::default();
    f.push(&p.frame());
    let got = fixes(&mut f);
    assert_eq!(got.len(), 1);
    let x = &got[0];
    assert_eq!(x.protocol, "ubx");
    // 2026-12-21 10:20:30 UTC minus 12 345 ns.
    assert_eq!(x.utc_ns, Some(1_797_848_430_000_000_000 - 12_345));
    assert!((x.time_of_day_s.unwrap() - (37_230.0 - 12_345e-9)).abs() < 1e-9);
    assert_eq!(x.latitude_deg, Some(53.450_845_4));
    assert_eq!(x.longitude_deg, Some(-2.242_833_3));
    assert_eq!(x.height_m, Some(37.1));
    assert_eq!(x.speed_mps, Some(10.021));
    assert_eq!(x.heading_deg, Some(323.93));
    assert_eq!(x.vertical_velocity_mps, Some(-0.12));
    assert_eq!(x.speed_accuracy_mps, Some(0.18));
    assert_eq!(x.horizontal_accuracy_m, Some(2.14));
    assert_eq!(x.heading_accuracy_deg, Some(9.12));
    assert_eq!(x.pdop, Some(1.31));
    assert_eq!((x.fix_type, x.satellites), (Some(3), Some(17)));
    assert_eq!((x.fix_valid, x.dgps), (Some(true), Some(true)));
    assert_eq!(x.extra["itow_ms"], 1000.0);
    assert_eq!(x.extra["height_ellipsoid_m"], 86.0);
    assert!(x.implausible().is_none());
    assert_eq!((f.counters.nav_pvt, f.counters.bytes_skipped), (1, 0));
}

#[test]
fn a_fix_without_valid_time_or_date_carries_no_time_and_invalid_llh_no_position() {
    for valid in [0x00, 0x01, 0x02] {
        let mut p = pvt(0);
        p.valid = valid;
        let x = p.to_fix();
        assert_eq!(
            (x.utc_ns, x.time_of_day_s),
            (None, None),
            "valid {valid:#x}"
        );
        assert!(x.latitude_deg.is_some());
    }
    let mut p = pvt(0);
    p.month = 13;
    let mut c = UbxCounters::default();
    let m = ubx_messages::decode(0x01, 0x07, &p.payload(), &mut c);
    assert!(matches!(m, Some(UbxMessage::Fix(f)) if f.utc_ns.is_none()));
    assert_eq!(c.bad_time, 1);
    // A year no receiver sends, with the valid flags set: no time, and no overflow.
    for year in [1970, 2201, u16::MAX] {
        let mut p = pvt(0);
        p.year = year;
        assert_eq!(p.to_fix().utc_ns, None, "{year}");
    }
    let mut p = pvt(0);
    p.flags3 = 1;
    let x = p.to_fix();
    assert_eq!((x.latitude_deg, x.height_m), (None, None));
    // No fix: recorded, flagged.
    let mut p = pvt(0);
    p.fix_type = 0;
    p.flags = 0;
    assert_eq!(p.to_fix().fix_valid, Some(false));
    // A large hAcc is a valid fix all the same.
    let mut p = pvt(0);
    p.h_acc_mm = 25_000;
    assert_eq!(p.to_fix().fix_valid, Some(true));
}

#[test]
fn interleaved_nmea_rtcm_and_other_ubx_are_counted_and_garbage_is_skipped() {
    let mut s = b"\x00\xffjunk".to_vec();
    s.extend(b"$GNGLL,5327.04319,S,00214.41396,E,223232.00,A,A*68\r\n");
    s.extend(pvt(1).frame());
    s.extend(rtcm3_frame(&[0x3e, 0xd0, 0x00, 0x03, 0x8a]));
    s.extend(frame(0x01, 0x03, &[0; 16])); // NAV-STATUS
    s.extend(b"$GNRMC,bad*00\r\n");
    s.extend([0xB5, 0x62, 0x77, 0x01]); // unknown class
    s.extend(pvt(2).frame());
    for chunk in [1usize, 7, 4096] {
        let mut f = UbxFramer::default();
        let mut got = vec![];
        for c in s.chunks(chunk) {
            f.push(c);
            got.extend(fixes(&mut f));
        }
        let c = &f.counters;
        assert_eq!(got.len(), 2, "chunk {chunk}");
        assert_eq!((c.ubx_frames, c.ubx_other, c.nav_pvt), (3, 1, 2));
        assert_eq!((c.nmea_sentences, c.nmea_checksum_errors), (1, 1));
        assert_eq!((c.rtcm3_frames, c.crc_failures), (1, 0));
        let junk = 6 + b"$GNRMC,bad*00\r\n".len() as u64 + 4;
        assert_eq!(c.bytes_skipped, junk, "chunk {chunk}");
    }
}

#[test]
fn a_bad_checksum_is_counted_once_and_never_costs_the_next_frame() {
    let mut bad = pvt(1).frame();
    // A false start inside the damaged frame.
    bad[30] = 0xB5;
    bad[31] = 0x62;
    bad[32] = 0x01;
    let n = bad.len();
    bad[n - 1] ^= 0x55;
    let mut truncated = pvt(2).frame();
    truncated.truncate(40);
    let mut s = bad;
    s.extend(pvt(3).frame());
    s.extend(truncated);
    s.extend(pvt(4).frame());
    let mut f = UbxFramer::default();
    f.push(&s);
    f.flush();
    let got: Vec<_> = fixes(&mut f).iter().map(|x| x.extra["itow_ms"]).collect();
    assert_eq!(got, [3.0, 4.0]);
    assert_eq!(
        f.counters.crc_failures, 2,
        "the bad one and the truncated one"
    );
    assert_eq!(f.pending(), 0);
}

#[test]
fn acks_naks_and_the_protocol_version_are_read() {
    let mut s = frame(0x05, 0x01, &[0x06, 0x8A]);
    s.extend(frame(0x05, 0x00, &[0x06, 0x01]));
    let mut ver = vec![0u8; 40 + 60];
    ver[..7].copy_from_slice(b"ROM SPG");
    ver[40..54].copy_from_slice(b"FWVER=SPG 4.04");
    ver[70..83].copy_from_slice(b"PROTVER=32.01");
    s.extend(frame(0x0A, 0x04, &ver));
    let mut f = UbxFramer::default();
    f.push(&s);
    let all: Vec<_> = std::iter::from_fn(|| f.next_message()).collect();
    assert_eq!(
        all,
        [
            UbxMessage::Ack {
                class: 0x06,
                id: 0x8A
            },
            UbxMessage::Nak {
                class: 0x06,
                id: 0x01
            },
            UbxMessage::Version {
                protocol_x100: Some(3201)
            },
        ]
    );
}

#[test]
fn from_fix_gives_back_the_fix_at_the_wire_resolution() {
    let f = pvt(5).to_fix();
    let back = NavPvt::from_fix(&f, 5).to_fix();
    for (a, b) in [
        (f.latitude_deg, back.latitude_deg),
        (f.speed_mps, back.speed_mps),
        (f.heading_deg, back.heading_deg),
        (f.speed_accuracy_mps, back.speed_accuracy_mps),
    ] {
        assert!((a.unwrap() - b.unwrap()).abs() < 1e-6, "{a:?} {b:?}");
    }
    assert!(back.utc_ns.unwrap().abs_diff(f.utc_ns.unwrap()) < 2);
}
