//! The documentation keeps up with the code: every config key the code accepts is in
//! docs/configuration.md, every channel it records is in docs/channels.md, every command's
//! `--help` points to its section of docs/commands.md (which exists), and the README stays a
//! front door (under 200 lines, linking every page of docs/).

use crate::common;

use roadlog::config::Config;
use roadlog::core::codec;
use roadlog::core::event::{CanFrame, CanSignals, Envelope, GnssFix, Notice, Payload, Status};
use roadlog::core::time::{ClockSample, TimeBase};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

fn doc(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Dotted paths of every key under `v` (`section.key`, `section.table.key`, arrays of tables
/// as `section.key[].sub`).
fn keys(prefix: &str, v: &Value, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.insert(path.clone());
                keys(&path, x, out);
            }
        }
        Value::Array(a) => {
            if let Some(first @ Value::Object(_)) = a.first() {
                keys(&format!("{prefix}[]"), first, out);
            }
        }
        _ => {}
    }
}

/// Every key of a config with every section present (only the required keys given: the rest
/// are the code's defaults, `None` ones included as null).
fn config_keys() -> BTreeSet<String> {
    let text = "[gnss]\ndevice = \"/dev/ttyUSB0\"\n[can]\ninterface = \"can0\"\n[recorder]\ndir = \"rec\"\n[live]\n\
                [upload]\nendpoint = \"http://127.0.0.1:8333\"\nbucket = \"fleet\"\nvehicle_id = \"a\"\ncredentials_file = \"k\"\n\
                [mqtt]\nurl = \"mqtts://127.0.0.1\"\n";
    let cfg = Config::from_str_at(text, Path::new("all.toml")).unwrap();
    let mut out = BTreeSet::new();
    keys("", &serde_json::to_value(&cfg).unwrap(), &mut out);
    out
}

#[test]
fn every_config_key_is_documented() {
    let all = config_keys();
    assert!(
        all.contains("gnss.device")
            && all.contains("can.signals.torque")
            && all.contains("vehicle.crr")
            && all.contains("coastdown.fit_f1")
            && all.contains("cycle.classes[].name"),
        "the key walk found {all:?}"
    );
    let text = doc("docs/configuration.md");
    let missing: Vec<&String> = all
        .iter()
        .filter(|k| !text.contains(&format!("`{k}`")) && !text.contains(&format!("`[{k}]`")))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/configuration.md does not name these keys (as `section.key`, tables as `[table]`): {missing:?}"
    );
}

/// One envelope of every kind of payload.
fn every_payload() -> Vec<Payload> {
    let (_, anchor) = TimeBase::new(ClockSample {
        mono_ns: 1,
        wall_ns: 1_765_000_000_000_000_000,
    });
    let fix = GnssFix {
        latitude_deg: Some(12.9),
        longitude_deg: Some(77.6),
        speed_mps: Some(3.0),
        ..Default::default()
    };
    let signals: CanSignals =
        roadlog::core::decode::dbc::DbcDecoder::from_text(include_str!("../../config/dyno.dbc"))
            .unwrap()
            .decode(0x120, false, &[100, 0, 0, 0, 0, 0, 0, 0])
            .unwrap();
    let notice = Notice {
        component: "gnss0".into(),
        kind: "gap".into(),
        detail: String::new(),
        uploaded: None,
    };
    let status = Status {
        component: "can".into(),
        state: "ok".into(),
        counters: Default::default(),
        detail: String::new(),
    };
    let v = vec![
        Payload::Gnss(Box::new(fix)),
        Payload::CanFrame(CanFrame::new("can0", 0x120, false, &[1, 2])),
        Payload::CanSignals(signals),
        Payload::Clock(anchor),
        Payload::Event(notice),
        Payload::Status(status),
    ];
    // Adding a kind of payload without a sample here stops this from compiling.
    for p in &v {
        match p {
            Payload::Gnss(_)
            | Payload::CanFrame(_)
            | Payload::CanSignals(_)
            | Payload::Clock(_)
            | Payload::Event(_)
            | Payload::Status(_)
            | Payload::Analysis(_) => {}
        }
    }
    v
}

#[test]
fn every_channel_is_documented() {
    let mut topics = BTreeSet::new();
    for p in every_payload() {
        for e in codec::encode(&Envelope::at(1, p)) {
            let t = e.topic.to_string();
            let t = if t.starts_with(codec::CAN_SIGNALS_PREFIX) && t != codec::TOPIC_CAN_RAW {
                "/can/<Message>".to_string()
            } else {
                t
            };
            topics.insert(t);
        }
    }
    topics.extend(
        roadlog::core::analysis::TOPICS
            .iter()
            .map(|t| t.to_string()),
    );
    assert!(topics.len() >= 15, "{topics:?}");
    let text = doc("docs/channels.md");
    let missing: Vec<&String> = topics
        .iter()
        .filter(|t| !text.contains(&format!("`{t}`")))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/channels.md does not describe {missing:?}"
    );
}

/// The subcommands `roadlog --help` lists.
fn subcommands() -> Vec<String> {
    commands_of(&[])
}

/// The subcommands `roadlog PATH... --help` lists.
fn commands_of(path: &[&str]) -> Vec<String> {
    let mut args = path.to_vec();
    args.push("--help");
    let out = common::roadlog_ok(args);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.split("Commands:")
        .nth(1)
        .unwrap_or("")
        .split("Options:")
        .next()
        .unwrap_or("")
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect()
}

/// Every command and subcommand (`cycle build`, `fleet summary`, …), as argument lists.
fn every_command() -> Vec<Vec<String>> {
    let mut out = vec![];
    for c in subcommands() {
        let subs = commands_of(&[&c]);
        out.push(vec![c.clone()]);
        out.extend(subs.into_iter().map(|s| vec![c.clone(), s]));
    }
    out
}

/// The long options a help text lists.
fn long_options(help: &str) -> Vec<String> {
    let mut v: Vec<String> = help
        .lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = t
                .strip_prefix("-")
                .filter(|r| r.chars().nth(1) == Some(','))
                .map_or(t, |r| r[2..].trim_start());
            let name = t.strip_prefix("--")?;
            let name: String = name
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                .collect();
            (!name.is_empty() && name != "help").then(|| format!("--{name}"))
        })
        .collect();
    v.sort();
    v.dedup();
    v
}

/// Every `--help` of every command and subcommand is for users: it points to its section of
/// docs/commands.md (`cycle build`, `cycle stats` and `fleet summary` did not), has no note
/// for developers (`--s3-config` ended with "(Its own id: a command may also take
/// `--config`, and two arguments must not share one.)", its value was `<s3_config>`), and
/// every option it lists is named in that section (`demo` left out five).
#[test]
fn every_help_is_for_users_and_every_option_is_documented() {
    let page = doc("docs/commands.md");
    let section = |c: &str| -> String {
        let head = format!("## {c}");
        page.lines()
            .skip_while(|l| *l != head)
            .skip(1)
            .take_while(|l| !l.starts_with("## "))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let not_for_users = [
        "Its own id",
        "must not share",
        "TODO",
        "FIXME",
        "XXX",
        "unwrap",
        "clap",
        "#[",
        "struct ",
        "fn ",
        "<s3_config>",
        "_config>",
        "id = \"",
    ];
    let cmds = every_command();
    assert!(cmds.len() >= 18, "{cmds:?}");
    for c in &cmds {
        let mut args: Vec<&str> = c.iter().map(String::as_str).collect();
        args.push("--help");
        let help = String::from_utf8_lossy(&common::roadlog_ok(&args).stdout).into_owned();
        let name = c.join(" ");
        let pointer = format!("Reference: docs/commands.md#{}", c[0]);
        assert!(
            help.contains(&pointer),
            "`roadlog {name} --help` lacks {pointer}"
        );
        for bad in not_for_users {
            assert!(
                !help.contains(bad),
                "`roadlog {name} --help` has {bad:?}:\n{help}"
            );
        }
        let text = section(&c[0]);
        for o in long_options(&help) {
            assert!(
                text.contains(&o),
                "docs/commands.md#{} does not name `{name} {o}`",
                c[0]
            );
        }
    }
}

#[test]
fn every_command_help_points_to_its_section() {
    let cmds = subcommands();
    assert!(cmds.len() >= 12, "{cmds:?}");
    let page = doc("docs/commands.md");
    for c in &cmds {
        let out = common::roadlog_ok([c.as_str(), "--help"]);
        let help = String::from_utf8_lossy(&out.stdout);
        let pointer = format!("docs/commands.md#{c}");
        assert!(
            help.contains(&pointer),
            "`roadlog {c} --help` does not name {pointer}"
        );
        assert!(
            page.lines().any(|l| l == format!("## {c}")),
            "docs/commands.md has no `## {c}` section"
        );
    }
}

#[test]
fn the_readme_is_a_front_door_to_every_page() {
    let readme = doc("README.md");
    let n = readme.lines().count();
    assert!(
        n <= 130,
        "README.md is {n} lines; move reference text into docs/"
    );
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        if name.ends_with(".md") {
            assert!(
                readme.contains(&format!("docs/{name}")),
                "README.md does not link docs/{name}"
            );
        }
    }
    // Every relative link of the README and the docs names a file that exists.
    for page in std::iter::once("README.md".to_string()).chain(
        std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| format!("docs/{}", e.unwrap().file_name().to_string_lossy())),
    ) {
        if !page.ends_with(".md") {
            continue;
        }
        let text = doc(&page);
        let base = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(&page)
            .parent()
            .unwrap()
            .to_path_buf();
        for (i, _) in text.match_indices("](") {
            let target: String = text[i + 2..].chars().take_while(|c| *c != ')').collect();
            let file = target.split('#').next().unwrap_or("");
            if file.is_empty() || file.contains("://") {
                continue;
            }
            assert!(
                base.join(file).exists(),
                "{page}: link to {target} names no file"
            );
        }
    }
}

/// What each command's help says (issue 16: `export` said "(.vbo)" only and left FILES and
/// `--out` undescribed, `import` omitted NMEA and candump, `demo --repeat` and `--can-hz`
/// were hidden, `inspect <FILE>` undescribed).
#[test]
fn help_describes_every_argument_and_format() {
    let help = |cmd: &str| {
        String::from_utf8_lossy(&common::roadlog_ok([cmd, "--help"]).stdout).into_owned()
    };
    let export = help("export");
    for s in [
        "vbo",
        "candump",
        "cycle-csv",
        "fastsim-csv",
        "Recorded MCAP files",
        "The file to write",
    ] {
        assert!(export.contains(s), "export --help lacks {s}:\n{export}");
    }
    let import = help("import");
    for s in ["NMEA", "candump", ".vbo", "VBOX 3i", "cycle CSV"] {
        assert!(import.contains(s), "import --help lacks {s}:\n{import}");
    }
    let demo = help("demo");
    for s in ["--repeat", "--can-hz", "--start-unix-s"] {
        assert!(demo.contains(s), "demo --help lacks {s}");
    }
    let inspect = help("inspect");
    assert!(inspect.contains("The MCAP file"), "{inspect}");
}
