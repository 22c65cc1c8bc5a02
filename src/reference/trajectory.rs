//! placeholder
use super::Sample;
/// placeholder
#[derive(Debug, Clone)]
pub struct Reference;
/// placeholder
#[derive(Debug, Clone)]
pub struct Segment;
impl Reference { /// placeholder
 pub fn sample(&self, _t: f64) -> Sample { Sample::hold(nalgebra::Vector3::zeros(), 0.0) } }
