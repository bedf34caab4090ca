//! The DDS side of the node: QoS profiles, entity constructors and DDS Security ([`dds`]), the
//! event loop of `stork node`, which translates DDS samples to and from the node's core
//! ([`event_loop`]), the lifecycle services of a managed node ([`lifecycle`]), the classify
//! action's server ([`action`]), and the Rust clients of the node's services and topics
//! ([`client`]).
//!
//! The names and types it speaks are [`crate::interface`]'s.

pub mod action;
pub mod client;
pub mod dds;
pub mod event_loop;
pub mod lifecycle;
