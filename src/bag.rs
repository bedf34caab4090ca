//! rosbag2 MCAP files of grasps, in memory: the iCub dataset written as the messages the node
//! receives (schemas embedded as `ros2msg` text with every nested type, payloads CDR
//! little-endian with the 4-byte encapsulation header), such a file read back as typed messages,
//! and recordings of a replay (inputs, posteriors, decisions and label requests) written by
//! [`BagWriter`].
//! Reading and writing files is the caller's job.
//!
//! Per grasp: `/stork/grasp_event` START, then per 10 Hz time slice `/joint_states` (the 9
//! encoders under the iCub right hand's joint names) and `/tactile_states` (raw taxels, as the
//! dataset has them), then END, then the true label on `/stork/true_label` (std_msgs/String).

use crate::dataset::Grasp;
use crate::interface;
use crate::interface::msg::{
    ChannelFloat32, ClassPosterior, GraspDecision, GraspEvent, Header, JointState, LabelRequest,
    StringMsg, TactileState, Time,
};
use crate::tactile::HandProfile;
use byteorder::LittleEndian;
use serde::{de::DeserializeOwned, Serialize};
use std::collections::BTreeMap;
use std::io::Cursor;
use thiserror::Error;

/// The topics of a bag, under the root namespace, in channel order: the node's inputs, then its
/// outputs (in recordings).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum BagTopic {
    /// `/joint_states`.
    Joint,
    /// `/tactile_states`.
    Tactile,
    /// `/stork/grasp_event`.
    Event,
    /// `/stork/true_label`.
    Label,
    /// `/stork/posterior`.
    Posterior,
    /// `/stork/decision`.
    Decision,
    /// `/stork/label_request`.
    LabelRequest,
}

impl BagTopic {
    /// The inputs: what a bag of grasps holds and what [`read_bag`] reads.
    pub const INPUTS: [BagTopic; 4] = [Self::Joint, Self::Tactile, Self::Event, Self::Label];
    /// Inputs and outputs: what a recording holds.
    pub const ALL: [BagTopic; 7] = [
        Self::Joint,
        Self::Tactile,
        Self::Event,
        Self::Label,
        Self::Posterior,
        Self::Decision,
        Self::LabelRequest,
    ];

    /// The topic's name in the bag (the node's topic under the root namespace).
    fn name(self) -> String {
        match self {
            Self::Joint => interface::JOINT_STATES.full_name(""),
            Self::Tactile => interface::TACTILE_STATES.full_name(""),
            Self::Event => interface::GRASP_EVENT.full_name(""),
            Self::Label => interface::TRUE_LABEL.full_name(""),
            Self::Posterior => interface::POSTERIOR.full_name(""),
            Self::Decision => interface::DECISION.full_name(""),
            Self::LabelRequest => interface::LABEL_REQUEST.full_name(""),
        }
    }

    /// The message type, as rosbag2 writes it.
    fn type_name(self) -> String {
        match self {
            Self::Joint => interface::JOINT_STATES.type_name(),
            Self::Tactile => interface::TACTILE_STATES.type_name(),
            Self::Event => interface::GRASP_EVENT.type_name(),
            Self::Label => interface::TRUE_LABEL.type_name(),
            Self::Posterior => interface::POSTERIOR.type_name(),
            Self::Decision => interface::DECISION.type_name(),
            Self::LabelRequest => interface::LABEL_REQUEST.type_name(),
        }
    }

    /// The input topic a bag's channel name is, if it is one.
    fn of(topic: &str) -> Option<Self> {
        Self::INPUTS.into_iter().find(|t| t.name() == topic)
    }
}
/// Seconds between time slices (the dataset's 10 Hz).
pub const SLICE_PERIOD: f64 = 0.1;
/// Seconds between the end of one grasp and the start of the next.
pub const GRASP_GAP: f64 = 1.0;
/// Bag time of the first message, seconds.
pub const START_TIME: f64 = 1_700_000_000.0;
/// The CDR little-endian encapsulation header.
const CDR_LE: [u8; 4] = [0, 1, 0, 0];
const SEPARATOR: &str =
    "================================================================================";

/// A bag that cannot be read or written.
#[derive(Debug, Error)]
pub enum BagError {
    /// The MCAP container is malformed.
    #[error("not a readable MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A payload does not decode as its topic's message type.
    #[error("message {index} on {topic} does not decode as {ty}: {reason}")]
    Payload {
        /// Message index in log-time order.
        index: usize,
        /// Topic.
        topic: String,
        /// Expected type.
        ty: &'static str,
        /// Why.
        reason: String,
    },
    /// A message for a topic the writer has no channel for.
    #[error("the bag being written has no channel for {0}")]
    NoChannel(String),
    /// Serialising a message failed.
    #[error("cannot encode a {ty} message: {reason}")]
    Encode {
        /// Type.
        ty: &'static str,
        /// Why.
        reason: String,
    },
    /// Slices that do not fit the hand profile they are written as.
    #[error("{0}")]
    Layout(String),
}

/// A message of a bag, decoded.
#[derive(Clone, Debug, PartialEq)]
pub enum BagMessage {
    /// `/joint_states`.
    Joint(JointState),
    /// `/tactile_states`.
    Tactile(TactileState),
    /// `/stork/grasp_event`.
    Event(GraspEvent),
    /// `/stork/true_label`.
    Label(StringMsg),
}

/// A decoded message with its log time (nanoseconds).
#[derive(Clone, Debug, PartialEq)]
pub struct Stamped {
    /// Log time, nanoseconds since the epoch.
    pub log_time: u64,
    /// The message.
    pub message: BagMessage,
}

/// `ros2msg` definitions, dependencies appended the way rosbag2 writes them.
fn definition(topic: BagTopic) -> String {
    const TIME: &str = "int32 sec\nuint32 nanosec\n";
    const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
    const CHANNEL: &str = "string name\nfloat32[] values\n";
    let dep = |name: &str, text: &str| format!("{SEPARATOR}\nMSG: {name}\n{text}");
    let header_deps = dep("std_msgs/Header", HEADER) + &dep("builtin_interfaces/Time", TIME);
    match topic {
        BagTopic::Joint => format!(
            "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n{header_deps}"
        ),
        BagTopic::Tactile => format!(
            "{}{header_deps}{}",
            include_str!("../msg/msg/TactileState.msg"),
            dep("sensor_msgs/ChannelFloat32", CHANNEL)
        ),
        BagTopic::Event => {
            format!("{}{header_deps}", include_str!("../msg/msg/GraspEvent.msg"))
        }
        BagTopic::Label => "string data\n".to_string(),
        BagTopic::Posterior => {
            format!("{}{header_deps}", include_str!("../msg/msg/ClassPosterior.msg"))
        }
        BagTopic::Decision => {
            format!("{}{header_deps}", include_str!("../msg/msg/GraspDecision.msg"))
        }
        BagTopic::LabelRequest => {
            format!("{}{header_deps}", include_str!("../msg/msg/LabelRequest.msg"))
        }
    }
}

/// A rosbag2 MCAP file being written in memory: one channel per topic given, each with its
/// complete `ros2msg` schema.
pub struct BagWriter {
    w: mcap::Writer<Cursor<Vec<u8>>>,
    channels: BTreeMap<BagTopic, u16>,
    sequence: u32,
}

impl BagWriter {
    /// A file with channels for `topics`.
    pub fn new(topics: &[BagTopic]) -> Result<Self, BagError> {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .library("stork")
            .create(Cursor::new(Vec::new()))?;
        let mut channels = BTreeMap::new();
        for &topic in topics {
            let schema =
                w.add_schema(&topic.type_name(), "ros2msg", definition(topic).as_bytes())?;
            let meta = BTreeMap::new();
            channels.insert(topic, w.add_channel(schema, &topic.name(), "cdr", &meta)?);
        }
        Ok(Self {
            w,
            channels,
            sequence: 0,
        })
    }

    /// Writes a CDR payload on `topic` at `log_time` (nanoseconds since the epoch); refused if
    /// `topic` is not one of the writer's.
    pub fn put(&mut self, topic: BagTopic, log_time: u64, data: &[u8]) -> Result<(), BagError> {
        let channel_id = *self
            .channels
            .get(&topic)
            .ok_or_else(|| BagError::NoChannel(topic.name()))?;
        self.sequence += 1;
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time,
                publish_time: log_time,
            },
            data,
        )?;
        Ok(())
    }

    /// Writes `message` on its topic at `log_time`.
    pub fn put_message(&mut self, log_time: u64, message: &BagMessage) -> Result<(), BagError> {
        let (topic, data) = match message {
            BagMessage::Joint(m) => (BagTopic::Joint, encode_cdr("JointState", m)?),
            BagMessage::Tactile(m) => (BagTopic::Tactile, encode_cdr("TactileState", m)?),
            BagMessage::Event(m) => (BagTopic::Event, encode_cdr("GraspEvent", m)?),
            BagMessage::Label(m) => (BagTopic::Label, encode_cdr("String", m)?),
        };
        self.put(topic, log_time, &data)
    }

    /// Writes a posterior at `log_time`.
    pub fn put_posterior(&mut self, log_time: u64, m: &ClassPosterior) -> Result<(), BagError> {
        let data = encode_cdr("ClassPosterior", m)?;
        self.put(BagTopic::Posterior, log_time, &data)
    }

    /// Writes a decision at `log_time`.
    pub fn put_decision(&mut self, log_time: u64, m: &GraspDecision) -> Result<(), BagError> {
        let data = encode_cdr("GraspDecision", m)?;
        self.put(BagTopic::Decision, log_time, &data)
    }

    /// Writes a label request at `log_time`.
    pub fn put_label_request(&mut self, log_time: u64, m: &LabelRequest) -> Result<(), BagError> {
        let data = encode_cdr("LabelRequest", m)?;
        self.put(BagTopic::LabelRequest, log_time, &data)
    }

    /// Closes the file and returns its bytes.
    pub fn finish(mut self) -> Result<Vec<u8>, BagError> {
        self.w.finish()?;
        Ok(self.w.into_inner().into_inner())
    }
}

/// CDR payload of a message (encapsulation header, then the little-endian body).
pub fn encode_cdr<T: Serialize>(ty: &'static str, msg: &T) -> Result<Vec<u8>, BagError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(msg).map_err(|e| BagError::Encode {
        ty,
        reason: e.to_string(),
    })?;
    Ok([&CDR_LE[..], &body].concat())
}

/// Decodes a CDR payload (little-endian encapsulation only).
pub fn decode_cdr<T: DeserializeOwned>(data: &[u8]) -> Result<T, String> {
    match data.get(..4) {
        Some(h) if h == CDR_LE => {}
        Some(h) => return Err(format!("encapsulation {h:02x?} is not CDR little-endian")),
        None => return Err("shorter than the encapsulation header".into()),
    }
    cdr_encoding::from_bytes::<T, LittleEndian>(&data[4..])
        .map(|(v, _)| v)
        .map_err(|e| e.to_string())
}

fn header(t: f64) -> Header {
    Header {
        stamp: Time::from_secs_f64(t),
        frame_id: "r_hand".into(),
    }
}

/// Writes grasps as a rosbag2 MCAP file, in the given order, named as `hand` names its joints
/// and patches (the slices in its layout: [`crate::dataset::Dataset::for_hand`]).
pub fn write_grasp_bag(grasps: &[&Grasp], hand: &HandProfile) -> Result<Vec<u8>, BagError> {
    let mut w = BagWriter::new(&BagTopic::INPUTS)?;
    let put = |w: &mut BagWriter, topic: BagTopic, t: f64, data: Vec<u8>| {
        w.put(topic, (t * 1e9).round() as u64, &data)
    };
    let mut t = START_TIME;
    for (k, g) in grasps.iter().enumerate() {
        let id = k as u64 + 1;
        let event = |t: f64, event: u8| GraspEvent {
            header: header(t),
            event,
            grasp_id: id,
        };
        put(
            &mut w,
            BagTopic::Event,
            t,
            encode_cdr("GraspEvent", &event(t, GraspEvent::START))?,
        )?;
        for s in &g.slices {
            t += SLICE_PERIOD;
            hand.check_slice(s).map_err(|e| {
                BagError::Layout(format!("a slice of grasp {} {}: {e}", g.class, g.trial))
            })?;
            let joints = JointState {
                header: header(t),
                name: hand.joints().to_vec(),
                position: s.encoders.clone(),
                ..Default::default()
            };
            let tactile = TactileState {
                header: header(t),
                sensors: hand
                    .patches()
                    .iter()
                    .map(|p| &p.name)
                    .zip(&s.taxels)
                    .map(|(n, v)| ChannelFloat32 {
                        name: n.to_string(),
                        values: v.iter().map(|&x| x as f32).collect(),
                    })
                    .collect(),
            };
            put(
                &mut w,
                BagTopic::Joint,
                t - 0.005,
                encode_cdr("JointState", &joints)?,
            )?;
            put(
                &mut w,
                BagTopic::Tactile,
                t,
                encode_cdr("TactileState", &tactile)?,
            )?;
        }
        t += SLICE_PERIOD;
        put(
            &mut w,
            BagTopic::Event,
            t,
            encode_cdr("GraspEvent", &event(t, GraspEvent::END))?,
        )?;
        let label = StringMsg {
            data: g.class.clone(),
        };
        put(
            &mut w,
            BagTopic::Label,
            t + 0.05,
            encode_cdr("String", &label)?,
        )?;
        t += GRASP_GAP;
    }
    w.finish()
}

/// Reads a bag's messages on the four topics, in log-time order (other topics are skipped).
pub fn read_bag(bytes: &[u8]) -> Result<Vec<Stamped>, BagError> {
    let mut out = Vec::new();
    for (index, m) in mcap::MessageStream::new(bytes)?.enumerate() {
        let m = m?;
        let topic = m.channel.topic.as_str();
        let Some(which) = BagTopic::of(topic) else {
            continue;
        };
        let fail = |ty: &'static str, reason: String| BagError::Payload {
            index,
            topic: topic.to_string(),
            ty,
            reason,
        };
        let message = match which {
            BagTopic::Joint => {
                BagMessage::Joint(decode_cdr(&m.data).map_err(|e| fail("JointState", e))?)
            }
            BagTopic::Tactile => {
                BagMessage::Tactile(decode_cdr(&m.data).map_err(|e| fail("TactileState", e))?)
            }
            BagTopic::Event => {
                BagMessage::Event(decode_cdr(&m.data).map_err(|e| fail("GraspEvent", e))?)
            }
            BagTopic::Label => {
                BagMessage::Label(decode_cdr(&m.data).map_err(|e| fail("String", e))?)
            }
            // A recording's outputs are not inputs (`of` finds inputs only).
            BagTopic::Posterior | BagTopic::Decision | BagTopic::LabelRequest => continue,
        };
        out.push(Stamped {
            log_time: m.log_time,
            message,
        });
    }
    out.sort_by_key(|s| s.log_time);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tactile::RawSlice;

    fn grasp(class: &str, n: usize) -> Grasp {
        Grasp {
            class: class.into(),
            trial: 1,
            slices: (0..n)
                .map(|k| RawSlice {
                    encoders: vec![k as f64 + 0.5; 9],
                    taxels: vec![vec![240.0 - k as f64; 12]; 5],
                })
                .collect(),
        }
    }

    #[test]
    fn written_bags_read_back_exactly() {
        let (a, b) = (grasp("book", 3), grasp("blue bear", 2));
        let icub = crate::tactile::HandProfile::icub(crate::tactile::TaxelConvention::DATASET);
        let bytes = write_grasp_bag(&[&a, &b], &icub).unwrap();
        let msgs = read_bag(&bytes).unwrap();
        // Per grasp: START, 2 per slice, END, label.
        assert_eq!(msgs.len(), (3 + 3 * 2) + (3 + 2 * 2));
        let kinds: Vec<&str> = msgs[..9]
            .iter()
            .map(|m| match &m.message {
                BagMessage::Event(e) if e.event == GraspEvent::START => "start",
                BagMessage::Event(_) => "end",
                BagMessage::Joint(_) => "joint",
                BagMessage::Tactile(_) => "tactile",
                BagMessage::Label(_) => "label",
            })
            .collect();
        assert_eq!(
            kinds,
            ["start", "joint", "tactile", "joint", "tactile", "joint", "tactile", "end", "label"]
        );
        let BagMessage::Tactile(t) = &msgs[4].message else {
            panic!()
        };
        assert_eq!(t.sensors.len(), 5);
        assert_eq!(t.sensors[2].values, vec![239.0f32; 12]);
        let BagMessage::Joint(j) = &msgs[3].message else {
            panic!()
        };
        assert_eq!(j.position, vec![1.5; 9]);
        assert_eq!(j.name[8], "r_pinky");
        let BagMessage::Label(l) = &msgs[15].message else {
            panic!()
        };
        assert_eq!(l.data, "blue bear");
        assert!(msgs.windows(2).all(|w| w[0].log_time <= w[1].log_time));
    }

    #[test]
    fn cdr_layout_is_what_ros_expects() {
        // std_msgs/String "ab": encapsulation, uint32 length 3 (with NUL), "ab\0".
        let b = encode_cdr("String", &StringMsg { data: "ab".into() }).unwrap();
        assert_eq!(b, [0, 1, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
        assert_eq!(decode_cdr::<StringMsg>(&b).unwrap().data, "ab");
        assert!(decode_cdr::<StringMsg>(&b[..2]).is_err());
        assert!(decode_cdr::<StringMsg>(&[0, 0, 0, 0, 3, 0, 0, 0]).is_err());
        assert!(read_bag(b"not an mcap file").is_err());
    }
}
