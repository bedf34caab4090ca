//! The log filter of every command: `--ros-args --log-level` (as rcl takes it) wins over
//! `RUST_LOG`, which wins over the default (warnings and errors). Messages of the ROS client
//! library and of RustDDS that say nothing wrong are left out whatever the filter
//! ([`QUIET`], [`harmless`]).

use stork::node::ros_args::log_filter;

/// Warnings and errors, and not RustDDS's per-datagram send failures.
const DEFAULT: &str = "warn,rustdds::network::udp_sender=error";

/// Kept at error level: ros2-client warns when `ROS_DISTRO` is unset (stork runs without a ROS
/// install and is built for Kilted; a mismatched distribution is still an error), and for every
/// service request that lacks the related sample identity, which ros2-client's own clients never
/// send and which its server replaces by the request's identity, as ROS 2 does.
const QUIET: &str = "ros2_client::distributions=error,ros2_client::service::wrappers=error";

/// The filter for these command-line arguments and `RUST_LOG`.
fn filter(args: &[String], rust_log: Option<String>) -> String {
    let ros = args
        .iter()
        .position(|a| a == "--ros-args")
        .map_or(&[][..], |i| &args[i..]);
    // A malformed --log-level is refused, naming it, where the ROS arguments are applied.
    let base = log_filter(ros)
        .ok()
        .flatten()
        .or(rust_log.filter(|s| !s.trim().is_empty()))
        .unwrap_or_else(|| DEFAULT.to_string());
    format!("{base},{QUIET}")
}

/// Whether a record is RustDDS reporting the two types of `/clock` in one participant as
/// inconsistent: ros2-client's node reads `/clock` typed `builtin_interfaces/Time` for its own
/// simulated time, while the node reads it typed `rosgraph_msgs/Clock`, the type publishers of
/// `/clock` give it (and the only one they match). Both are one `Time` on the wire.
fn harmless(r: &log::Record<'_>) -> bool {
    if r.level() != log::Level::Error || r.target() != "rustdds::discovery::discovery_db" {
        return false;
    }
    let msg = r.args().to_string();
    msg.starts_with("Inconsistent topic update")
        && msg.contains("rosgraph_msgs::msg::dds_::Clock_")
        && msg.contains("builtin_interfaces::msg::dds_::Time_")
}

/// The logger: `env_logger` without the [`harmless`] records.
struct Logger(env_logger::Logger);

impl log::Log for Logger {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        self.0.enabled(m)
    }

    fn log(&self, r: &log::Record<'_>) {
        if self.0.matches(r) && !harmless(r) {
            self.0.log(r);
        }
    }

    fn flush(&self) {
        self.0.flush();
    }
}

/// Starts the logger.
pub fn init() {
    let args: Vec<String> = std::env::args().collect();
    let inner = env_logger::Builder::new()
        .parse_filters(&filter(&args, std::env::var("RUST_LOG").ok()))
        .build();
    log::set_max_level(inner.filter());
    // Only fails when a logger is set already, and none is before this.
    let _ = log::set_boxed_logger(Box::new(Logger(inner)));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &str) -> Vec<String> {
        a.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn log_level_wins_over_rust_log_which_wins_over_the_default() {
        let f = filter(&args("stork node"), None);
        assert_eq!(f, format!("{DEFAULT},{QUIET}"));
        let f = filter(&args("stork node"), Some("info".into()));
        assert_eq!(f, format!("info,{QUIET}"));
        let f = filter(
            &args("stork node --ros-args --log-level debug"),
            Some("info".into()),
        );
        assert_eq!(f, format!("debug,{QUIET}"));
        let f = filter(&args("stork node --ros-args --log-level stork:=info"), None);
        assert!(f.starts_with("warn,stork=info,"), "{f}");
    }

    #[test]
    fn only_the_two_clock_types_are_left_out() {
        let record = |target: &str, level, msg: std::fmt::Arguments<'_>| {
            harmless(
                &log::Record::builder()
                    .target(target)
                    .level(level)
                    .args(msg)
                    .build(),
            )
        };
        let t = "rustdds::discovery::discovery_db";
        let clock = "Inconsistent topic update from GUID: type was: \"rosgraph_msgs::msg::dds_::Clock_\" new type: \"builtin_interfaces::msg::dds_::Time_\"";
        assert!(record(t, log::Level::Error, format_args!("{clock}")));
        let other = "Inconsistent topic update from GUID: type was: \"a::msg::dds_::B_\" new type: \"builtin_interfaces::msg::dds_::Time_\"";
        assert!(!record(t, log::Level::Error, format_args!("{other}")));
        assert!(!record(
            "rustdds::other",
            log::Level::Error,
            format_args!("{clock}")
        ));
    }
}
