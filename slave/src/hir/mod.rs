//! (module owned by the hir issue)
