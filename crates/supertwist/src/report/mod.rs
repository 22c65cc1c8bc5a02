//! What a flight leaves behind: the flight CSV, the ULog flight log, metrics, comparison tables and PNG figures; a
//! campaign's results (Parquet), summary and figures.

pub mod campaign;
pub mod campaign_plot;
pub mod csv;
pub mod plot;
pub mod results;
pub mod swarm_plot;
pub mod table;
pub mod ulog;
pub mod ulog_topics;
