//! The parameter store: every gain and limit a user would tune, with PX4's names where PX4 has the concept.

use rustc_hash::FxHashMap;

/// How a parameter is typed on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// MAV_PARAM_TYPE_REAL32.
    Real32,
    /// MAV_PARAM_TYPE_INT32 (the value is still carried as a float, PX4 style bytewise).
    Int32,
}

/// One parameter: its name (≤ 16 characters), value, range and meaning.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamValue {
    /// Name, at most 16 characters.
    pub name: &'static str,
    /// Current value.
    pub value: f32,
    /// Smallest accepted value.
    pub min: f32,
    /// Largest accepted value.
    pub max: f32,
    /// Wire type.
    pub kind: ParamKind,
    /// What it means, with its unit.
    pub doc: &'static str,
}

/// Why a parameter could not be set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// No such parameter.
    #[error("unknown parameter {0}")]
    Unknown(String),
    /// The value is out of range or not finite; the value in force is kept.
    #[error("{name}: {value} is outside [{min}, {max}]; keeping {current}")]
    OutOfRange {
        /// The parameter.
        name: String,
        /// The value asked for.
        value: f32,
        /// Lower bound.
        min: f32,
        /// Upper bound.
        max: f32,
        /// The value still in force.
        current: f32,
    },
}

/// An ordered set of parameters, indexed by position (PARAM_REQUEST_LIST order) and by name.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ParamStore {
    entries: Vec<ParamValue>,
    /// Each name's position. The vehicle reads some twenty parameters by name every tick (the take-off altitude,
    /// the hover thrust, the spool-up time, ...): a scan of the table for each was a tenth of a 500-vehicle swarm's
    /// time, a binary search (with a `memcmp` per probe) more. FxHash of a name of at most 16 bytes is a few
    /// multiplications; the map is only looked up, never iterated, so its order cannot reach a flight.
    by_name: FxHashMap<&'static str, u16>,
}

impl ParamStore {
    /// A store holding `entries` in order. A name given twice is found at its first position, as a scan finds it.
    ///
    /// # Panics
    ///
    /// With more than 65 536 entries (the vehicle's table has a few hundred).
    pub fn new(entries: Vec<ParamValue>) -> Self {
        let mut by_name = FxHashMap::default();
        for (i, p) in entries.iter().enumerate().rev() {
            by_name.insert(p.name, u16::try_from(i).expect("at most 65 536 parameters"));
        }
        ParamStore { entries, by_name }
    }

    /// The position of the parameter named `name`.
    fn index(&self, name: &str) -> Option<usize> {
        self.by_name.get(name).map(|&i| usize::from(i))
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// All parameters in order.
    pub fn iter(&self) -> impl Iterator<Item = &ParamValue> {
        self.entries.iter()
    }

    /// The parameter at `index`.
    pub fn at(&self, index: usize) -> Option<&ParamValue> {
        self.entries.get(index)
    }

    /// The position and parameter named `name`.
    pub fn find(&self, name: &str) -> Option<(usize, &ParamValue)> {
        self.index(name).map(|i| (i, &self.entries[i]))
    }

    /// The value of `name`; panics if the name is not in the store (names used by the code are fixed).
    pub fn get(&self, name: &str) -> f32 {
        self.find(name).map(|(_, p)| p.value).unwrap_or_else(|| panic!("parameter {name} is not defined"))
    }

    /// Sets `name` to `value` if it is finite and within range (Int32 values are rounded).
    pub fn set(&mut self, name: &str, value: f32) -> Result<f32, ParamError> {
        let i = self.index(name).ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let p = &mut self.entries[i];
        let v = if p.kind == ParamKind::Int32 { value.round() } else { value };
        if !v.is_finite() || v < p.min || v > p.max {
            return Err(ParamError::OutOfRange {
                name: name.to_string(),
                value,
                min: p.min,
                max: p.max,
                current: p.value,
            });
        }
        p.value = v;
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn param(name: &'static str, value: f32) -> ParamValue {
        ParamValue { name, value, min: -10.0, max: 10.0, kind: ParamKind::Real32, doc: "" }
    }

    #[test]
    fn every_parameter_is_found_by_name_at_its_own_position() {
        let names = ["MIS_TAKEOFF_ALT", "A", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "B_1", "ZZZ", "COM_DL_LOSS_T"];
        let mut store = ParamStore::new(names.iter().enumerate().map(|(i, n)| param(n, i as f32)).collect());
        for (i, n) in names.iter().enumerate() {
            assert_eq!(store.find(n).map(|(k, p)| (k, p.name)), Some((i, *n)));
            assert_eq!(store.get(n), i as f32);
        }
        assert!(store.find("MPC_Z_VEL_MAX").is_none() && store.find("").is_none());
        assert_eq!(store.set("ZZZ", 7.0), Ok(7.0));
        assert_eq!(store.at(5).map(|p| p.value), Some(7.0));
        assert!(matches!(store.set("NOPE", 1.0), Err(ParamError::Unknown(_))));
        // A name given twice is the first one, as a scan would find it.
        let twice = ParamStore::new(vec![param("X", 1.0), param("X", 2.0)]);
        assert_eq!(twice.find("X").map(|(i, _)| i), Some(0));
    }
}
