//! (module owned by the splice issue)
