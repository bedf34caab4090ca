//! Two sites, each a Zenoh client of one router (no multicast scouting, TCP on loopback): site
//! A writes fleet records on `/stork_fleet/lab/records` through ros2-client's Zenoh backend,
//! site B reads them; each record read is decoded with stork's own check (`from_wire`) and
//! compared with what was written. Then a third site subscribes after the records were written,
//! to see whether the backend serves a late joiner.

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, QosProfile,
};
use std::time::Duration;
use stork::classifier::{ClassScore, GraspRecord};
use stork::fleet::{Change, FleetRecord, Stamp};
use stork::interface::fleet::FleetRecord as Wire;
use stork::node::fleet::{from_wire, random_id, to_wire};
use stork::tactile::HandLayout;
use zenoh::Wait;

const ROUTER: &str = "tcp/127.0.0.1:7447";
const RECORDS: usize = 50;

fn config(mode: &str) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", &format!("\"{mode}\"")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let key = if mode == "router" {
        "listen/endpoints"
    } else {
        "connect/endpoints"
    };
    c.insert_json5(key, &format!("[\"{ROUTER}\"]")).unwrap();
    c
}

fn site(name: &str) -> (Context, ros2_client::Node) {
    let ctx = Context::with_options(ContextOptions::new().zenoh_config(config("client"))).unwrap();
    let node = ctx
        .new_node(
            NodeName::new(&format!("/{name}"), "stork").unwrap(),
            NodeOptions::new(),
        )
        .unwrap();
    (ctx, node)
}

fn record(k: usize) -> FleetRecord {
    let observations = (0..15)
        .map(|t| {
            (0..34)
                .map(|j| (k * 100 + t * 34 + j) as f64 * 0.25)
                .collect()
        })
        .collect();
    FleetRecord {
        id: random_id(),
        origin: "/site_a/stork".into(),
        origin_grasp: k as u64 + 1,
        stamp: Stamp {
            physical_ns: 1_800_000_000_000_000_000 + k as u64,
            counter: 0,
        },
        change: Change::Teach {
            label: format!("class_{}", k % 5),
            grasp: GraspRecord {
                observations,
                scored_steps: 14,
                scores: vec![ClassScore {
                    class: "class_0".into(),
                    mean_log_likelihood: -3.5,
                    squared_errors: vec![0.5; 34],
                    checkpoints: vec![-1.0, -2.5],
                }],
            },
        },
    }
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let hand = HandLayout::icub();
    let _router = zenoh::open(config("router")).wait().unwrap();
    let qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1000 });
    let name = Name::new("/stork_fleet/lab", "records").unwrap();
    let ty = MessageTypeName::new("stork_msgs", "FleetRecord");
    let (_a, node_a) = site("site_a");
    let (_b, node_b) = site("site_b");
    let publisher = node_a
        .create_publisher::<Wire>(&node_a.create_topic(&name, ty.clone(), &qos), None)
        .unwrap();
    let sub_b = node_b
        .create_subscription::<Wire>(&node_b.create_topic(&name, ty.clone(), &qos), None)
        .unwrap();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let written: Vec<FleetRecord> = (0..RECORDS).map(record).collect();
    for r in &written {
        publisher.async_publish(to_wire(r, &hand)).await.unwrap();
    }
    let mut same = 0;
    for r in &written {
        match tokio::time::timeout(Duration::from_secs(5), sub_b.async_take()).await {
            Ok(Ok((m, _))) => same += usize::from(from_wire(&m, &hand).ok().as_ref() == Some(r)),
            _ => break,
        }
    }
    println!("{same} of {RECORDS} records crossed the router from site_a to site_b, each equal to the one written after stork's checks");
    let (_c, node_c) = site("site_c");
    let sub_c = node_c
        .create_subscription::<Wire>(&node_c.create_topic(&name, ty, &qos), None)
        .unwrap();
    tokio::time::sleep(Duration::from_secs(3)).await;
    let mut late = 0;
    while let Ok(Some(_)) = sub_c.try_take() {
        late += 1;
    }
    println!("a site that subscribed after they were written received {late} of them (transient local over this backend)");
    std::process::exit(if same == RECORDS { 0 } else { 1 });
}
