//! What a flight leaves behind: the flight CSV, metrics, comparison tables and PNG figures.

pub mod csv;
pub mod metrics;
pub mod mission;
pub mod plot;
pub mod table;
