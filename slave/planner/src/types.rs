//! Plain data types shared by the planner's parts (OCP, corridor, hybrid A*, verifier) and by
//! the splicer: axis-aligned boxes (the full boundary state is `shared::state::FullState`).

/// An axis-aligned box, m. Used for the corridor of eq. 17: a disk centre must lie inside its box.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aabb {
    /// Lower x, m.
    pub x_min: f64,
    /// Upper x, m.
    pub x_max: f64,
    /// Lower y, m.
    pub y_min: f64,
    /// Upper y, m.
    pub y_max: f64,
}

impl Aabb {
    /// True when (x, y) lies inside (inclusive).
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        self.contains_within(x_m, y_m, 0.0)
    }

    /// True when (x, y) lies inside the box grown by `tol_m` on every side.
    pub fn contains_within(&self, x_m: f64, y_m: f64, tol_m: f64) -> bool {
        x_m >= self.x_min - tol_m
            && x_m <= self.x_max + tol_m
            && y_m >= self.y_min - tol_m
            && y_m <= self.y_max + tol_m
    }
}

/// The corridor boxes of one OCP node: one box for each disk centre of the double-circle model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NodeBoxes {
    /// Box for the front disk centre.
    pub front: Aabb,
    /// Box for the rear disk centre.
    pub rear: Aabb,
}
