//! The set-up roadlog may send a u-blox receiver (`[gnss.ublox]`): navigation rate, dynamic
//! model, NAV-PVT on, NMEA off, a faster baud rate — as the messages for each generation:
//! * protocol 27 and later (M9, M10, F9): one CFG-VALSET to the RAM layer with the keys
//!   `CFG-RATE-MEAS`, `CFG-NAVSPG-DYNMODEL`, `CFG-MSGOUT-UBX_NAV_PVT_<port>`,
//!   `CFG-<port>OUTPROT-NMEA/UBX`, and `CFG-UART1-BAUDRATE` in a message of its own;
//! * earlier (M8): CFG-RATE, CFG-NAV5 (dynamic model only), CFG-MSG for NAV-PVT and the six
//!   standard NMEA sentences (the 3-byte form: the port it arrives on), CFG-PRT for the baud.
//!
//! RAM only: after a power cycle the receiver is as its owner left it, and roadlog sends the
//! set-up again at every (re)open. Pure: the source writes the frames and waits for each
//! ACK-ACK / ACK-NAK.

use crate::decode::ubx::frame;
use serde::{Deserialize, Serialize};

pub const CLASS_CFG: u8 = 0x06;
pub const ID_VALSET: u8 = 0x8A;
/// The first protocol version with the configuration interface (CFG-VALSET).
pub const VALSET_FROM_X100: u32 = 2700;
/// The fastest navigation rate set (u-blox receivers top out at 25 Hz).
pub const MAX_RATE_HZ: u32 = 25;

/// `[gnss.ublox]`: what roadlog sets on the receiver. Every key is optional; a receiver set
/// up beforehand works with none.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UbloxSetup {
    /// Navigation rate, Hz (1 to 25).
    pub rate_hz: Option<u32>,
    /// Dynamic platform model (`automotive` for a vehicle).
    pub dynamic_model: Option<DynamicModel>,
    /// NAV-PVT output on (true) or off.
    pub nav_pvt: Option<bool>,
    /// NMEA output on or off (false: only UBX on the port).
    pub nmea: Option<bool>,
    /// Raise the receiver's UART1 baud rate to this, then read at it.
    pub baud: Option<u32>,
    /// Which configuration interface: `auto` (asks MON-VER), `valset` (protocol ≥ 27) or
    /// `legacy` (CFG-RATE/CFG-MSG, M8).
    #[serde(default)]
    pub interface: SetupInterface,
    /// The receiver port roadlog is wired to (`uart1` or `usb`): CFG-VALSET's keys are per
    /// port.
    #[serde(default)]
    pub port: ReceiverPort,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SetupInterface {
    #[default]
    Auto,
    Valset,
    Legacy,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReceiverPort {
    #[default]
    Uart1,
    Usb,
}

/// The dynamic platform models both interfaces share (u-blox's numbering).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DynamicModel {
    Portable,
    Stationary,
    Pedestrian,
    Automotive,
    Sea,
    Airborne1g,
    Airborne2g,
    Airborne4g,
}

impl DynamicModel {
    fn code(self) -> u8 {
        match self {
            Self::Portable => 0,
            Self::Stationary => 2,
            Self::Pedestrian => 3,
            Self::Automotive => 4,
            Self::Sea => 5,
            Self::Airborne1g => 6,
            Self::Airborne2g => 7,
            Self::Airborne4g => 8,
        }
    }
}

/// One set-up message: what it is (for the report) and its frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetupMessage {
    pub what: String,
    pub class: u8,
    pub id: u8,
    pub frame: Vec<u8>,
}

/// The MON-VER poll (an empty MON-VER): the answer gives the protocol version.
pub fn mon_ver_poll() -> Vec<u8> {
    frame(0x0A, 0x04, &[])
}

/// Configuration keys (u-blox interface description, "Configuration items").
mod key {
    pub const RATE_MEAS: u32 = 0x3021_0001;
    pub const NAVSPG_DYNMODEL: u32 = 0x2011_0021;
    pub const MSGOUT_NAV_PVT_UART1: u32 = 0x2091_0007;
    pub const MSGOUT_NAV_PVT_USB: u32 = 0x2091_0009;
    pub const UART1OUTPROT_UBX: u32 = 0x1074_0001;
    pub const UART1OUTPROT_NMEA: u32 = 0x1074_0002;
    pub const USBOUTPROT_UBX: u32 = 0x1078_0001;
    pub const USBOUTPROT_NMEA: u32 = 0x1078_0002;
    pub const UART1_BAUDRATE: u32 = 0x4052_0001;
}

/// A CFG-VALSET to the RAM layer with `items` (key, little-endian value of the key's size).
fn valset(items: &[(u32, Vec<u8>)]) -> Vec<u8> {
    let mut p = vec![0x00, 0x01, 0x00, 0x00]; // version 0, layer RAM, reserved
    for (k, v) in items {
        p.extend_from_slice(&k.to_le_bytes());
        p.extend_from_slice(v);
    }
    frame(CLASS_CFG, ID_VALSET, &p)
}

fn message(what: impl Into<String>, class: u8, id: u8, frame: Vec<u8>) -> SetupMessage {
    SetupMessage {
        what: what.into(),
        class,
        id,
        frame,
    }
}

impl UbloxSetup {
    /// Whether there is anything to send but the baud rate.
    pub fn sets_anything(&self) -> bool {
        self.rate_hz.is_some()
            || self.dynamic_model.is_some()
            || self.nav_pvt.is_some()
            || self.nmea.is_some()
    }

    /// The message that raises the baud rate, for `valset` or legacy receivers.
    pub fn baud_message(&self, valset_interface: bool) -> Option<SetupMessage> {
        let b = self.baud?;
        Some(if valset_interface {
            let f = valset(&[(key::UART1_BAUDRATE, b.to_le_bytes().to_vec())]);
            message(format!("baud {b}"), CLASS_CFG, ID_VALSET, f)
        } else {
            // CFG-PRT, UART1: 8N1, UBX+NMEA+RTCM3 in, UBX (and NMEA unless off) out.
            let mut p = [0u8; 20];
            p[0] = 1;
            p[4..8].copy_from_slice(&0x08D0u32.to_le_bytes());
            p[8..12].copy_from_slice(&b.to_le_bytes());
            p[12..14].copy_from_slice(&0x0007u16.to_le_bytes());
            let out: u16 = if self.nmea == Some(false) { 0x01 } else { 0x03 };
            p[14..16].copy_from_slice(&out.to_le_bytes());
            message(
                format!("baud {b}"),
                CLASS_CFG,
                0x00,
                frame(CLASS_CFG, 0x00, &p),
            )
        })
    }

    /// The set-up messages (without the baud rate), in the order they are sent.
    pub fn messages(&self, valset_interface: bool) -> Vec<SetupMessage> {
        if valset_interface {
            self.valset_messages()
        } else {
            self.legacy_messages()
        }
    }

    fn valset_messages(&self) -> Vec<SetupMessage> {
        let usb = self.port == ReceiverPort::Usb;
        let mut items = vec![];
        let mut what = vec![];
        if let Some(hz) = self.rate_hz {
            let ms = (1000 / hz.clamp(1, MAX_RATE_HZ)) as u16;
            items.push((key::RATE_MEAS, ms.to_le_bytes().to_vec()));
            what.push(format!("rate {hz} Hz"));
        }
        if let Some(m) = self.dynamic_model {
            items.push((key::NAVSPG_DYNMODEL, vec![m.code()]));
            what.push(format!("{m:?}").to_lowercase());
        }
        if let Some(on) = self.nav_pvt {
            let k = if usb {
                key::MSGOUT_NAV_PVT_USB
            } else {
                key::MSGOUT_NAV_PVT_UART1
            };
            items.push((k, vec![on as u8]));
            let k = if usb {
                key::USBOUTPROT_UBX
            } else {
                key::UART1OUTPROT_UBX
            };
            items.push((k, vec![1]));
            what.push(format!("NAV-PVT {}", if on { "on" } else { "off" }));
        }
        if let Some(on) = self.nmea {
            let k = if usb {
                key::USBOUTPROT_NMEA
            } else {
                key::UART1OUTPROT_NMEA
            };
            items.push((k, vec![on as u8]));
            what.push(format!("NMEA {}", if on { "on" } else { "off" }));
        }
        if items.is_empty() {
            return vec![];
        }
        vec![message(
            format!("CFG-VALSET ({})", what.join(", ")),
            CLASS_CFG,
            ID_VALSET,
            valset(&items),
        )]
    }

    fn legacy_messages(&self) -> Vec<SetupMessage> {
        let mut out = vec![];
        if let Some(hz) = self.rate_hz {
            let ms = (1000 / hz.clamp(1, MAX_RATE_HZ)) as u16;
            let mut p = ms.to_le_bytes().to_vec();
            p.extend_from_slice(&1u16.to_le_bytes()); // one measurement per solution
            p.extend_from_slice(&1u16.to_le_bytes()); // GPS time
            out.push(message(
                format!("CFG-RATE ({hz} Hz)"),
                CLASS_CFG,
                0x08,
                frame(CLASS_CFG, 0x08, &p),
            ));
        }
        if let Some(m) = self.dynamic_model {
            let mut p = [0u8; 36];
            p[0] = 0x01; // mask: the dynamic model only
            p[2] = m.code();
            out.push(message(
                format!("CFG-NAV5 ({})", format!("{m:?}").to_lowercase()),
                CLASS_CFG,
                0x24,
                frame(CLASS_CFG, 0x24, &p),
            ));
        }
        let mut rate = |what: String, class: u8, id: u8, on: bool| {
            let f = frame(CLASS_CFG, 0x01, &[class, id, on as u8]);
            out.push(message(what, CLASS_CFG, 0x01, f));
        };
        if let Some(on) = self.nav_pvt {
            rate(format!("CFG-MSG NAV-PVT {}", on as u8), 0x01, 0x07, on);
        }
        if let Some(on) = self.nmea {
            for (name, id) in [
                ("GGA", 0),
                ("GLL", 1),
                ("GSA", 2),
                ("GSV", 3),
                ("RMC", 4),
                ("VTG", 5),
            ] {
                rate(format!("CFG-MSG {name} {}", on as u8), 0xF0, id, on);
            }
        }
        out
    }
}
