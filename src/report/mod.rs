//! What a flight leaves behind: the flight CSV, the ULog flight log, metrics, comparison tables and PNG figures.

pub mod csv;
pub mod metrics;
pub mod mission;
pub mod plot;
pub mod table;
pub mod ulog;
pub mod ulog_topics;
