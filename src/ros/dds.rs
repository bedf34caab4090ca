//! The DDS side of the node's interface: QoS profiles for the [`Qos`](crate::interface::Qos) of each
//! topic, entity constructors for the typed [`Topic`](crate::interface::Topic) and
//! [`Service`](crate::interface::Service) constants, the ROS domain, and DDS Security (an SROS2 enclave,
//! with the `security` cargo feature).

use crate::config::SensorQos;
use crate::interface::msg::RosType;
use crate::interface::{Qos, Service, Topic, SERVICE_QUEUE, TOPIC_QUEUE};
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, ContextOptions, MessageTypeName, Name, Node, QosProfile, ServiceMapping,
    ServiceTypeName,
};
use serde::{de::DeserializeOwned, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A ROS 2 operation that failed.
#[derive(Debug, Error)]
pub enum RosError {
    /// A name that ROS does not accept.
    #[error("invalid ROS name {name}: {reason}")]
    Name {
        /// The name.
        name: String,
        /// Why.
        reason: String,
    },
    /// A DDS entity or operation failed.
    #[error("cannot {what}")]
    Dds {
        /// What was attempted.
        what: String,
        /// The middleware's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// `ROS_DOMAIN_ID` is not a domain.
    #[error("ROS_DOMAIN_ID must be 0-232, got {0:?}")]
    Domain(String),
    /// The security settings cannot be used.
    #[error("{0}")]
    Security(String),
}

/// Wraps a middleware error with what was attempted.
pub fn dds<E: std::error::Error + Send + Sync + 'static>(
    what: impl Into<String>,
) -> impl FnOnce(E) -> RosError {
    let what = what.into();
    move |e| RosError::Dds {
        what,
        source: Box::new(e),
    }
}

/// QoS of services: reliable, keep last [`SERVICE_QUEUE`].
pub fn qos_service() -> QosProfile {
    qos_reliable().history(History::KeepLast {
        depth: SERVICE_QUEUE,
    })
}

/// Reliable, volatile, keep last [`TOPIC_QUEUE`].
pub fn qos_reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: TOPIC_QUEUE })
}

/// The profile of a topic's [`Qos`], the sensor topics as `sensor` says.
pub fn qos(kind: Qos, sensor: SensorQos) -> QosProfile {
    match (kind, sensor) {
        (Qos::Sensor, SensorQos::BestEffort) => QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: TOPIC_QUEUE }),
        (Qos::Sensor, SensorQos::Reliable) | (Qos::Reliable, _) => qos_reliable(),
        (Qos::Latest, _) => QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 }),
        (Qos::Durable, _) => qos_durable(crate::config::fleet::DEFAULT_HISTORY_DEPTH),
    }
}

/// Reliable, transient local, keep last `depth`: a writer keeps its last `depth` samples for
/// readers that match later, and a reader asks every writer for what it keeps.
pub fn qos_durable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth })
}

/// A name under the namespace, as ROS 2 takes it.
pub fn name(ns: &str, rel: &str) -> Result<Name, RosError> {
    let full = crate::interface::full_name(ns, rel);
    let (base_ns, base) = full.rsplit_once('/').expect("has a slash");
    let base_ns = if base_ns.is_empty() { "/" } else { base_ns };
    Name::new(base_ns, base).map_err(|e| RosError::Name {
        name: full.clone(),
        reason: e.to_string(),
    })
}

/// The DDS topic of `t` under `ns` (its type named `as_type`, package and name, when given).
macro_rules! dds_topic {
    ($node:expr, $ns:expr, $t:expr, $qos:expr) => {
        dds_topic!($node, $ns, $t, $qos, None::<(&str, &str)>)
    };
    ($node:expr, $ns:expr, $t:expr, $qos:expr, $as_type:expr) => {{
        let (package, ty) = match $as_type {
            Some((p, n)) => (p.to_string(), n.to_string()),
            None => $t.type_parts(),
        };
        $node
            .create_topic(
                &name($ns, $t.name)?,
                MessageTypeName::new(&package, &ty),
                $qos,
            )
            .map_err(dds(format!("create the topic {}", $t.name)))?
    }};
}

/// A subscription to `t` under `ns`, with the QoS profile `qos`.
pub fn subscribe<M: 'static + DeserializeOwned + RosType>(
    node: &mut Node,
    ns: &str,
    t: &Topic<M>,
    qos: &QosProfile,
) -> Result<ros2_client::Subscription<M>, RosError> {
    let topic = dds_topic!(node, ns, t, qos);
    node.create_subscription::<M>(&topic, None)
        .map_err(dds(format!("subscribe to {}", t.name)))
}

/// A subscription to `t` under `ns` whose type is named `as_type` (package, name) instead of
/// the mirror's own: the same layout under another interface's name.
pub fn subscribe_as<M: 'static + DeserializeOwned + RosType>(
    node: &mut Node,
    ns: &str,
    t: &Topic<M>,
    qos: &QosProfile,
    as_type: (&str, &str),
) -> Result<ros2_client::Subscription<M>, RosError> {
    let topic = dds_topic!(node, ns, t, qos, Some(as_type));
    node.create_subscription::<M>(&topic, None)
        .map_err(dds(format!("subscribe to {}", t.name)))
}

/// A publisher on `t` under `ns`, with the QoS profile `qos`.
pub fn publisher<M: Serialize + RosType>(
    node: &mut Node,
    ns: &str,
    t: &Topic<M>,
    qos: &QosProfile,
) -> Result<ros2_client::Publisher<M>, RosError> {
    let topic = dds_topic!(node, ns, t, qos);
    node.create_publisher::<M>(&topic, None)
        .map_err(dds(format!("publish on {}", t.name)))
}

fn service_type<Req: RosType, Resp>(s: &Service<Req, Resp>) -> ServiceTypeName {
    let (package, ty) = s.type_parts();
    ServiceTypeName::new(&package, &ty)
}

/// A server of `s` under `ns`.
pub fn server<Req, Resp>(
    node: &mut Node,
    ns: &str,
    s: &Service<Req, Resp>,
) -> Result<ros2_client::Server<Req, Resp>, RosError>
where
    Req: ros2_client::Message + Clone + RosType + 'static,
    Resp: ros2_client::Message + 'static,
{
    node.create_server::<Req, Resp>(
        ServiceMapping::Enhanced,
        &name(ns, s.name)?,
        &service_type(s),
        qos_service(),
        qos_service(),
    )
    .map_err(dds(format!("serve {}", s.name)))
}

/// A client of `s` under `ns`.
pub fn client<Req, Resp>(
    node: &mut Node,
    ns: &str,
    s: &Service<Req, Resp>,
) -> Result<ros2_client::Client<Req, Resp>, RosError>
where
    Req: ros2_client::Message + Clone + RosType + 'static,
    Resp: ros2_client::Message + 'static,
{
    node.create_client::<Req, Resp>(
        ServiceMapping::Enhanced,
        &name(ns, s.name)?,
        &service_type(s),
        qos_service(),
        qos_service(),
    )
    .map_err(dds(format!("call {}", s.name)))
}

/// `ROS_DOMAIN_ID` (0 when unset or empty).
pub fn domain_id() -> Result<u16, RosError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => s
            .trim()
            .parse()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or(RosError::Domain(s)),
        _ => Ok(0),
    }
}

/// The files an SROS2 enclave holds, as ros2-client and RustDDS read them.
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// The enclave to use, from `enclave` (`--security-enclave`) or the ROS security variables
/// read by `env`; `None` runs without DDS Security. Every file of the enclave must be present,
/// except that with variables and a strategy other than `Enforce` a missing enclave runs
/// unsecured with a warning, as ROS does.
pub fn resolve_enclave(
    enclave: Option<&Path>,
    env: impl Fn(&str) -> Option<String>,
) -> Result<Option<PathBuf>, RosError> {
    let (dir, enforce) = match enclave {
        Some(d) => (d.to_path_buf(), true),
        None => {
            if !env("ROS_SECURITY_ENABLE").is_some_and(|v| v.trim().eq_ignore_ascii_case("true")) {
                return Ok(None);
            }
            let enforce = env("ROS_SECURITY_STRATEGY")
                .is_some_and(|v| v.trim().eq_ignore_ascii_case("enforce"));
            let Some(keystore) = env("ROS_SECURITY_KEYSTORE").filter(|k| !k.is_empty()) else {
                if enforce {
                    return Err(RosError::Security(
                        "ROS_SECURITY_ENABLE=true and ROS_SECURITY_STRATEGY=Enforce need ROS_SECURITY_KEYSTORE".into(),
                    ));
                }
                log::warn!("ROS_SECURITY_ENABLE=true without ROS_SECURITY_KEYSTORE: running without DDS Security");
                return Ok(None);
            };
            let enclave = env("ROS_SECURITY_ENCLAVE_OVERRIDE").unwrap_or_else(|| "/".into());
            let dir = Path::new(&keystore)
                .join("enclaves")
                .join(enclave.trim_start_matches('/'));
            (dir, enforce)
        }
    };
    let missing: Vec<&str> = ENCLAVE_FILES
        .iter()
        .copied()
        .filter(|f| !dir.join(f).is_file())
        .collect();
    if missing.is_empty() {
        return Ok(Some(dir));
    }
    let what = format!(
        "the security enclave {} lacks {}",
        dir.display(),
        missing.join(", ")
    );
    if enforce {
        return Err(RosError::Security(what));
    }
    log::warn!("{what}: running without DDS Security (ROS_SECURITY_STRATEGY is not Enforce)");
    Ok(None)
}

/// A ROS context on `ROS_DOMAIN_ID`, secured by `enclave` if one is given.
pub fn context(enclave: Option<&Path>) -> Result<(Context, u16), RosError> {
    let domain = domain_id()?;
    let options = ContextOptions::new().domain_id(domain);
    let Some(dir) = enclave else {
        let context = Context::with_options(options).map_err(dds("start a DDS participant"))?;
        return Ok((context, domain));
    };
    #[cfg(feature = "security")]
    {
        // SROS2 keys are not encrypted (RustDDS cannot read encrypted identity keys).
        let options = options.enable_security(dir, String::new());
        let context = Context::with_options(options).map_err(dds(format!(
            "start a secured DDS participant with the enclave {}",
            dir.display()
        )))?;
        Ok((context, domain))
    }
    #[cfg(not(feature = "security"))]
    Err(RosError::Security(format!(
        "DDS Security (enclave {}) needs a stork built with `cargo build --release --features security`; this one was built without it",
        dir.display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// A fresh empty directory for one test.
    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("stork-ros-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn enclave_dir(files: &[&str]) -> PathBuf {
        let d = temp_dir("enclave");
        for f in files {
            std::fs::write(d.join(f), "x").unwrap();
        }
        d
    }

    fn env_of(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn names_under_a_namespace() {
        assert_eq!(name("", "stork/label").unwrap().to_string(), "/stork/label");
        assert_eq!(
            name("/right_hand", "joint_states").unwrap().to_string(),
            "/right_hand/joint_states"
        );
    }

    #[test]
    fn no_flag_and_no_variables_run_unsecured() {
        let r = resolve_enclave(None, env_of(&[])).unwrap();
        assert_eq!(r, None);
    }

    #[test]
    fn flag_needs_every_file_and_names_the_missing() {
        let d = enclave_dir(&ENCLAVE_FILES[..4]);
        let args = Some(d.as_path());
        let e = resolve_enclave(args, env_of(&[])).unwrap_err().to_string();
        assert!(e.contains("governance.p7s, permissions.p7s"), "{e}");
        assert!(!e.contains("cert.pem,"), "{e}");
        for f in &ENCLAVE_FILES[4..] {
            std::fs::write(d.join(f), "x").unwrap();
        }
        assert_eq!(resolve_enclave(args, env_of(&[])).unwrap(), Some(d.clone()));
    }

    #[test]
    fn variables_find_the_enclave_in_the_keystore() {
        let ks = temp_dir("keystore");
        let dir = ks.join("enclaves/stork");
        std::fs::create_dir_all(&dir).unwrap();
        for f in ENCLAVE_FILES {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        let keystore = ks.to_str().unwrap();
        let env = env_of(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", keystore),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/stork"),
        ]);
        let r = resolve_enclave(None, env).unwrap();
        assert_eq!(r, Some(dir));
    }

    #[test]
    fn enforce_refuses_a_missing_enclave_permissive_runs_unsecured() {
        let ks = temp_dir("empty-keystore");
        let keystore = ks.to_str().unwrap();
        let base = [
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", keystore),
        ];
        let permissive = env_of(&base);
        assert_eq!(resolve_enclave(None, permissive).unwrap(), None);
        let mut enforce = base.to_vec();
        enforce.push(("ROS_SECURITY_STRATEGY", "Enforce"));
        let e = resolve_enclave(None, env_of(&enforce))
            .unwrap_err()
            .to_string();
        assert!(e.contains("lacks identity_ca.cert.pem"), "{e}");
        let no_keystore = env_of(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
        ]);
        let e = resolve_enclave(None, no_keystore).unwrap_err().to_string();
        assert!(e.contains("ROS_SECURITY_KEYSTORE"), "{e}");
    }
}
