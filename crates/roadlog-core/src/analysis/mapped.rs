//! A CAN signal the analyses read (`Message.Signal` from `[analysis.signals]`), found in the
//! decoded messages without comparing names on every frame.
//!
//! The DBC decoder shares one allocation of each message and signal name across all its
//! frames, so a message seen before is known by its name's pointer, and the signal's place
//! in it is remembered with its name's pointer. The names are held here (so their memory can
//! never be reused for another name while remembered), and anything that does not match goes
//! the long way by name. At 8 000 frames/s the name comparisons were 4 % of the daemon's
//! main thread (perf, issue 18).

use crate::event::CanSignals;
use std::sync::Arc;

/// Messages remembered at most (files decoded without shared names fill it; then it starts
/// over, so memory stays bounded).
const REMEMBERED: usize = 32;

#[derive(Debug, Clone)]
struct Seen {
    message: Arc<str>,
    /// Whether the message is the mapped one.
    mapped: bool,
    /// Where the signal was in it, and its name.
    at: Option<(usize, Arc<str>)>,
}

#[derive(Debug, Clone)]
pub struct MappedSignal {
    message: String,
    signal: String,
    seen: Vec<Seen>,
}

impl MappedSignal {
    /// From `Message.Signal`; `None` without a dot.
    pub fn parse(q: &Option<String>) -> Option<Self> {
        let (m, s) = q.as_deref()?.split_once('.')?;
        Some(Self {
            message: m.to_string(),
            signal: s.to_string(),
            seen: Vec::new(),
        })
    }

    /// The signal's value in `s`, when `s` is the mapped message and has it.
    pub fn value(&mut self, s: &CanSignals) -> Option<f64> {
        if let Some(seen) = self
            .seen
            .iter_mut()
            .find(|e| Arc::ptr_eq(&e.message, &s.message))
        {
            if !seen.mapped {
                return None;
            }
            if let Some((i, name)) = &seen.at
                && let Some((k, v)) = s.signals.entry_at(*i)
                && Arc::ptr_eq(k, name)
            {
                return Some(*v);
            }
            seen.at = s.signals.position(&self.signal);
            return value_at(s, &seen.at);
        }
        let mapped = *s.message == *self.message;
        let at = mapped.then(|| s.signals.position(&self.signal)).flatten();
        let value = value_at(s, &at);
        if self.seen.len() >= REMEMBERED {
            self.seen.clear();
        }
        self.seen.push(Seen {
            message: s.message.clone(),
            mapped,
            at,
        });
        value
    }
}

/// The value at a remembered place.
fn value_at(s: &CanSignals, at: &Option<(usize, Arc<str>)>) -> Option<f64> {
    at.as_ref()
        .and_then(|(i, _)| s.signals.entry_at(*i))
        .map(|e| *e.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Named;

    fn frame(message: &Arc<str>, names: &[&Arc<str>], values: &[f64]) -> CanSignals {
        let mut signals = Named::default();
        for (n, v) in names.iter().zip(values) {
            signals.insert((*n).clone(), *v);
        }
        CanSignals {
            message: message.clone(),
            id: 1,
            signals,
            labels: Named::default(),
            layout: None,
        }
    }

    #[test]
    fn finds_the_signal_by_name_and_then_by_place_and_follows_a_changed_layout() {
        let torque: Arc<str> = "Torque".into();
        let speed: Arc<str> = "Speed".into();
        let dyno: Arc<str> = "Dyno".into();
        let other: Arc<str> = "Other".into();
        let mut m = MappedSignal::parse(&Some("Dyno.Torque".into())).unwrap();
        assert_eq!(
            m.value(&frame(&dyno, &[&speed, &torque], &[1.0, 2.0])),
            Some(2.0)
        );
        assert_eq!(
            m.value(&frame(&dyno, &[&speed, &torque], &[3.0, 4.0])),
            Some(4.0)
        );
        // Another message with a signal of the same name is not the mapped one.
        assert_eq!(m.value(&frame(&other, &[&torque], &[9.0])), None);
        assert_eq!(m.value(&frame(&other, &[&torque], &[9.0])), None);
        // A frame without the signal, then one with it in another place (multiplexing).
        assert_eq!(m.value(&frame(&dyno, &[&speed], &[5.0])), None);
        assert_eq!(m.value(&frame(&dyno, &[&torque], &[6.0])), Some(6.0));
        // The same names in fresh allocations (a file decoded without shared names).
        let dyno2: Arc<str> = "Dyno".into();
        let torque2: Arc<str> = "Torque".into();
        assert_eq!(m.value(&frame(&dyno2, &[&torque2], &[7.0])), Some(7.0));
        assert_eq!(m.value(&frame(&dyno, &[&torque2], &[8.0])), Some(8.0));
    }

    #[test]
    fn remembers_a_bounded_number_of_messages() {
        let mut m = MappedSignal::parse(&Some("Dyno.Torque".into())).unwrap();
        let torque: Arc<str> = "Torque".into();
        for i in 0..1000 {
            let name: Arc<str> = if i % 2 == 0 { "Dyno" } else { "Other" }.into();
            let want = (i % 2 == 0).then_some(i as f64);
            assert_eq!(m.value(&frame(&name, &[&torque], &[i as f64])), want);
            assert!(m.seen.len() <= REMEMBERED);
        }
    }
}
