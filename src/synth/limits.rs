//! What one synthetic scene may hold: the configuration is checked against these
//! (`SceneConfig::validate`), and the renderer's event sort key has room for exactly this
//! much (time 30 bits, y and x 11 bits each, an origin label of 11 bits; `render` asserts it).

/// Longest sequence the key can hold (µs).
pub const MAX_DURATION_US: i64 = (1 << 30) - 1;
/// Largest sensor side the key can hold.
pub const MAX_SIDE: u32 = 2048;
/// Most drones a scene can label.
pub const MAX_DRONES: usize = 1000;
/// Most lamps and movers a scene may hold (labels after the drones' in the origin field).
pub const MAX_LAMPS: usize = 20;
pub const MAX_MOVERS: usize = 20;
