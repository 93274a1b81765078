//! The I/O shells around the pure core: Zenoh on one side, the host's iceoryx2 services on the
//! other. Each keeps its ports on the thread that created them.

pub mod local;
pub mod zenoh;
