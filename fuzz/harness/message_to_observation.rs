//! Fuzz body: ROS 2 message structs (the `stork::interface::msg` mirrors) built by `arbitrary`
//! (NaN and infinite values, wrong lengths, odd names, arbitrary stamps and event codes) and fed
//! to a [`Pipeline`] with two small experts, as the node does: joint states, tactile states
//! (paired with joint states, turned into observations by `stork::tactile`, classified), grasp
//! events, labels (the trained expert saved and loaded as a model file), forgetting and
//! reconfiguration.

use arbitrary::{Arbitrary, Unstructured};
use std::sync::OnceLock;
use stork::classifier::{ExpertRegistry, StorkTc};
use stork::config::Config;
use stork::interface::msg::{ChannelFloat32, GraspEvent, Header, JointState, TactileState, Time};
use stork::model_file::{decode, encode};
use stork::pipeline::{Output, Pipeline};
use stork::tactile::{
    HandLayout, Observation, ICUB_FINGERS as FINGER_NAMES, ICUB_JOINTS as ICUB_RIGHT_HAND_JOINTS,
    ICUB_TAXELS as TAXELS_PER_FINGER,
};

/// Operations per input at most (keeps every run short).
const MAX_OPS: usize = 256;
/// Labels the harness teaches (and some it does not).
const LABELS: [&str; 4] = ["alpha", "beta", "gamma", ""];

/// Settings that change how messages are read.
#[derive(Arbitrary, Debug, Default)]
struct Setup {
    auto_grasp: bool,
    differenced: bool,
    compensated: bool,
    normalised: bool,
    calibrated: bool,
    tolerance: u8,
    early_steps: u8,
}

impl Setup {
    fn config(&self) -> Config {
        let convention = if self.compensated {
            "compensated"
        } else {
            "inverted"
        };
        let normalisation = if self.normalised {
            "{encoder_range: [0, 90], pressure_range: [0, 255]}"
        } else {
            "null"
        };
        let yaml = format!(
            "features: {{taxel_convention: {convention}, differenced: {}, normalisation: {normalisation}}}\n\
             expert: {{capacity: 8, tau: 2}}\n\
             decision: {{max_grasp_steps: 40, calibrated_variance: {}, early_decision_steps: {}}}\n\
             node: {{sync_tolerance: {}, finished_grasps_kept: 3, auto_grasp: {{enabled: {}}}}}\n",
            self.differenced,
            self.calibrated,
            1 + self.early_steps % 4,
            [0.0, 0.05, 1.0, 1e9][usize::from(self.tolerance % 4)],
            self.auto_grasp,
        );
        Config::from_yaml(&yaml).expect("the harness's configuration is valid")
    }
}

/// A number: usually a plausible reading, sometimes anything.
#[derive(Arbitrary, Debug, Clone, Copy)]
enum Value {
    Typical(u8),
    Special(u8),
    Any(f64),
}

const SPECIAL: [f64; 10] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    -f64::MAX,
    f64::MIN_POSITIVE,
    -0.0,
    1e300,
    5e-324,
    4e38,
];

impl Value {
    fn get(self) -> f64 {
        match self {
            Self::Typical(v) => f64::from(v),
            Self::Special(i) => SPECIAL[usize::from(i) % SPECIAL.len()],
            Self::Any(v) => v,
        }
    }
}

/// A stamp relative to the harness's clock, or any stamp at all.
#[derive(Arbitrary, Debug, Clone, Copy)]
enum Stamp {
    Next(u8),
    Same,
    Back(u16),
    Raw { sec: i32, nanosec: u32 },
}

/// Order of the configured names in a message.
#[derive(Arbitrary, Debug, Clone, Copy)]
enum Order {
    AsConfigured,
    Reversed,
    Rotated(u8),
}

impl Order {
    fn apply<T>(self, v: &mut [T]) {
        match self {
            Self::AsConfigured => {}
            Self::Reversed => v.reverse(),
            Self::Rotated(k) if !v.is_empty() => v.rotate_left(usize::from(k) % v.len()),
            Self::Rotated(_) => {}
        }
    }
}

/// A name: one of the configured ones, or any text.
#[derive(Arbitrary, Debug, Clone)]
enum Name {
    Configured(u8),
    Odd(String),
}

impl Name {
    fn get(&self, configured: &[&str]) -> String {
        match self {
            Self::Configured(i) => configured[usize::from(*i) % configured.len()].to_string(),
            Self::Odd(s) => s.clone(),
        }
    }
}

/// A `sensor_msgs/JointState`: the configured joints (maybe one dropped), then extra entries.
#[derive(Arbitrary, Debug)]
struct JointMsg {
    stamp: Stamp,
    order: Order,
    values: [Value; 9],
    drop: Option<u8>,
    extra: Vec<(Name, Value)>,
    extra_positions: Vec<Value>,
    velocity: Vec<Value>,
}

/// One fingertip's taxels: all equal, a gradient, or a list of any length.
#[derive(Arbitrary, Debug, Clone)]
enum Taxels {
    Uniform(Value),
    Gradient(u8, u8),
    Each(Vec<Value>),
}

impl Taxels {
    fn get(&self) -> Vec<f32> {
        match self {
            Self::Uniform(v) => vec![v.get() as f32; TAXELS_PER_FINGER],
            Self::Gradient(a, b) => (0..TAXELS_PER_FINGER)
                .map(|k| f32::from(*a) + f32::from(*b) * k as f32 / 16.0)
                .collect(),
            Self::Each(v) => v.iter().map(|x| x.get() as f32).collect(),
        }
    }
}

/// A `stork_msgs/TactileState`: the configured fingertips (maybe one dropped), then extras.
#[derive(Arbitrary, Debug)]
struct TactileMsg {
    stamp: Stamp,
    order: Order,
    fingers: [Taxels; 5],
    drop: Option<u8>,
    extra: Vec<(Name, Taxels)>,
}

/// A grasp id: 0 (the next free one / the current one), a small one, or any.
#[derive(Arbitrary, Debug, Clone, Copy)]
enum Id {
    Zero,
    Small(u8),
    Any(u64),
}

impl Id {
    fn get(self) -> u64 {
        match self {
            Self::Zero => 0,
            Self::Small(v) => u64::from(v % 8),
            Self::Any(v) => v,
        }
    }
}

/// A label: one of [`LABELS`] or any text.
#[derive(Arbitrary, Debug, Clone)]
enum Label {
    Known(u8),
    Any(String),
}

impl Label {
    fn get(&self) -> String {
        match self {
            Self::Known(i) => LABELS[usize::from(*i) % LABELS.len()].to_string(),
            Self::Any(s) => s.clone(),
        }
    }
}

/// One thing that happens to the node.
#[derive(Arbitrary, Debug)]
enum Op {
    Joint(JointMsg),
    Tactile(TactileMsg),
    /// A joint state then a tactile state at the same stamp (the common case).
    Step(JointMsg, TactileMsg),
    Event {
        code: u8,
        id: Id,
        stamp: Stamp,
    },
    Label {
        id: Id,
        label: Label,
    },
    Forget(Label),
    List,
    Reconfigure(Setup),
}

/// The harness's clock: stamps move from it.
struct Clock(f64);

impl Clock {
    fn header(&mut self, s: Stamp) -> Header {
        let stamp = match s {
            Stamp::Next(ms) => {
                self.0 += f64::from(ms) * 1e-3;
                Time::from_secs_f64(self.0)
            }
            Stamp::Same => Time::from_secs_f64(self.0),
            Stamp::Back(ms) => Time::from_secs_f64(self.0 - f64::from(ms) * 1e-3),
            Stamp::Raw { sec, nanosec } => Time { sec, nanosec },
        };
        Header {
            stamp,
            frame_id: "r_hand".into(),
        }
    }
}

fn joint_state(m: &JointMsg, header: Header) -> JointState {
    let mut entries: Vec<(String, f64)> = ICUB_RIGHT_HAND_JOINTS
        .iter()
        .zip(&m.values)
        .map(|(n, v)| (n.to_string(), v.get()))
        .collect();
    if let Some(i) = m.drop {
        entries.remove(usize::from(i) % entries.len());
    }
    m.order.apply(&mut entries);
    entries.extend(
        m.extra
            .iter()
            .map(|(n, v)| (n.get(&ICUB_RIGHT_HAND_JOINTS), v.get())),
    );
    let (name, mut position): (Vec<String>, Vec<f64>) = entries.into_iter().unzip();
    position.extend(m.extra_positions.iter().map(|v| v.get()));
    JointState {
        header,
        name,
        position,
        velocity: m.velocity.iter().map(|v| v.get()).collect(),
        effort: Vec::new(),
    }
}

fn tactile_state(m: &TactileMsg, header: Header) -> TactileState {
    let mut sensors: Vec<ChannelFloat32> = FINGER_NAMES
        .iter()
        .zip(&m.fingers)
        .map(|(n, t)| ChannelFloat32 {
            name: n.to_string(),
            values: t.get(),
        })
        .collect();
    if let Some(i) = m.drop {
        sensors.remove(usize::from(i) % sensors.len());
    }
    m.order.apply(&mut sensors);
    sensors.extend(m.extra.iter().map(|(n, t)| ChannelFloat32 {
        name: n.get(&FINGER_NAMES),
        values: t.get(),
    }));
    TactileState { header, sensors }
}

/// Two experts, each taught one synthetic grasp (built once; the registry, since a classifier
/// owns its worker threads).
fn experts() -> &'static ExpertRegistry {
    static REGISTRY: OnceLock<ExpertRegistry> = OnceLock::new();
    REGISTRY.get_or_init(|| {
        let cfg = Setup::default().config();
        let mut tc = StorkTc::new(cfg.expert().clone(), cfg.decision());
        for (c, label) in LABELS[..2].iter().enumerate() {
            tc.start_grasp().expect("no grasp is in progress");
            for t in 0..6 {
                let o: Observation = (0..34)
                    .map(|i| ((t * (c + 1) + i) as f64 * 0.3).sin() * 10.0)
                    .collect();
                tc.observe(&o).expect("a finite observation is classified");
            }
            let (_, record) = tc.end_grasp().expect("a grasp is in progress");
            tc.learn(label, &record).expect("the grasp is learnable");
        }
        tc.registry().clone()
    })
}

/// Checks what the pipeline published.
fn check_outputs(out: &[Output]) {
    for o in out {
        match o {
            Output::Posterior(p) => {
                assert_eq!(p.classes.len(), p.probabilities.len(), "{p:?}");
                assert_eq!(p.classes.len(), p.log_likelihoods.len(), "{p:?}");
                assert!(
                    p.probabilities.iter().all(|v| (0.0..=1.0).contains(v)),
                    "posterior {:?}",
                    p.probabilities
                );
                assert!((0.0..=1.0).contains(&p.new_probability), "{p:?}");
                let sum = p.probabilities.iter().sum::<f64>() + p.new_probability;
                assert!((sum - 1.0).abs() < 1e-9, "posterior sums to {sum}");
                assert!((0.0..=1.0).contains(&p.confidence), "{p:?}");
            }
            Output::Decision(d) => {
                assert!((0.0..=1.0).contains(&d.confidence), "{d:?}");
                assert!((0.0..=1.0).contains(&d.new_probability), "{d:?}");
                // An object not yet taught at least as probable as the label is novel, and a
                // novel grasp is passed.
                assert!(d.new_probability < d.confidence || d.novel, "{d:?}");
                assert!(!d.novel || d.passed, "{d:?}");
            }
            Output::LabelRequest(r) => {
                assert!(r.passed || r.novel, "{r:?}");
                assert!((0.0..=1.0).contains(&r.new_probability), "{r:?}");
            }
            Output::Refused(e) => assert!(!e.to_string().is_empty()),
            Output::Reanchored { from, to, .. } => assert!(to < from, "{from} -> {to}"),
        }
    }
}

/// Runs one input; panics only if the library breaks a rule it promises.
pub fn run(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let Ok(setup) = Setup::arbitrary(&mut u) else {
        return;
    };
    let cfg = setup.config();
    let tc = StorkTc::with_registry(experts().clone(), cfg.decision());
    let mut p = Pipeline::new(cfg.pipeline(), tc);
    let mut clock = Clock(1.0);
    let mut out = Vec::new();
    for _ in 0..MAX_OPS {
        let Ok(op) = Op::arbitrary(&mut u) else {
            break;
        };
        out.clear();
        let rejected = p.counters().rejected_total();
        let result = match &op {
            Op::Joint(m) => p.on_joint_state(&joint_state(m, clock.header(m.stamp)), &mut out),
            Op::Tactile(m) => p.on_tactile(&tactile_state(m, clock.header(m.stamp)), &mut out),
            Op::Step(j, t) => {
                let header = clock.header(j.stamp);
                let _ = p.on_joint_state(&joint_state(j, header.clone()), &mut out);
                p.on_tactile(&tactile_state(t, header), &mut out)
            }
            Op::Event { code, id, stamp } => {
                let msg = GraspEvent {
                    header: clock.header(*stamp),
                    event: *code % 3,
                    grasp_id: id.get(),
                };
                p.on_grasp_event(&msg, &mut out)
            }
            Op::Label { id, label } => {
                if let Ok(pending) = p.prepare_label(id.get(), &label.get()) {
                    // The node saves the expert before committing: it must load back.
                    let icub = HandLayout::icub();
                    let saved = encode(pending.expert(), &icub);
                    let loaded = decode(&saved, &icub).expect("a trained expert's file loads");
                    assert_eq!(loaded.to_bytes(), pending.expert().to_bytes());
                    p.commit_label(pending).expect("a prepared label commits");
                }
                Ok(())
            }
            Op::Forget(label) => {
                let _ = p.forget(&label.get());
                Ok(())
            }
            Op::List => {
                let l = p.list_classes();
                assert_eq!(l.classes.len(), l.grasps_learned.len());
                assert_eq!(l.classes.len(), l.basis_vectors.len());
                Ok(())
            }
            Op::Reconfigure(s) => {
                p.reconfigure(s.config().pipeline());
                Ok(())
            }
        };
        if let Err(e) = result {
            assert!(!e.to_string().is_empty());
            assert!(p.counters().rejected_total() > rejected, "{e} is counted");
        }
        check_outputs(&out);
        let c = p.counters();
        assert!(c.observations <= c.tactile, "{c:?}");
    }
}
