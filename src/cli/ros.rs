//! What the ROS 2 commands (`stork node`, `stork call`, `stork play`) share: names and QoS of
//! the node's topics and services, entity constructors, the ROS domain, and DDS Security
//! (an SROS2 enclave, with the `security` cargo feature).

use anyhow::{bail, Context as _, Result};
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, ContextOptions, MessageTypeName, Name, Node, QosProfile, ServiceMapping,
    ServiceTypeName,
};
use serde::{de::DeserializeOwned, Serialize};
use std::path::{Path, PathBuf};
use stork::config::SensorQos;

/// Services queue up to this many requests (a burst of calls is answered, not dropped).
const SERVICE_QUEUE: usize = 2000;

/// Messages a topic queues while the state task is busy (a label's training and fsync can take
/// tens of milliseconds; at 100 Hz this is a second of messages).
pub(crate) const TOPIC_QUEUE: usize = 100;

pub(crate) fn qos_service() -> QosProfile {
    qos_reliable().history(History::KeepLast {
        depth: SERVICE_QUEUE,
    })
}

pub(crate) fn qos_reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: TOPIC_QUEUE })
}

/// QoS of the sensor topics (`node.sensor_qos`).
pub(crate) fn qos_sensor(kind: SensorQos) -> QosProfile {
    match kind {
        SensorQos::BestEffort => QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: TOPIC_QUEUE }),
        SensorQos::Reliable => qos_reliable(),
    }
}

/// A node's namespace: the configured one, or `/` when it is empty.
pub(crate) fn node_namespace(ns: &str) -> &str {
    if ns.is_empty() {
        "/"
    } else {
        ns
    }
}

/// A topic or service name under the namespace.
pub(crate) fn name(ns: &str, rel: &str) -> Result<Name> {
    let full = format!("{}/{rel}", ns.trim_end_matches('/'));
    let (base_ns, base) = full.rsplit_once('/').expect("has a slash");
    let base_ns = if base_ns.is_empty() { "/" } else { base_ns };
    Name::new(base_ns, base).with_context(|| format!("invalid ROS name {full}"))
}

/// A subscription to `ns/topic` of type `ty` (package, name).
pub(crate) fn subscribe<M: 'static + DeserializeOwned>(
    node: &mut Node,
    ns: &str,
    topic: &str,
    ty: (&str, &str),
    qos: &QosProfile,
) -> Result<ros2_client::Subscription<M>> {
    let t = node.create_topic(&name(ns, topic)?, MessageTypeName::new(ty.0, ty.1), qos)?;
    node.create_subscription::<M>(&t, None)
        .with_context(|| format!("cannot subscribe to {topic}"))
}

/// A publisher on `ns/topic` of type `ty` (package, name).
pub(crate) fn publisher<M: Serialize>(
    node: &mut Node,
    ns: &str,
    topic: &str,
    ty: (&str, &str),
    qos: &QosProfile,
) -> Result<ros2_client::Publisher<M>> {
    let t = node.create_topic(&name(ns, topic)?, MessageTypeName::new(ty.0, ty.1), qos)?;
    node.create_publisher::<M>(&t, None)
        .with_context(|| format!("cannot publish on {topic}"))
}

/// A server of the `stork_msgs` service `ty` at `ns/service`.
pub(crate) fn server<Req, Resp>(
    node: &mut Node,
    ns: &str,
    service: &str,
    ty: &str,
) -> Result<ros2_client::Server<Req, Resp>>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    node.create_server::<Req, Resp>(
        ServiceMapping::Enhanced,
        &name(ns, service)?,
        &ServiceTypeName::new("stork_msgs", ty),
        qos_service(),
        qos_service(),
    )
    .with_context(|| format!("cannot serve {service}"))
}

/// A client of the `stork_msgs` service `ty` at `ns/service`.
pub(crate) fn client<Req, Resp>(
    node: &mut Node,
    ns: &str,
    service: &str,
    ty: &str,
) -> Result<ros2_client::Client<Req, Resp>>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    node.create_client::<Req, Resp>(
        ServiceMapping::Enhanced,
        &name(ns, service)?,
        &ServiceTypeName::new("stork_msgs", ty),
        qos_service(),
        qos_service(),
    )
    .with_context(|| format!("cannot call {service}"))
}

/// `ROS_DOMAIN_ID` (0 when unset or empty).
pub(crate) fn domain_id() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => s
            .trim()
            .parse()
            .ok()
            .filter(|d| *d <= 232)
            .with_context(|| format!("ROS_DOMAIN_ID must be 0-232, got {s:?}")),
        _ => Ok(0),
    }
}

/// DDS Security options shared by the ROS commands.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SecurityArgs {
    /// DDS Security: an SROS2 enclave directory (identity_ca.cert.pem, cert.pem, key.pem,
    /// permissions_ca.cert.pem, governance.p7s, permissions.p7s), e.g. one made by
    /// scripts/make_keystore.sh. Needs a stork built with `--features security`. Without it,
    /// ROS_SECURITY_ENABLE=true takes the enclave from ROS_SECURITY_KEYSTORE and
    /// ROS_SECURITY_ENCLAVE_OVERRIDE (ROS_SECURITY_STRATEGY=Enforce refuses to run unsecured).
    #[arg(long, value_name = "DIR", global = true)]
    pub security_enclave: Option<PathBuf>,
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

/// The enclave to use, from `--security-enclave` or the ROS security variables read by `env`;
/// `None` runs without DDS Security. Every file of the enclave must be present, except that
/// with variables and a strategy other than `Enforce` a missing enclave runs unsecured with a
/// warning, as ROS does.
pub(crate) fn resolve_enclave(
    args: &SecurityArgs,
    env: impl Fn(&str) -> Option<String>,
) -> Result<Option<PathBuf>> {
    let (dir, enforce) = match &args.security_enclave {
        Some(d) => (d.clone(), true),
        None => {
            if !env("ROS_SECURITY_ENABLE").is_some_and(|v| v.trim().eq_ignore_ascii_case("true")) {
                return Ok(None);
            }
            let enforce = env("ROS_SECURITY_STRATEGY")
                .is_some_and(|v| v.trim().eq_ignore_ascii_case("enforce"));
            let Some(keystore) = env("ROS_SECURITY_KEYSTORE").filter(|k| !k.is_empty()) else {
                if enforce {
                    bail!("ROS_SECURITY_ENABLE=true and ROS_SECURITY_STRATEGY=Enforce need ROS_SECURITY_KEYSTORE");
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
        bail!(what);
    }
    log::warn!("{what}: running without DDS Security (ROS_SECURITY_STRATEGY is not Enforce)");
    Ok(None)
}

/// A ROS context on `ROS_DOMAIN_ID`, secured by `enclave` if one is given.
pub(crate) fn context(enclave: Option<&Path>) -> Result<(Context, u16)> {
    let domain = domain_id()?;
    let options = ContextOptions::new().domain_id(domain);
    let Some(dir) = enclave else {
        return Ok((Context::with_options(options)?, domain));
    };
    #[cfg(feature = "security")]
    {
        // SROS2 keys are not encrypted (RustDDS cannot read encrypted identity keys).
        let options = options.enable_security(dir, String::new());
        let context = Context::with_options(options).with_context(|| {
            format!(
                "cannot start a secured DDS participant with the enclave {}",
                dir.display()
            )
        })?;
        Ok((context, domain))
    }
    #[cfg(not(feature = "security"))]
    bail!(
        "DDS Security (enclave {}) needs a stork built with `cargo build --release --features security`; this one was built without it",
        dir.display()
    )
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
        let r = resolve_enclave(&SecurityArgs::default(), env_of(&[])).unwrap();
        assert_eq!(r, None);
    }

    #[test]
    fn flag_needs_every_file_and_names_the_missing() {
        let d = enclave_dir(&ENCLAVE_FILES[..4]);
        let args = SecurityArgs {
            security_enclave: Some(d.clone()),
        };
        let e = resolve_enclave(&args, env_of(&[])).unwrap_err().to_string();
        assert!(e.contains("governance.p7s, permissions.p7s"), "{e}");
        assert!(!e.contains("cert.pem,"), "{e}");
        for f in &ENCLAVE_FILES[4..] {
            std::fs::write(d.join(f), "x").unwrap();
        }
        assert_eq!(resolve_enclave(&args, env_of(&[])).unwrap(), Some(d));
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
        let r = resolve_enclave(&SecurityArgs::default(), env).unwrap();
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
        assert_eq!(
            resolve_enclave(&SecurityArgs::default(), permissive).unwrap(),
            None
        );
        let mut enforce = base.to_vec();
        enforce.push(("ROS_SECURITY_STRATEGY", "Enforce"));
        let e = resolve_enclave(&SecurityArgs::default(), env_of(&enforce))
            .unwrap_err()
            .to_string();
        assert!(e.contains("lacks identity_ca.cert.pem"), "{e}");
        let no_keystore = env_of(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
        ]);
        let e = resolve_enclave(&SecurityArgs::default(), no_keystore)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ROS_SECURITY_KEYSTORE"), "{e}");
    }
}
