//! The flight CSV: one row per control tick with time, the true state, reference, errors, the six sliding
//! variables, the control inputs, the rotor speeds, and the estimated state the controller flew (`est_*`: equal to
//! the true state when the sensors are ideal), and the adapted gains `a_*` (α of `ast-smc` per axis, NaN for the
//! controllers with fixed gains). Values are written in single precision (about seven significant digits, ample
//! for a log), each with the shortest representation that reads back to the same f32: half the bytes of full
//! precision. The bytes are deterministic. [`CsvLogger`], which `fly` and the daemon use, formats and writes on a
//! thread of its own so that the flight does not wait for the text; [`CsvWriter`] does the same on the caller's thread.

use std::io::{self, Write};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, channel, sync_channel};
use std::thread::JoinHandle;

use crate::control::wrap_angle;
use crate::sim::Record;

/// The header, with units.
pub const HEADER: &str = "t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,phi_rad,theta_rad,psi_rad,p_rad_s,q_rad_s,r_rad_s,\
x_d_m,y_d_m,z_d_m,vx_d_m_s,vy_d_m_s,vz_d_m_s,ax_d_m_s2,ay_d_m_s2,az_d_m_s2,phi_d_rad,theta_d_rad,psi_d_rad,\
e_x_m,e_y_m,e_z_m,e_phi_rad,e_theta_rad,e_psi_rad,s_x,s_y,s_z,s_phi,s_theta,s_psi,\
u_z_n,u_phi_nm,u_theta_nm,u_psi_nm,w1_rad_s,w2_rad_s,w3_rad_s,w4_rad_s,\
est_x_m,est_y_m,est_z_m,est_vx_m_s,est_vy_m_s,est_vz_m_s,est_phi_rad,est_theta_rad,est_psi_rad,\
est_p_rad_s,est_q_rad_s,est_r_rad_s,a_x,a_y,a_z,a_phi,a_theta,a_psi";

/// Number of columns in [`HEADER`] and in every row.
pub const COLUMNS: usize = 63;

/// One row's values, in [`HEADER`]'s order and in the precision they are written in.
pub type Row = [f32; COLUMNS];

/// The row of `r`, in the precision it is written in.
pub fn row(r: &Record) -> Row {
    values(r).map(|v| v as f32)
}

/// The row of `r` in full (double) precision, in [`HEADER`]'s order: what the Python package's flight tables hold.
pub fn values(r: &Record) -> [f64; COLUMNS] {
    let s = &r.state;
    let n = &r.estimate;
    let d = &r.reference;
    let o = &r.output;
    let e = r.position_error();
    let at = &o.attitude_target;
    [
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
        n.position.x,
        n.position.y,
        n.position.z,
        n.velocity.x,
        n.velocity.y,
        n.velocity.z,
        n.euler.x,
        n.euler.y,
        n.euler.z,
        n.body_rates.x,
        n.body_rates.y,
        n.body_rates.z,
        o.gains[0],
        o.gains[1],
        o.gains[2],
        o.gains[3],
        o.gains[4],
        o.gains[5],
    ]
}

/// The longest text zmij writes for one value (its buffer's size).
const VALUE_MAX: usize = 24;

/// The longest line: every value at its longest, each followed by a comma or the newline.
const LINE_MAX: usize = COLUMNS * (VALUE_MAX + 1);

/// Formats rows as CSV lines: NaN as `NaN`, infinities as `inf` and `-inf`, every other value as zmij's shortest
/// text that reads back to the same f32.
struct RowFormatter {
    fmt: zmij::Buffer,
    line: [u8; LINE_MAX],
}

impl RowFormatter {
    fn new() -> Self {
        RowFormatter { fmt: zmij::Buffer::new(), line: [0; LINE_MAX] }
    }

    /// Appends `row` as one line, with its newline, to `text`.
    fn format(&mut self, row: &Row, text: &mut Vec<u8>) {
        let mut n = 0;
        for v in row {
            let s = self.fmt.format(*v).as_bytes();
            put(&mut self.line[n..n + VALUE_MAX], s);
            n += s.len();
            self.line[n] = b',';
            n += 1;
        }
        self.line[n - 1] = b'\n';
        text.extend_from_slice(&self.line[..n]);
    }

    /// Replaces `text` with the lines of `rows`.
    fn format_block(&mut self, rows: &[Row], text: &mut Vec<u8>) {
        text.clear();
        for row in rows {
            self.format(row, text);
        }
    }
}

/// Copies `s` (at most [`VALUE_MAX`] bytes) to the front of `dst` as two overlapping fixed-size moves: for the ten or
/// so bytes of one value that is a few instructions, where a copy of variable length is a call to `memcpy`, which
/// took as long as the formatting itself.
#[inline]
fn put(dst: &mut [u8], s: &[u8]) {
    let n = s.len();
    match n {
        16.. => {
            dst[..16].copy_from_slice(&s[..16]);
            dst[n - 16..n].copy_from_slice(&s[n - 16..]);
        }
        8..16 => {
            dst[..8].copy_from_slice(&s[..8]);
            dst[n - 8..n].copy_from_slice(&s[n - 8..]);
        }
        4..8 => {
            dst[..4].copy_from_slice(&s[..4]);
            dst[n - 4..n].copy_from_slice(&s[n - 4..]);
        }
        _ => {
            for (d, b) in dst.iter_mut().zip(s) {
                *d = *b;
            }
        }
    }
}

/// Writes records as CSV rows to any writer (buffer it), on the caller's thread.
pub struct CsvWriter<W: Write> {
    out: W,
    line: Vec<u8>,
    fmt: RowFormatter,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header and returns the writer.
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        Ok(CsvWriter { out, line: Vec::with_capacity(LINE_MAX), fmt: RowFormatter::new() })
    }

    /// Writes one row.
    pub fn write(&mut self, r: &Record) -> io::Result<()> {
        self.write_row(&row(r))
    }

    /// Writes one row of values.
    pub fn write_row(&mut self, row: &Row) -> io::Result<()> {
        self.line.clear();
        self.fmt.format(row, &mut self.line);
        self.out.write_all(&self.line)
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Rows handed to the logging thread at a time: about 90 kB of values and 250 kB of text. Smaller blocks shorten
/// the wait at the end of a flight, when the flight has nothing left to format and the thread finishes the queue.
const CHUNK_ROWS: usize = 512;

/// Blocks queued for the logging thread before [`CsvLogger::write`] formats one itself: the memory a slow disk can
/// take is a few of them.
const QUEUED_BLOCKS: usize = 2;

/// What the logging thread is handed, in file order.
enum Block {
    /// Rows to format and write.
    Rows(Vec<Row>),
    /// Rows the caller formatted itself, to write as they are.
    Text(Vec<u8>),
}

/// Writes records as CSV rows on a thread of its own, as a flight recorder does: the caller copies each row's 45
/// values into a chunk, and the thread formats and writes the chunks in order. When the thread falls behind (its
/// queue is full), the caller formats the next chunk itself and queues the text, so both cores work instead of one
/// waiting; when even that queue stays full, the caller waits, so no row is dropped and memory stays bounded. Every
/// block goes through the one queue in order, so the file's bytes are those [`CsvWriter`] writes. The thread writes
/// blocks of about 250 kB, so `out` needs no buffer of its own.
pub struct CsvLogger<W: Write + Send + 'static> {
    chunk: Vec<Row>,
    to_thread: Option<SyncSender<Block>>,
    spare_rows: Receiver<Vec<Row>>,
    spare_text: Receiver<Vec<u8>>,
    idle_rows: Option<Vec<Row>>,
    fmt: RowFormatter,
    /// Blocks formatted by the caller because the thread was behind.
    formatted_here: u64,
    /// Text formatted by the caller that did not fit in the queue yet; it goes before anything else.
    pending: Option<Block>,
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
        let (to_thread, from_caller) = sync_channel::<Block>(QUEUED_BLOCKS);
        let (rows_back, spare_rows) = channel::<Vec<Row>>();
        let (text_back, spare_text) = channel::<Vec<u8>>();
        let thread = std::thread::Builder::new().name("flight.csv".into()).spawn(move || {
            let mut text = Vec::with_capacity(CHUNK_ROWS * 512);
            for block in from_caller {
                match block {
                    Block::Rows(mut rows) => {
                        writer.fmt.format_block(&rows, &mut text);
                        writer.out.write_all(&text)?;
                        rows.clear();
                        let _ = rows_back.send(rows);
                    }
                    Block::Text(done) => {
                        writer.out.write_all(&done)?;
                        let _ = text_back.send(done);
                    }
                }
            }
            writer.finish()
        })?;
        Ok(CsvLogger {
            chunk: Vec::with_capacity(CHUNK_ROWS),
            to_thread: Some(to_thread),
            spare_rows,
            spare_text,
            idle_rows: None,
            fmt: RowFormatter::new(),
            formatted_here: 0,
            pending: None,
            thread: Some(thread),
        })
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
        let next = self
            .idle_rows
            .take()
            .or_else(|| self.spare_rows.try_recv().ok())
            .unwrap_or_else(|| Vec::with_capacity(CHUNK_ROWS));
        let rows = std::mem::replace(&mut self.chunk, next);
        let Some(tx) = self.to_thread.clone() else { return Err(self.stopped()) };
        // Text the thread had no room for last time goes first; there is room by now, or the caller waits for it.
        if let Some(block) = self.pending.take()
            && tx.send(block).is_err()
        {
            return Err(self.stopped());
        }
        let block = match tx.try_send(Block::Rows(rows)) {
            Ok(()) => return Ok(()),
            Err(TrySendError::Full(block)) => block,
            Err(TrySendError::Disconnected(_)) => return Err(self.stopped()),
        };
        // The thread is behind: format these rows here rather than wait for it.
        let text = match block {
            Block::Rows(mut rows) => {
                let mut text = self.spare_text.try_recv().unwrap_or_default();
                self.fmt.format_block(&rows, &mut text);
                rows.clear();
                self.idle_rows = Some(rows);
                self.formatted_here += 1;
                text
            }
            Block::Text(text) => text,
        };
        match tx.try_send(Block::Text(text)) {
            Ok(()) => Ok(()),
            // Still no room: keep flying, and queue it before the next chunk.
            Err(TrySendError::Full(block)) => {
                self.pending = Some(block);
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => Err(self.stopped()),
        }
    }

    /// The thread has stopped, which it does only on an error: that error.
    fn stopped(&mut self) -> io::Error {
        match self.join() {
            Err(e) => e,
            Ok(_) => io::Error::other("the flight.csv thread stopped"),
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
        if let Some(block) = self.pending.take()
            && self.to_thread.as_ref().is_none_or(|tx| tx.send(block).is_err())
        {
            return Err(self.stopped());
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
            estimate: State::at_rest(Vector3::new(1.01 + t.sin(), 2.0, 3.0 - t), 0.1, 700.0 + t),
            reference: Sample::hold(Vector3::new(1.5, 2.0 * t.cos(), 3.0), 0.2),
            output: ControlOutput {
                u: [20.0, 0.1 * t, -0.1, 1e-9 * t],
                sliding: [f64::NAN; 6],
                integrals: [f64::NAN; 6],
                gains: [f64::NAN; 6],
                attitude_target: Vector3::new(0.0, 0.0, 0.2),
            },
        }
    }

    /// The adapted gains are the last six columns, under their names.
    #[test]
    fn the_adapted_gains_are_the_a_columns() {
        let mut rec = record(0);
        rec.output.gains = [1.5, 2.5, 3.5, 4.5, 5.5, 6.5];
        let names: Vec<&str> = HEADER.split(',').collect();
        assert_eq!(&names[COLUMNS - 6..], ["a_x", "a_y", "a_z", "a_phi", "a_theta", "a_psi"]);
        assert_eq!(&row(&rec)[COLUMNS - 6..], &[1.5, 2.5, 3.5, 4.5, 5.5, 6.5]);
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

    /// A disk that takes a while for every write.
    #[derive(Debug, Default)]
    struct Slow(Vec<u8>);

    impl Write for Slow {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            std::thread::sleep(std::time::Duration::from_millis(20));
            self.0.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn rows_the_caller_formats_while_the_thread_is_behind_keep_their_place() {
        let n = 3 * QUEUED_BLOCKS * CHUNK_ROWS + 7;
        let mut same = CsvWriter::new(Vec::new()).unwrap();
        let mut logged = CsvLogger::new(Slow::default()).unwrap();
        for k in 0..n {
            same.write(&record(k)).unwrap();
            logged.write(&record(k)).unwrap();
        }
        assert!(logged.formatted_here > 0, "the caller never had to format: the test does not test that path");
        let same = same.finish().unwrap();
        let logged = logged.finish().unwrap().0;
        assert!(logged == same, "blocks came out of order");
    }

    #[test]
    fn every_row_is_written_as_zmij_writes_each_value() {
        let mut runner = proptest::test_runner::TestRunner::default();
        let rows = proptest::collection::vec(proptest::collection::vec(proptest::num::f32::ANY, COLUMNS), 1..10);
        runner
            .run(&rows, |rows| {
                let mut f = RowFormatter::new();
                for v in rows {
                    let mut text = Vec::new();
                    f.format(&v.clone().try_into().unwrap(), &mut text);
                    let want: Vec<String> = v.iter().map(|x| zmij::Buffer::new().format(*x).to_string()).collect();
                    proptest::prop_assert_eq!(String::from_utf8(text).unwrap(), want.join(",") + "\n");
                }
                Ok(())
            })
            .unwrap();
        // Texts of every length class `put` handles, and the values that are not finite.
        let edge = [0.0, -0.0, 1.0, -1.5, 1e-7, -1.2345679e-38, f32::MIN, f32::MAX, 1.234568e15, -0.000012345679];
        let mut row = [f32::NAN; COLUMNS];
        row[..edge.len()].copy_from_slice(&edge);
        row[COLUMNS - 2] = f32::INFINITY;
        row[COLUMNS - 1] = f32::NEG_INFINITY;
        let mut text = Vec::new();
        RowFormatter::new().format(&row, &mut text);
        let text = String::from_utf8(text).unwrap();
        let cols: Vec<&str> = text.trim_end().split(',').collect();
        assert_eq!(cols.len(), COLUMNS);
        for (c, v) in cols.iter().zip(&row) {
            let back: f32 = c.parse().unwrap();
            assert!(back == *v || (back.is_nan() && v.is_nan()), "{c} does not read back as {v}");
        }
        assert_eq!(&cols[COLUMNS - 3..], ["NaN", "inf", "-inf"]);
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
