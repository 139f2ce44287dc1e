//! Checks the result of the real-kernel CAN test (tests/vm/run.sh sets ROADLOG_VM_RESULT).
//! Without it (a plain `cargo test`), says so and passes: the VM run is its own CI step.

#[test]
fn vcan_in_a_real_kernel_records_every_frame_and_survives_faults() {
    let Ok(path) = std::env::var("ROADLOG_VM_RESULT") else {
        eprintln!("SKIP: run tests/vm/run.sh for the real-kernel CAN test");
        return;
    };
    let text = std::fs::read_to_string(&path).expect("VM result file");
    let v: serde_json::Value = serde_json::from_str(text.trim()).expect("VM result JSON");
    assert!(v.get("error").is_none(), "{v}");
    assert!(v["kernel"].as_str().unwrap().starts_with("6."), "{v}");
    let sent = v["sent"].as_u64().unwrap();
    assert_eq!(v["recorded"].as_u64().unwrap(), sent, "none lost: {v}");
    assert_eq!(v["first"], 0);
    assert_eq!(v["last"].as_u64().unwrap(), sent - 1);
    assert_eq!(v["in_order"], true, "none reordered");
    assert_eq!(v["kernel_ts_present"], true);
    assert_eq!(v["kernel_ts_monotonic"], true);
    let ev = &v["events"];
    assert!(
        ev["gap"].as_u64().unwrap_or(0) >= 1,
        "interface down recorded: {v}"
    );
    assert!(
        ev["opened"].as_u64().unwrap_or(0) >= 2,
        "capture resumed: {v}"
    );
    if v["bus_off_injected"] == true {
        assert!(
            ev["bus_off"].as_u64().unwrap_or(0) >= 1,
            "bus-off recorded: {v}"
        );
    }
    assert_eq!(v["socket_status"]["kernel_drops"], 0.0, "{v}");
    assert_eq!(v["socket_status"]["queue_drops"], 0.0, "{v}");
    // The serial VBOX unplugged and plugged back meanwhile: a gap, a reopen, every frame
    // sent while plugged recorded; the CAN recording did not notice (no CAN event in that
    // time, and every CAN frame is in order above).
    let serial = &v["serial"];
    assert_eq!(serial["recorded"], serial["sent"], "{serial}");
    assert!(
        serial["events"]["gap"].as_u64().unwrap_or(0) >= 1,
        "{serial}"
    );
    assert!(
        serial["events"]["opened"].as_u64().unwrap_or(0) >= 2,
        "{serial}"
    );
    assert_eq!(serial["can_events_meanwhile"], 0, "{serial}");
    assert!(
        serial["can_frames_meanwhile"].as_u64().unwrap() >= 5000,
        "{serial}"
    );
    // Four interfaces at once (as `[can] interface = [four names]` runs them): every frame of
    // every bus recorded, in order, nothing dropped by the kernel or the queue.
    let four = &v["four_interfaces"];
    assert!(four.get("error").is_none(), "{four}");
    let buses = four["interfaces"].as_array().unwrap();
    assert_eq!(buses.len(), 4, "{four}");
    for b in buses {
        let sent = b["sent"].as_u64().unwrap();
        assert_eq!(sent, 10_000, "{b}");
        assert_eq!(b["recorded"].as_u64().unwrap(), sent, "none lost: {b}");
        assert_eq!(b["in_order"], true, "{b}");
        assert_eq!(b["socket_status"]["kernel_drops"], 0.0, "{b}");
        assert_eq!(b["socket_status"]["queue_drops"], 0.0, "{b}");
    }
    eprintln!(
        "four interfaces at {} frames/s each: CAN sources' CPU {:?} s",
        four["rate_fps_each"],
        buses
            .iter()
            .map(|b| b["socket_status"]["cpu_s"].as_f64())
            .collect::<Vec<_>>()
    );
    // Measured, not asserted (a figure, and TCG emulation inflates it):
    eprintln!(
        "CAN source CPU at {} frames/s: {:?} of one core (emulated)",
        v["load_rate_fps"], v["load_cpu_fraction_of_one_core"]
    );
}
