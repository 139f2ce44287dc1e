//! Session analysis over recorded files: the files are read in recording order through the
//! damage-tolerant reader, fed to the same analyses the daemon runs live, and compared with
//! what it published (`replay_check`). `analyze`, `report`, `export` and `cycle` all read
//! recordings through here.

use super::replay_check::{CheckScope, Comparer, ReplayCheck, narrow, session_scope};
pub use super::spans::{FileSpan, RecordingSpan};
use crate::config::{Config, load_vehicle};
use crate::core::analysis::coastdown::RunTrace;
use crate::core::analysis::power::{PerSecond, PowerSecond};
use crate::core::analysis::{Analyses, AnalysisSetup, Output, Report};
use crate::core::codec;
use crate::core::event::{Envelope, Payload};
use crate::storage::metadata;
use crate::storage::read::{Item, McapFile, Opener, read_metadata_with};
use crate::storage::recover::{RECOVERY_METADATA, RECOVERY_ONLY_THE_TAIL};
use std::path::{Path, PathBuf};

/// The result of an analysis run over files.
pub struct Analysis {
    pub report: Report,
    pub setup: AnalysisSetup,
    pub check: Option<ReplayCheck>,
    pub trace_1hz: Vec<(i64, f64)>,
    pub unfinished: Vec<(PathBuf, String)>,
    /// Warnings that are not data loss (a file given twice).
    pub notes: Vec<String>,
    /// What each file held (in recording order).
    pub files: Vec<FileSpan>,
    /// The recordings read, in the order they began (`offline::recordings`).
    pub recordings: Vec<RecordingSpan>,
    /// The first fix's time (s): the results' `*_s` times count from it.
    pub origin_s: Option<f64>,
    /// With [`Collect::traces`]: each coast-down run's samples and the power per second.
    pub coast_traces: Vec<RunTrace>,
    pub power_1hz: Vec<PowerSecond>,
    /// With [`Collect::traces`]: the first fix's position in each second since the origin
    /// (second, latitude °, longitude °, East-positive).
    pub position_1hz: Vec<(i64, f64, f64)>,
}

impl Analysis {
    /// The recording of the micro-trip with index `index`.
    fn recording_of_trip(&self, index: usize) -> Option<&RecordingSpan> {
        self.recordings
            .iter()
            .find(|r| r.microtrips.contains(&index))
    }

    /// The 1 Hz trace seconds of the micro-trip with index `index` starting at `start_s`
    /// for `duration_s` (seconds since the origin), from its own recording's trace.
    pub fn trip_seconds(&self, index: usize, start_s: f64, duration_s: f64) -> &[(i64, f64)] {
        let range = self
            .recording_of_trip(index)
            .map_or(0..self.trace_1hz.len(), |r| r.trace.clone());
        let t = &self.trace_1hz[range];
        let from = t.partition_point(|(s, _)| (*s as f64) < start_s);
        let to = t.partition_point(|(s, _)| (*s as f64) < start_s + duration_s);
        &t[from..to.max(from)]
    }

    /// The file a micro-trip (index, start) began in, among its own recording's files.
    pub fn trip_file(&self, index: usize, start_s: f64) -> Option<&FileSpan> {
        let range = self
            .recording_of_trip(index)
            .map_or(0..self.files.len(), |r| r.files.clone());
        super::spans::file_at(&self.files[range], self.origin_s, start_s)
    }
}

/// What to keep beyond the report, and whom to tell how far the reading is.
#[derive(Default)]
pub struct Collect<'a> {
    /// Keep coast-down run samples and the power per second (for `roadlog report`).
    pub traces: bool,
    /// Called now and then with the bytes read so far (of all files).
    pub progress: Option<&'a dyn Fn(u64)>,
    /// How the files are opened (local only unless a command that takes `s3://` says).
    pub opener: Opener,
}

/// The setup recorded in the first file that has one, checked exactly as a config's
/// sections are (`config::validate_setup`). A recorded setup that does not parse or does not
/// check is never used: the second value names the file and why, for the caller to report.
pub fn recorded_setup(
    files: &[PathBuf],
    opener: &Opener,
) -> (Option<AnalysisSetup>, Option<(PathBuf, String)>) {
    for f in files {
        let Some(text) =
            read_metadata_with(f, opener).and_then(|mut m| m.remove(metadata::ANALYSIS_SETUP))
        else {
            continue;
        };
        let why = match serde_json::from_str::<AnalysisSetup>(&text) {
            Ok(s) => match crate::config::validate_setup(&s) {
                problems if problems.is_empty() => return (Some(s), None),
                problems => problems.join("; "),
            },
            Err(e) => format!("does not parse ({e})"),
        };
        return (
            None,
            Some((
                f.clone(),
                format!("its recorded analysis setup is invalid: {why}"),
            )),
        );
    }
    (None, None)
}

/// Whether the files say the daemon ran no analyses live (then there is nothing to compare
/// and the recomputed messages need not be kept). Unknown (older files): assume it did.
fn recorded_without_analyses(files: &[PathBuf], opener: &Opener) -> bool {
    files.iter().all(|f| {
        read_metadata_with(f, opener)
            .is_some_and(|m| m.get(metadata::LIVE_ANALYSES).is_some_and(|v| v == "false"))
    })
}

/// Run the analyses over `files` with `setup` (`None`: the recorded setup, else defaults).
pub fn analyze_files(files: &[PathBuf], setup: Option<AnalysisSetup>) -> anyhow::Result<Analysis> {
    analyze_files_with(files, setup, &Collect::default())
}

/// The setup of files that recorded none: the built-in vehicle, the demo's signal names.
fn default_setup() -> AnalysisSetup {
    AnalysisSetup {
        signals: crate::sources::sim::demo_signal_map(),
        ..Default::default()
    }
}

/// [`analyze_files`], keeping what `collect` asks for.
pub fn analyze_files_with(
    files: &[PathBuf],
    setup: Option<AnalysisSetup>,
    collect: &Collect,
) -> anyhow::Result<Analysis> {
    let grouped =
        super::recordings::group_with(&super::recordings::expand_folders(files)?, &collect.opener)?;
    let mut notes = grouped.notes.clone();
    notes.extend(grouped.setup_note());
    let all = grouped.files();
    let (recorded, invalid) = recorded_setup(&all, &collect.opener);
    let compare = invalid.is_none()
        && (setup.is_none() || setup == recorded)
        && !recorded_without_analyses(&all, &collect.opener);
    let scope = session_scope(&grouped);
    let instead = if setup.is_some() {
        "the given setup was used instead"
    } else {
        "the built-in defaults were used instead"
    };
    let setup = setup.or(recorded).unwrap_or_else(default_setup);
    let mut run = Run {
        analyses: Analyses::new(setup.clone()),
        per_second: PerSecond::default(),
        cmp: Comparer::default(),
        out: vec![],
        compare,
        collect,
        scope,
        unfinished: vec![],
        positions: vec![],
    };
    if collect.traces {
        run.analyses = run.analyses.with_traces();
    }
    if let Some((f, why)) = invalid {
        run.unfinished.push((f, format!("{why}; {instead}")));
    }
    let mut spans = vec![];
    let mut recordings: Vec<RecordingSpan> = vec![];
    let mut read_before = 0u64;
    for (n, r) in grouped.recordings.iter().enumerate() {
        if n > 0 {
            run.end_recording();
            close_last(&mut recordings, &run.analyses);
        }
        let (files_from, trips_from, trace_from) = (
            spans.len(),
            run.analyses.microtrips_closed(),
            run.analyses.trace_1hz().len(),
        );
        for (k, file) in r.files.iter().enumerate() {
            let is_last = n + 1 == grouped.recordings.len() && k + 1 == r.files.len();
            let span = run.read_file(file, is_last, read_before)?;
            read_before += span.bytes;
            if let Some(p) = collect.progress {
                p(read_before);
            }
            spans.push(span);
        }
        recordings.push(RecordingSpan {
            id: r.id.clone(),
            vehicle: r.vehicle.clone(),
            files: files_from..spans.len(),
            microtrips: trips_from..run.analyses.microtrips_closed(),
            trace: trace_from..run.analyses.trace_1hz().len(),
        });
    }
    notes.extend(super::recordings::overlaps(&recordings, &spans));
    Ok(run.finish(setup, spans, recordings, notes))
}

/// The last recording's ranges end where the analyses are now: what its stream's end closed
/// (the trip in progress, the smoother's last seconds) is its own.
fn close_last(recordings: &mut [RecordingSpan], a: &Analyses) {
    if let Some(r) = recordings.last_mut() {
        r.microtrips.end = a.microtrips_closed();
        r.trace.end = a.trace_1hz().len();
    }
}

/// One analysis run over the files, file after file.
struct Run<'a> {
    analyses: Analyses,
    per_second: PerSecond,
    cmp: Comparer,
    /// Outputs of the last input, not yet handed on.
    out: Vec<Output>,
    /// Compare the recomputed messages with the recorded ones.
    compare: bool,
    collect: &'a Collect<'a>,
    scope: CheckScope,
    positions: Vec<(i64, f64, f64)>,
    unfinished: Vec<(PathBuf, String)>,
}

impl Run<'_> {
    /// Feed one file's messages; what it held, and what it lost, are noted.
    fn read_file(
        &mut self,
        file: &Path,
        is_last: bool,
        read_before: u64,
    ) -> anyhow::Result<FileSpan> {
        let mut reader = McapFile::open_with(file, &self.collect.opener)?;
        let mut span = FileSpan {
            path: file.to_path_buf(),
            bytes: reader.len(),
            ..Default::default()
        };
        loop {
            let m = match reader.next_item() {
                None => break,
                Some(Item::Message(m)) => m,
                Some(Item::Metadata { name, metadata }) if name == RECOVERY_METADATA => {
                    let tail = metadata
                        .get(RECOVERY_ONLY_THE_TAIL)
                        .is_some_and(|v| v == "true");
                    narrow(&mut self.scope, file, tail && is_last, "a recovered file");
                    continue;
                }
                Some(_) => continue,
            };
            span.messages += 1;
            span.first_log_ns.get_or_insert(m.log_time);
            span.last_log_ns = Some(m.log_time);
            if let Some(p) = self.collect.progress
                && span.messages.is_multiple_of(4096)
            {
                p(read_before + reader.position());
            }
            self.on_message(&m.channel, m.log_time, &m.data, &mut span);
        }
        if reader.report.lossy() {
            let tail = reader.report.damage_only_at_tail(reader.data_limit());
            narrow(&mut self.scope, file, tail && is_last, "damaged");
        }
        for p in reader.report.problems() {
            self.unfinished.push((file.to_path_buf(), p));
        }
        span.sha256 = reader
            .sha256_of_all()
            .transpose()
            .map_err(|e| anyhow::anyhow!("{}: cannot read it whole: {e}", file.display()))?;
        Ok(span)
    }

    /// One message: what the analyses read goes to them, what they published live to the
    /// comparison.
    fn on_message(
        &mut self,
        channel: &crate::storage::read::Channel,
        log_time: u64,
        data: &[u8],
        span: &mut FileSpan,
    ) {
        let topic = channel.topic.as_str();
        let wanted = topic == codec::TOPIC_GNSS_FIELDS
            || (topic.starts_with(codec::CAN_SIGNALS_PREFIX) && topic != codec::TOPIC_CAN_RAW)
            || topic.starts_with("/analysis/");
        if !wanted {
            return;
        }
        let payload = if topic == codec::TOPIC_GNSS_FIELDS && data.first() == Some(&b'{') {
            crate::core::analysis::decode_fix_for_analysis(data).map(|f| Payload::Gnss(Box::new(f)))
        } else {
            codec::decode_in(topic, channel.layout.as_ref(), data)
        };
        let Some(payload) = payload else { return };
        let env = Envelope::at(log_time, payload);
        match &env.payload {
            Payload::Gnss(fix) if fix.speed_mps.is_some() && fix.has_solution() => {
                let t = crate::core::analysis::fix_time_s(&env, fix);
                span.fixes += 1;
                span.first_fix_s.get_or_insert(t);
                span.last_fix_s = Some(t);
            }
            Payload::CanSignals(_) => span.can_signal_messages += 1,
            _ => {}
        }
        let position = match &env.payload {
            Payload::Gnss(f) if self.collect.traces && f.has_solution() => f
                .latitude_deg
                .zip(f.longitude_deg)
                .map(|p| (crate::core::analysis::fix_time_s(&env, f), p)),
            _ => None,
        };
        match env.payload {
            Payload::Analysis(o) => self.cmp.recorded(o),
            _ => self.analyses.on_envelope(&env, &mut self.out),
        }
        if let (Some((t, (lat, lon))), Some(o)) = (position, self.analyses.origin_s()) {
            let sec = (t - o).floor() as i64;
            if self.positions.last().is_none_or(|&(l, _, _)| l < sec) {
                self.positions.push((sec, lat, lon));
            }
        }
        self.collect_power();
        if self.compare {
            for o in self.out.drain(..) {
                self.cmp.recomputed(o);
            }
        } else {
            self.out.clear();
        }
    }

    /// The power samples of the last outputs, per second (when traces are asked for).
    fn collect_power(&mut self) {
        if self.collect.traces {
            for o in &self.out {
                if let Output::Power(p) = o {
                    self.per_second.push(p);
                }
            }
        }
    }

    /// Between two recordings: the first one's stream ends (`Analyses::end_recording`).
    fn end_recording(&mut self) {
        self.analyses.end_recording(&mut self.out);
        self.collect_power();
        if self.collect.traces {
            self.per_second.finish();
        }
        if self.compare {
            for o in self.out.drain(..) {
                self.cmp.recomputed(o);
            }
        } else {
            self.out.clear();
        }
    }

    /// End of the files: the analyses' last results, the replay check, the whole result.
    fn finish(
        mut self,
        setup: AnalysisSetup,
        files: Vec<FileSpan>,
        recordings: Vec<RecordingSpan>,
        notes: Vec<String>,
    ) -> Analysis {
        self.analyses.finish(&mut self.out);
        self.collect_power();
        if self.collect.traces {
            self.per_second.finish();
        }
        for o in self.out.drain(..) {
            self.cmp.recomputed(o);
        }
        let (cmp, scope) = (self.cmp, &self.scope);
        let check = (self.compare && cmp.any_recorded()).then(|| match scope {
            CheckScope::None(why) => ReplayCheck {
                skipped: Some(format!("not compared: {why}")),
                ..Default::default()
            },
            CheckScope::Whole if !cmp.recorded_the_end() => cmp.finish(&CheckScope::Prefix(
                "the session's end (its /analysis/report) is not in these files".into(),
            )),
            s => cmp.finish(s),
        });
        let a = &self.analyses;
        let mut recordings = recordings;
        close_last(&mut recordings, a);
        Analysis {
            report: a.report(),
            setup,
            check,
            trace_1hz: a.trace_1hz().to_vec(),
            unfinished: self.unfinished,
            notes,
            files,
            recordings,
            origin_s: a.origin_s(),
            coast_traces: a.coast_traces().to_vec(),
            power_1hz: self.per_second.seconds,
            position_1hz: self.positions,
        }
    }
}

/// The setup a user asks for with `--config` and `--vehicle` (`None`: as recorded) and
/// where it came from, in words.
pub fn setup_for(
    config: Option<&Path>,
    vehicle: Option<&Path>,
    files: &[PathBuf],
    opener: &Opener,
) -> anyhow::Result<(Option<AnalysisSetup>, String)> {
    let mut setup = None;
    let mut source = vec![];
    if let Some(c) = config {
        let cfg = Config::load(c)?;
        setup = Some(cfg.analysis_setup());
        source.push(format!("config file {}", c.display()));
    }
    if let Some(v) = vehicle {
        let vehicle = load_vehicle(v)?;
        let base = setup.or_else(|| recorded_setup(files, opener).0);
        if source.is_empty() {
            source.push(if base.is_some() {
                "signals, coast-down rules and motor as recorded".to_string()
            } else {
                "built-in signals, coast-down rules and motor".to_string()
            });
        }
        let mut s = base.unwrap_or_else(default_setup);
        s.vehicle = vehicle;
        setup = Some(s);
        source.push(format!("vehicle from {}", v.display()));
    }
    if setup.is_none() {
        source.push(match recorded_setup(files, opener) {
            (Some(_), _) => match files.iter().find(|f| {
                read_metadata_with(f, opener)
                    .is_some_and(|m| m.contains_key(metadata::ANALYSIS_SETUP))
            }) {
                Some(f) => format!("as recorded (analysis_setup in {})", f.display()),
                None => "as recorded".to_string(),
            },
            (None, Some((f, _))) => format!(
                "built-in defaults (the analysis_setup recorded in {} is invalid)",
                f.display()
            ),
            (None, None) => "built-in defaults (no setup recorded in the files)".to_string(),
        });
    }
    Ok((setup, source.join("; ")))
}

/// One warning line on stderr per damaged region that was skipped.
pub fn warn_skipped(unfinished: &[(PathBuf, String)], consequence: &str) {
    for (f, why) in unfinished {
        eprintln!("roadlog: warning: {}: {why}; {consequence}", f.display());
    }
}
