//! The two-host bridge (`hsc-link`): one process per host forwards the master <-> slave services
//! between the host's iceoryx2 services and Zenoh, so that master and slave run unchanged on two
//! machines. The station (operator side) listens; the vehicle connects.
//!
//! Pure core (no I/O, unit- and property-tested):
//! - [`wire`]: the versioned fixed little-endian frame encoding.
//! - [`clock`]: the bridge's time base (real, or synthetic for tests) and stamp arithmetic.
//! - [`sync`]: round trip and clock offset from echoed stamps (min-RTT filter, drift fit),
//!   windows, the echo cell.
//! - [`restamp`]: peer stamps onto the local clock, erring toward "older".
//! - [`downlink`], [`uplink`]: the receiving and sending state machines.
//! - [`message`]: the forwarded message types behind one trait.
//! - [`side`]: station / vehicle and the key expressions.
//! - [`config`]: the bridge's TOML configuration.
//! - [`zconfig`]: the Zenoh session configuration (QoS, links, mutual TLS, default-deny ACL).
//! - [`tls`]: checks of the key and certificate files; [`certs`]: making a CA and device
//!   certificates.
//!
//! Shells: [`shell::zenoh`] (session, publishers, subscribers, link identities),
//! [`shell::local`] (iceoryx2 services), [`bridge`] (threads, summary), [`probe`] (bare Zenoh
//! ping-pong for the benches). The link statistics message and the staleness policy are pure
//! and live in `shared::link_stats`, their iceoryx2 QoS and reader in `hsc_ipc::link_stats`.
//! [`hsc`] is the one place that names the project API this crate
//! uses.

pub mod bridge;
pub mod certs;
pub mod clock;
pub mod config;
pub mod downlink;
pub mod hsc;
pub mod message;
pub mod probe;
pub mod restamp;
pub mod shell;
pub mod side;
pub mod sync;
pub mod tls;
pub mod uplink;
pub mod wire;
pub mod zconfig;
