//! Helpers for the integration tests: locating the built binaries, unique iceoryx2 prefixes,
//! reading summary JSON files.
