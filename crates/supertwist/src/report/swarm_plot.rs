//! A swarm flight's figure: every vehicle's track from above, in the swarm's shared frame (east right, north up,
//! one metre the same length on both axes), each vehicle's home marked, and the vehicles that collided drawn in red
//! with a cross where their track ends.

use std::path::Path;

use plotters::prelude::*;

use super::plot::{FONT, PALETTE, PlotError, register_fonts};

/// One vehicle's track: its system id, its home and where it was (east, north; m), and whether it collided.
#[derive(Debug, Clone, Default)]
pub struct Track {
    /// Its system id.
    pub system_id: u8,
    /// Positions east and north of the swarm's origin (m), in time order.
    pub points: Vec<[f32; 2]>,
    /// It crashed into another vehicle.
    pub collided: bool,
}

/// Points a track keeps before it drops every other one and halves its sampling rate.
pub const MAX_TRACK_POINTS: usize = 4096;

/// A track sampler: keeps every `stride`-th sample, halving its rate whenever a track reaches
/// [`MAX_TRACK_POINTS`], so a track's memory stays bounded however long the flight.
#[derive(Debug, Clone)]
pub struct Sampler {
    stride: u64,
    count: u64,
}

impl Sampler {
    /// A sampler keeping one sample in `stride`.
    pub fn new(stride: u64) -> Sampler {
        Sampler { stride: stride.max(1), count: 0 }
    }

    /// Whether this tick's positions are kept.
    pub fn due(&mut self) -> bool {
        let due = self.count.is_multiple_of(self.stride);
        self.count += 1;
        due
    }

    /// Adds a sample to each track, thinning them all (and the rate) once they are full.
    pub fn push(&mut self, tracks: &mut [Track], samples: impl Iterator<Item = [f32; 2]>) {
        for (t, p) in tracks.iter_mut().zip(samples) {
            t.points.push(p);
        }
        if tracks.first().is_some_and(|t| t.points.len() >= MAX_TRACK_POINTS) {
            for t in tracks.iter_mut() {
                let kept: Vec<[f32; 2]> = t.points.iter().step_by(2).copied().collect();
                t.points = kept;
            }
            self.stride *= 2;
        }
    }
}

/// Draws `tracks` from above into `path` (PNG), titled `title`.
///
/// # Errors
///
/// The figure cannot be drawn or written.
pub fn tracks(path: &Path, title: &str, tracks: &[Track]) -> Result<(), PlotError> {
    draw(path, title, tracks).map_err(|e| PlotError::Draw { path: path.to_path_buf(), message: e.to_string() })
}

fn draw(path: &Path, title: &str, tracks: &[Track]) -> Result<(), Box<dyn std::error::Error>> {
    register_fonts();
    let points = tracks.iter().flat_map(|t| t.points.iter()).filter(|p| p[0].is_finite() && p[1].is_finite());
    let (mut e0, mut e1, mut n0, mut n1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in points {
        let (e, n) = (f64::from(p[0]), f64::from(p[1]));
        (e0, e1, n0, n1) = (e0.min(e), e1.max(e), n0.min(n), n1.max(n));
    }
    if e0 > e1 {
        (e0, e1, n0, n1) = (-1.0, 1.0, -1.0, 1.0);
    }
    // Equal scales: the larger span on both axes, centred, with a margin.
    let span = (e1 - e0).max(n1 - n0).max(1.0) * 1.08;
    let (ce, cn) = ((e0 + e1) / 2.0, (n0 + n1) / 2.0);
    let (e0, e1, n0, n1) = (ce - span / 2.0, ce + span / 2.0, cn - span / 2.0, cn + span / 2.0);
    let root = BitMapBackend::new(path, (1200, 1200)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 26))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(80)
        .build_cartesian_2d(e0..e1, n0..n1)?;
    chart
        .configure_mesh()
        .x_desc("east (m)")
        .y_desc("north (m)")
        .label_style((FONT, 18))
        .axis_desc_style((FONT, 20))
        .bold_line_style(BLACK.mix(0.12))
        .light_line_style(BLACK.mix(0.04))
        .draw()?;
    let red = RGBColor(200, 30, 30);
    for (i, t) in tracks.iter().enumerate() {
        let color = if t.collided { red } else { PALETTE[i % (PALETTE.len() - 1)] };
        let line = t.points.iter().filter(|p| p[0].is_finite() && p[1].is_finite());
        let line: Vec<(f64, f64)> = line.map(|p| (f64::from(p[0]), f64::from(p[1]))).collect();
        chart.draw_series(std::iter::once(PathElement::new(line.clone(), color.mix(0.8).stroke_width(1))))?;
        if let Some(&home) = line.first() {
            chart.draw_series(std::iter::once(Circle::new(home, 2, color.filled())))?;
        }
        if t.collided
            && let Some(&end) = line.last()
        {
            chart.draw_series(std::iter::once(Cross::new(end, 6, red.stroke_width(2))))?;
        }
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sampler_keeps_its_tracks_bounded() {
        let mut s = Sampler::new(1);
        let mut tracks = vec![Track::default(), Track::default()];
        for k in 0..100_000 {
            if s.due() {
                s.push(&mut tracks, [[k as f32, 0.0], [0.0, k as f32]].into_iter());
            }
        }
        assert!(tracks[0].points.len() < MAX_TRACK_POINTS);
        assert!(tracks[0].points.len() > MAX_TRACK_POINTS / 4);
        assert_eq!(tracks[0].points.len(), tracks[1].points.len());
        // Still in time order, from the start.
        assert_eq!(tracks[0].points[0], [0.0, 0.0]);
        assert!(tracks[0].points.windows(2).all(|w| w[0][0] < w[1][0]));
    }

    #[test]
    fn tracks_are_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tracks.png");
        let t = |id, collided, f: fn(f32) -> [f32; 2]| Track {
            system_id: id,
            points: (0..200).map(|k| f(k as f32 / 10.0)).collect(),
            collided,
        };
        let ts = [t(1, false, |s| [s, s.sin()]), t(2, true, |s| [s.cos() * 5.0, s])];
        tracks(&path, "two vehicles", &ts).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 10_000);
    }
}
