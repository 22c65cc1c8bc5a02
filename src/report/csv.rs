//! The flight CSV: one row per control tick with time, state, reference, errors, the six sliding variables, the
//! control inputs and the rotor speeds. Values are written in single precision (about seven significant digits, ample
//! for a log), each with the shortest representation that reads back to the same f32: half the bytes of full
//! precision, which keeps logging cheap next to the flight itself. The bytes are deterministic.

use std::io::{self, Write};

use crate::control::wrap_angle;
use crate::sim::Record;

/// The header, with units.
pub const HEADER: &str = "t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,phi_rad,theta_rad,psi_rad,p_rad_s,q_rad_s,r_rad_s,\
x_d_m,y_d_m,z_d_m,vx_d_m_s,vy_d_m_s,vz_d_m_s,ax_d_m_s2,ay_d_m_s2,az_d_m_s2,phi_d_rad,theta_d_rad,psi_d_rad,\
e_x_m,e_y_m,e_z_m,e_phi_rad,e_theta_rad,e_psi_rad,s_x,s_y,s_z,s_phi,s_theta,s_psi,\
u_z_n,u_phi_nm,u_theta_nm,u_psi_nm,w1_rad_s,w2_rad_s,w3_rad_s,w4_rad_s";

/// Writes records as CSV rows to any writer (buffer it).
pub struct CsvWriter<W: Write> {
    out: W,
    line: Vec<u8>,
    fmt: ryu::Buffer,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header and returns the writer.
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        Ok(CsvWriter { out, line: Vec::with_capacity(1024), fmt: ryu::Buffer::new() })
    }

    /// Writes one row.
    pub fn write(&mut self, r: &Record) -> io::Result<()> {
        let s = &r.state;
        let d = &r.reference;
        let o = &r.output;
        let e = r.position_error();
        let at = &o.attitude_target;
        let values = [
            r.t,
            s.position.x,
            s.position.y,
            s.position.z,
            s.velocity.x,
            s.velocity.y,
            s.velocity.z,
            s.euler.x,
            s.euler.y,
            s.euler.z,
            s.body_rates.x,
            s.body_rates.y,
            s.body_rates.z,
            d.position.x,
            d.position.y,
            d.position.z,
            d.velocity.x,
            d.velocity.y,
            d.velocity.z,
            d.acceleration.x,
            d.acceleration.y,
            d.acceleration.z,
            at.x,
            at.y,
            at.z,
            e.x,
            e.y,
            e.z,
            at.x - s.euler.x,
            at.y - s.euler.y,
            wrap_angle(at.z - s.euler.z),
            o.sliding[0],
            o.sliding[1],
            o.sliding[2],
            o.sliding[3],
            o.sliding[4],
            o.sliding[5],
            o.u[0],
            o.u[1],
            o.u[2],
            o.u[3],
            s.rotor_speeds[0],
            s.rotor_speeds[1],
            s.rotor_speeds[2],
            s.rotor_speeds[3],
        ];
        self.line.clear();
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.line.push(b',');
            }
            let v = &(*v as f32);
            if v.is_finite() {
                self.line.extend_from_slice(self.fmt.format_finite(*v).as_bytes());
            } else if v.is_nan() {
                self.line.extend_from_slice(b"NaN");
            } else if *v > 0.0 {
                self.line.extend_from_slice(b"inf");
            } else {
                self.line.extend_from_slice(b"-inf");
            }
        }
        self.line.push(b'\n');
        self.out.write_all(&self.line)
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_rows_have_the_same_number_of_columns() {
        use crate::control::ControlOutput;
        use crate::model::State;
        use crate::reference::Sample;
        use nalgebra::Vector3;
        let rec = Record {
            t: 0.5,
            state: State::at_rest(Vector3::new(1.0, 2.0, 3.0), 0.1, 700.0),
            reference: Sample::hold(Vector3::new(1.5, 2.0, 3.0), 0.2),
            output: ControlOutput {
                u: [20.0, 0.1, -0.1, 0.0],
                sliding: [f64::NAN; 6],
                attitude_target: Vector3::new(0.0, 0.0, 0.2),
            },
        };
        let mut w = CsvWriter::new(Vec::new()).unwrap();
        w.write(&rec).unwrap();
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].split(',').count(), lines[1].split(',').count());
        assert!(lines[1].starts_with("0.5,1.0,2.0,3.0,"));
        assert!(lines[1].contains(",NaN,"));
        // Values read back to the same bits.
        let cols: Vec<&str> = lines[1].split(',').collect();
        let e_x: f32 = cols[25].parse().unwrap();
        assert_eq!(e_x, 0.5);
        let w1: f32 = cols[41].parse().unwrap();
        assert_eq!(w1, 700.0);
    }
}
