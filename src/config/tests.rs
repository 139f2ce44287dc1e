//! Config parsing and validation: every problem at its key, defaults from the shipped files.

use super::*;

#[test]
fn builtin_vehicle_is_table_2() {
    let v = Vehicle::default();
    assert_eq!(v.mass_vehicle_kg, 350.0);
    assert_eq!(v.crr, 0.0109);
    assert_eq!(v.cd, 0.4792);
    assert!((v.effective_mass_kg() - 714.0).abs() < 1e-9);
}

#[test]
fn shipped_vehicle_config_parses() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/roadlog.toml");
    let c = Config::load(&p).unwrap();
    assert_eq!(c.vehicle, Vehicle::default());
    // The documented [cycle] section is the built-in default.
    assert_eq!(
        c.cycle,
        crate::core::analysis::cycle_build::CycleConfig::default()
    );
    assert!(c.can.unwrap().dbc.unwrap().ends_with("config/dyno.dbc"));
}

#[test]
fn unknown_key_reported_with_line_and_column() {
    let text = "[recorder]\ndir = \"x\"\nflush_intervall_s = 1\n";
    let e = Config::from_str_at(text, Path::new("a.toml")).unwrap_err();
    let s = e.to_string();
    assert!(
        s.starts_with("a.toml:3:1: unknown field `flush_intervall_s`"),
        "{s}"
    );
}

#[test]
fn bad_values_all_reported_at_their_lines() {
    let text = "[recorder]\ndir = \"x\"\nflush_interval_s = 0\n[live]\nbind = \"nope\"\n";
    let e = Config::from_str_at(text, Path::new("b.toml")).unwrap_err();
    assert_eq!(e.problems.len(), 2, "{e}");
    assert_eq!((e.problems[0].line, e.problems[0].column), (3, 20));
    assert_eq!(e.problems[1].line, 5);
}

#[test]
fn missing_sections_are_off() {
    let c = Config::from_str_at("", Path::new("c.toml")).unwrap();
    assert!(c.gnss.is_none() && c.can.is_none() && c.recorder.is_none());
    assert_eq!(c.vehicle, Vehicle::default());
}

#[test]
fn the_default_vehicle_is_the_shipped_table_2_file() {
    assert_eq!(
        load_vehicle(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/vehicle-bajaj-re.toml"))
            .unwrap(),
        Vehicle::default()
    );
}

#[test]
fn partial_vehicle_and_motor_tables_take_the_rest_from_the_defaults() {
    let c = Config::from_str_at(
        "[vehicle]\nmass_vehicle_kg = 400.0\n[motor]\nrated_power_kw = 5.0\n",
        Path::new("p.toml"),
    )
    .unwrap();
    assert_eq!(c.vehicle.mass_vehicle_kg, 400.0);
    assert_eq!(c.vehicle.cd, Vehicle::default().cd);
    assert_eq!(c.motor.rated_power_kw, 5.0);
    assert_eq!(c.motor.max_torque_nm, 14.8);
}

#[test]
fn values_that_break_a_run_are_rejected_at_their_keys() {
    let text = "[vehicle]\ndriveline_efficiency = 7.0\n[coastdown]\nheading_tol_deg = -10\ntorque_max_nm = nan\nmin_pairs = 0\nmax_precision_pct = -1\n[recorder]\ndir = \"x\"\nprefix = \"../../escape\"\n";
    let e = Config::from_str_at(text, Path::new("v.toml")).unwrap_err();
    let s = e.to_string();
    for (pos, key) in [
        ("v.toml:2:", "vehicle.driveline_efficiency"),
        ("v.toml:4:", "coastdown.heading_tol_deg"),
        ("v.toml:5:", "coastdown.torque_max_nm"),
        ("v.toml:6:", "coastdown.min_pairs"),
        ("v.toml:7:", "coastdown.max_precision_pct"),
        ("v.toml:10:", "recorder.prefix"),
    ] {
        assert!(
            s.lines().any(|l| l.starts_with(pos) && l.contains(key)),
            "{key} at {pos}: {s}"
        );
    }
    assert!(!valid_prefix("a/b"));
    let e = Config::from_str_at(
        "[recorder]\ndir = \"x\"\nmax_file_mb = 500\nmax_total_gb = 0.2\n",
        Path::new("q.toml"),
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("q.toml:4:16: recorder.max_total_gb: 0.2 GB is smaller than one file"),
        "{e}"
    );
    assert!(valid_prefix("demo-1.x"));
}

#[test]
fn every_type_and_unknown_key_error_is_reported_in_one_run() {
    let text = "[gnss]\ndevice = 3\nbaudd = 9600\n[recorder]\ndir = \"x\"\nflush_interval_s = \"soon\"\nmax_file_mb = 5\n[live]\nbind = 7\n[nope]\na = 1\n";
    let e = Config::from_str_at(text, Path::new("t.toml")).unwrap_err();
    let at: Vec<usize> = e.problems.iter().map(|p| p.line).collect();
    assert_eq!(at, [2, 3, 6, 9, 10], "{e}");
    assert!(
        e.problems[1].message.contains("unknown field `baudd`"),
        "{e}"
    );
    assert!(
        !e.to_string().contains("missing field"),
        "no echo of a blanked key: {e}"
    );
}

#[test]
fn wrong_type_reported() {
    let e = Config::from_str_at("[gnss]\ndevice = 3\n", Path::new("d.toml")).unwrap_err();
    assert_eq!(e.problems[0].line, 2, "{e}");
}

#[test]
fn the_shipped_config_lists_the_code_defaults_of_the_analyses() {
    // config/roadlog.toml says "these are the defaults" of [coastdown], [motor], [battery]
    // and [cycle],
    // and its [vehicle] is Table 2: the Rust defaults must agree with the file.
    let c =
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/roadlog.toml")).unwrap();
    assert_eq!(c.vehicle, Vehicle::default());
    assert_eq!(c.coastdown, CoastdownConfig::default());
    assert_eq!(c.motor, crate::core::analysis::motor::Motor::default());
    assert_eq!(
        c.battery,
        crate::core::analysis::battery::Battery::default()
    );
    assert_eq!(
        c.cycle,
        crate::core::analysis::cycle_build::CycleConfig::default()
    );
}

#[test]
fn the_battery_table_takes_a_constant_or_a_table_and_rejects_bad_values() {
    use crate::core::analysis::battery::Efficiency;
    let c = Config::from_str_at(
        "[battery]\ndaily_km = 120\nmotor_efficiency = { speed_rpm = [0, 4000], torque_nm = [0, 20], efficiency = [[0.6, 0.8], [0.7, 0.9]] }\n",
        Path::new("b.toml"),
    )
    .unwrap();
    assert_eq!(c.battery.daily_km, 120.0);
    assert!(matches!(c.battery.motor_efficiency, Efficiency::Table(_)));
    assert_eq!(c.battery.usable_dod, 0.8, "the rest from the defaults");
    let e = Config::from_str_at(
        "[battery]\nmotor_efficiency = \"high\"\n",
        Path::new("b.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("b.toml:2:") && e.contains("a fraction (e.g. 0.85) or a table"),
        "{e}"
    );
    let text = "[battery]\nusable_dod = 1.5\nregen_share = -0.1\nmotor_efficiency = { speed_rpm = [0, 4000], torque_nm = [0], efficiency = [[0.6]] }\npack_kwh = 0\n";
    let e = Config::from_str_at(text, Path::new("b.toml")).unwrap_err();
    let s = e.to_string();
    for (pos, key) in [
        ("b.toml:2:", "battery.usable_dod"),
        ("b.toml:3:", "battery.regen_share"),
        (
            "b.toml:4:",
            "battery.motor_efficiency: efficiency needs 1 rows",
        ),
        ("b.toml:5:", "battery.pack_kwh"),
    ] {
        assert!(
            s.lines().any(|l| l.starts_with(pos) && l.contains(key)),
            "{key} at {pos}: {s}"
        );
    }
}

#[test]
fn can_reads_one_interface_or_up_to_four() {
    let one = Config::from_str_at("[can]\ninterface = \"can0\"\n", Path::new("a.toml")).unwrap();
    assert_eq!(one.can.unwrap().interface.names(), ["can0"]);
    let four = "[can]\ninterface = [\"can0\", \"can1\", \"vcan2\", \"vcan3\"]\n";
    let four = Config::from_str_at(four, Path::new("a.toml")).unwrap();
    assert_eq!(four.can.unwrap().interface.names().len(), 4);
    for (text, says) in [
        ("[can]\ninterface = []\n", "0 interfaces"),
        (
            "[can]\ninterface = [\"a\", \"b\", \"c\", \"d\", \"e\"]\n",
            "5 interfaces",
        ),
        ("[can]\ninterface = [\"can0\", \"can0\"]\n", "named twice"),
        ("[can]\ninterface = [\"\"]\n", "not an interface name"),
        (
            "[can]\ninterface = 5\n",
            "an interface name (\"can0\") or a list",
        ),
    ] {
        let e = Config::from_str_at(text, Path::new("a.toml")).unwrap_err();
        let s = e.to_string();
        assert!(
            s.starts_with("a.toml:2:") && s.contains(says),
            "{text}: {s}"
        );
    }
}

#[test]
fn upload_section_problems_are_each_reported_at_their_key() {
    let text = "[upload]\nendpoint = \"s3.example.com\"\nbucket = \"Fleet_Data\"\nvehicle_id = \"../x\"\n\
                credentials_file = \"k\"\nparallel = 0\npart_mb = 4\nrequest_timeout_s = 0\n";
    let e = Config::from_str_at(text, Path::new("u.toml")).unwrap_err();
    let s = e.to_string();
    for (pos, key) in [
        ("u.toml:2:", "upload.endpoint"),
        ("u.toml:3:", "upload.bucket"),
        ("u.toml:4:", "upload.vehicle_id"),
        ("u.toml:6:", "upload.parallel"),
        ("u.toml:7:", "upload.part_mb"),
        ("u.toml:8:", "upload.request_timeout_s"),
    ] {
        assert!(
            s.lines().any(|l| l.starts_with(pos) && l.contains(key)),
            "{key} at {pos}: {s}"
        );
    }
    let ok = "[upload]\nendpoint = \"http://127.0.0.1:8333\"\nbucket = \"fleet\"\nvehicle_id = \"rick-07\"\ncredentials_file = \"s3.key\"\n";
    let c = Config::from_str_at(ok, Path::new("/etc/roadlog/r.toml")).unwrap();
    let u = c.upload.unwrap();
    // A relative credentials file is beside the config (no $CREDENTIALS_DIRECTORY here).
    assert_eq!(u.credentials_file, Path::new("/etc/roadlog/s3.key"));
    assert_eq!(
        (u.parallel, u.part_mb, u.delete_after_upload),
        (2, 8.0, false)
    );
}

#[test]
fn mqtt_section_problems_are_each_reported_at_their_key() {
    let text = "[mqtt]\nurl = \"mqtt://broker.example\"\nvehicle_id = \"a/b\"\npassword_file = \"pw\"\n\
                client_cert = \"c.pem\"\nkeepalive_s = 1\nqueue = 2\n";
    let e = Config::from_str_at(text, Path::new("m.toml")).unwrap_err();
    let s = e.to_string();
    for (pos, key) in [
        ("m.toml:2:", "mqtt.url"),
        ("m.toml:3:", "mqtt.vehicle_id"),
        ("m.toml:5:", "mqtt.client_cert"),
        ("m.toml:6:", "mqtt.keepalive_s"),
        ("m.toml:7:", "mqtt.queue"),
    ] {
        assert!(
            s.lines().any(|l| l.starts_with(pos) && l.contains(key)),
            "{key} at {pos}: {s}"
        );
    }
    assert!(s.contains("clear text"), "{s}");
    // No vehicle id anywhere.
    let e = Config::from_str_at("[mqtt]\nurl = \"mqtts://b\"\n", Path::new("m.toml")).unwrap_err();
    assert!(e.to_string().contains("no vehicle id"), "{e}");
    // The uploader's id serves; a password to a broker on this machine may go in clear.
    let ok = "[upload]\nendpoint = \"http://127.0.0.1:8333\"\nbucket = \"fleet\"\nvehicle_id = \"rick-07\"\ncredentials_file = \"s3.key\"\n\
              [mqtt]\nurl = \"mqtt://127.0.0.1:1883\"\npassword_file = \"pw\"\n";
    let c = Config::from_str_at(ok, Path::new("/etc/roadlog/r.toml")).unwrap();
    let m = c.mqtt.as_ref().unwrap();
    assert_eq!(m.vehicle(c.upload.as_ref()), Some("rick-07"));
    assert_eq!(
        m.password_file.as_deref(),
        Some(Path::new("/etc/roadlog/pw"))
    );
    assert_eq!((m.keepalive_s, m.queue), (10, 256));
}

#[test]
fn a_ublox_set_up_is_read_and_its_bad_values_are_reported_at_their_keys() {
    let good = "[gnss]\ndevice = \"/dev/ttyACM0\"\n[gnss.ublox]\nrate_hz = 25\ndynamic_model = \"automotive\"\nnav_pvt = true\nnmea = false\nbaud = 460800\nport = \"usb\"\n";
    let c = Config::from_str_at(good, Path::new("u.toml")).unwrap();
    let u = c.gnss.unwrap().ublox.unwrap();
    assert_eq!(
        (u.rate_hz, u.nmea, u.baud),
        (Some(25), Some(false), Some(460800))
    );
    let text = "[gnss]\ndevice = \"/dev/ttyACM0\"\nprotocol = \"vbox3i\"\n[gnss.ublox]\nrate_hz = 40\nbaud = 12345\n";
    let s = Config::from_str_at(text, Path::new("u.toml"))
        .unwrap_err()
        .to_string();
    for (pos, key) in [
        ("u.toml:3:", "gnss.protocol"),
        ("u.toml:5:", "gnss.ublox.rate_hz"),
        ("u.toml:6:", "gnss.ublox.baud"),
    ] {
        assert!(
            s.lines().any(|l| l.starts_with(pos) && l.contains(key)),
            "{key} at {pos}: {s}"
        );
    }
    let bad = "[gnss]\ndevice = \"/dev/ttyACM0\"\n[gnss.ublox]\ndynamic_model = \"rocket\"\n";
    let s = Config::from_str_at(bad, Path::new("u.toml"))
        .unwrap_err()
        .to_string();
    assert!(s.starts_with("u.toml:4:") && s.contains("rocket"), "{s}");
}
