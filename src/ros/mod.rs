//! The DDS side of the node: QoS profiles, entity constructors and DDS Security ([`dds`]), the
//! event loop of `stork node`, which translates DDS samples to and from the node's core
//! ([`event_loop`]), the lifecycle services of a managed node ([`lifecycle`]), the classify
//! action's server ([`action`]), and the Rust clients of the node's services and topics
//! ([`client`]).
//!
//! The names and types it speaks are [`crate::interface`]'s.

/// Logs to stderr (the `log` crate) and, at or above the node's `/rosout` level, to `/rosout`.
macro_rules! say {
    ($shell:expr, $level:ident, $($arg:tt)+) => {{
        let level = ros2_client::ros2::LogLevel::$level;
        let rust = match level {
            ros2_client::ros2::LogLevel::Fatal | ros2_client::ros2::LogLevel::Error => log::Level::Error,
            ros2_client::ros2::LogLevel::Warn => log::Level::Warn,
            ros2_client::ros2::LogLevel::Info => log::Level::Info,
            ros2_client::ros2::LogLevel::Debug => log::Level::Debug,
        };
        let to_rosout = rust <= $shell.rosout;
        if to_rosout || log::log_enabled!(rust) {
            let msg = format!($($arg)+);
            log::log!(rust, "{msg}");
            if to_rosout {
                ros2_client::rosout!(*$shell.node, level, "{}", msg);
            }
        }
    }};
}

pub mod action;
pub mod client;
pub mod dds;
pub mod event_loop;
pub mod fleet;
pub mod lifecycle;
mod params;
mod shell;
