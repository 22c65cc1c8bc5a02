//! The flight CSV: one row per control tick with time, state, reference, errors, the six sliding variables, the
//! control inputs and the rotor speeds. Values are written in single precision (about seven significant digits, ample
//! for a log), each with the shortest representation that reads back to the same f32: half the bytes of full
//! precision. The bytes are deterministic. [`CsvLogger`], which `fly` and the daemon use, formats and writes on a
//! thread of its own so that the flight does not wait for the text; [`CsvWriter`] does the same on the caller's thread.

use std::io::{self, Write};
use std::sync::mpsc::{Receiver, SyncSender, channel, sync_channel};
use std::thread::JoinHandle;

use crate::control::wrap_angle;
use crate::sim::Record;

/// The header, with units.
pub const HEADER: &str = "t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,phi_rad,theta_rad,psi_rad,p_rad_s,q_rad_s,r_rad_s,\
x_d_m,y_d_m,z_d_m,vx_d_m_s,vy_d_m_s,vz_d_m_s,ax_d_m_s2,ay_d_m_s2,az_d_m_s2,phi_d_rad,theta_d_rad,psi_d_rad,\
e_x_m,e_y_m,e_z_m,e_phi_rad,e_theta_rad,e_psi_rad,s_x,s_y,s_z,s_phi,s_theta,s_psi,\
u_z_n,u_phi_nm,u_theta_nm,u_psi_nm,w1_rad_s,w2_rad_s,w3_rad_s,w4_rad_s";

/// Number of columns in [`HEADER`] and in every row.
pub const COLUMNS: usize = 45;

/// One row's values, in [`HEADER`]'s order and in the precision they are written in.
pub type Row = [f32; COLUMNS];

/// The row of `r`.
pub fn row(r: &Record) -> Row {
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
    values.map(|v| v as f32)
}

/// Appends `row` as one CSV line (with its newline) to `line`.
fn format_row(row: &Row, line: &mut Vec<u8>, fmt: &mut zmij::Buffer) {
    for (i, v) in row.iter().enumerate() {
        if i > 0 {
            line.push(b',');
        }
        if v.is_finite() {
            line.extend_from_slice(fmt.format_finite(*v).as_bytes());
        } else if v.is_nan() {
            line.extend_from_slice(b"NaN");
        } else if *v > 0.0 {
            line.extend_from_slice(b"inf");
        } else {
            line.extend_from_slice(b"-inf");
        }
    }
    line.push(b'\n');
}

/// Writes records as CSV rows to any writer (buffer it), on the caller's thread.
pub struct CsvWriter<W: Write> {
    out: W,
    line: Vec<u8>,
    fmt: zmij::Buffer,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header and returns the writer.
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        Ok(CsvWriter { out, line: Vec::with_capacity(1024), fmt: zmij::Buffer::new() })
    }

    /// Writes one row.
    pub fn write(&mut self, r: &Record) -> io::Result<()> {
        self.write_row(&row(r))
    }

    /// Writes one row of values.
    pub fn write_row(&mut self, row: &Row) -> io::Result<()> {
        self.line.clear();
        format_row(row, &mut self.line, &mut self.fmt);
        self.out.write_all(&self.line)
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Rows handed to the logging thread at a time: about 180 kB.
const CHUNK_ROWS: usize = 1024;

/// Chunks queued for the logging thread before [`CsvLogger::write`] waits for it: the memory a slow disk can take.
const QUEUED_CHUNKS: usize = 4;

/// Writes records as CSV rows on a thread of its own, as a flight recorder does: the caller only copies each row's
/// 45 values into a chunk, and the thread formats and writes the chunks in order, so the file's bytes are those
/// [`CsvWriter`] writes. The queue is bounded: when the thread falls behind, [`CsvLogger::write`] waits rather than
/// drop a row or grow without limit. It writes in blocks of about 500 kB, so `out` needs no buffer of its own.
pub struct CsvLogger<W: Write + Send + 'static> {
    chunk: Vec<Row>,
    to_thread: Option<SyncSender<Vec<Row>>>,
    spare: Receiver<Vec<Row>>,
    thread: Option<JoinHandle<io::Result<W>>>,
}

impl<W: Write + Send + 'static> CsvLogger<W> {
    /// Writes the header and starts the logging thread.
    ///
    /// # Errors
    ///
    /// Writing the header, or a thread the system will not start.
    pub fn new(out: W) -> io::Result<Self> {
        let mut writer = CsvWriter::new(out)?;
        let (to_thread, from_caller) = sync_channel::<Vec<Row>>(QUEUED_CHUNKS);
        let (give_back, spare) = channel::<Vec<Row>>();
        let thread = std::thread::Builder::new().name("flight.csv".into()).spawn(move || {
            let mut text = Vec::with_capacity(CHUNK_ROWS * 512);
            for mut chunk in from_caller {
                text.clear();
                for row in &chunk {
                    format_row(row, &mut text, &mut writer.fmt);
                }
                writer.out.write_all(&text)?;
                chunk.clear();
                let _ = give_back.send(chunk);
            }
            writer.finish()
        })?;
        Ok(CsvLogger { chunk: Vec::with_capacity(CHUNK_ROWS), to_thread: Some(to_thread), spare, thread: Some(thread) })
    }

    /// Queues one row.
    ///
    /// # Errors
    ///
    /// The error that stopped the logging thread; rows after it are not written.
    pub fn write(&mut self, r: &Record) -> io::Result<()> {
        self.chunk.push(row(r));
        if self.chunk.len() == CHUNK_ROWS { self.hand_over() } else { Ok(()) }
    }

    fn hand_over(&mut self) -> io::Result<()> {
        let next = self.spare.try_recv().unwrap_or_else(|_| Vec::with_capacity(CHUNK_ROWS));
        let chunk = std::mem::replace(&mut self.chunk, next);
        match self.to_thread.as_ref() {
            Some(tx) if tx.send(chunk).is_ok() => Ok(()),
            // The thread has stopped, which it does only on an error: report that error.
            _ => match self.join() {
                Err(e) => Err(e),
                Ok(_) => Err(io::Error::other("the flight.csv thread stopped")),
            },
        }
    }

    fn join(&mut self) -> io::Result<W> {
        self.to_thread = None;
        match self.thread.take() {
            Some(t) => t.join().unwrap_or_else(|_| Err(io::Error::other("the flight.csv thread panicked"))),
            None => Err(io::Error::other("the flight.csv thread has already stopped")),
        }
    }

    /// Writes the queued rows, flushes, and returns the inner writer.
    ///
    /// # Errors
    ///
    /// The first error writing or flushing.
    pub fn finish(mut self) -> io::Result<W> {
        if !self.chunk.is_empty() {
            self.hand_over()?;
        }
        self.join()
    }
}

impl<W: Write + Send + 'static> Drop for CsvLogger<W> {
    /// Lets the thread write what it was given and stop, so that nothing writes to the file afterwards.
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::control::ControlOutput;
    use crate::model::State;
    use crate::reference::Sample;
    use nalgebra::Vector3;

    fn record(k: usize) -> Record {
        let t = k as f64 * 1e-3;
        Record {
            t: 0.5 + t,
            state: State::at_rest(Vector3::new(1.0 + t.sin(), 2.0, 3.0 - t), 0.1, 700.0 + t),
            reference: Sample::hold(Vector3::new(1.5, 2.0 * t.cos(), 3.0), 0.2),
            output: ControlOutput {
                u: [20.0, 0.1 * t, -0.1, 1e-9 * t],
                sliding: [f64::NAN; 6],
                attitude_target: Vector3::new(0.0, 0.0, 0.2),
            },
        }
    }

    #[test]
    fn header_and_rows_have_the_same_number_of_columns() {
        let rec = record(0);
        assert_eq!(HEADER.split(',').count(), COLUMNS);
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

    /// A writer that fails once it has taken `limit` bytes.
    #[derive(Debug)]
    struct Failing {
        taken: usize,
        limit: usize,
    }

    impl Write for Failing {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.taken + buf.len() > self.limit {
                return Err(io::Error::new(io::ErrorKind::StorageFull, "disk full"));
            }
            self.taken += buf.len();
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn the_logging_thread_writes_the_same_bytes_in_the_same_order() {
        // More than two chunks and not a whole number of them, so the last partial chunk is written at finish.
        let n = 2 * CHUNK_ROWS + CHUNK_ROWS / 3;
        let mut same = CsvWriter::new(Vec::new()).unwrap();
        let mut logged = CsvLogger::new(Vec::new()).unwrap();
        for k in 0..n {
            same.write(&record(k)).unwrap();
            logged.write(&record(k)).unwrap();
        }
        let same = same.finish().unwrap();
        let logged = logged.finish().unwrap();
        assert_eq!(logged.iter().filter(|&&b| b == b'\n').count(), n + 1);
        assert!(logged == same, "the logging thread wrote different bytes");
    }

    #[test]
    fn an_empty_log_is_the_header_alone() {
        let out = CsvLogger::new(Vec::new()).unwrap().finish().unwrap();
        assert_eq!(out, format!("{HEADER}\n").into_bytes());
    }

    #[test]
    fn a_write_error_on_the_logging_thread_reaches_the_caller() {
        let mut w = CsvLogger::new(Failing { taken: 0, limit: 100_000 }).unwrap();
        let err = (0..100 * CHUNK_ROWS).find_map(|k| w.write(&record(k)).err()).expect("the error is reported");
        assert_eq!(err.kind(), io::ErrorKind::StorageFull);
        assert_eq!(err.to_string(), "disk full");
        // Nothing later is written, and finish says so.
        assert!(w.finish().is_err());
    }

    #[test]
    fn an_error_in_the_last_chunk_is_reported_by_finish() {
        let mut w = CsvLogger::new(Failing { taken: 0, limit: HEADER.len() + 1 + 10 }).unwrap();
        w.write(&record(0)).unwrap();
        let err = w.finish().unwrap_err();
        assert_eq!(err.to_string(), "disk full");
    }
}
