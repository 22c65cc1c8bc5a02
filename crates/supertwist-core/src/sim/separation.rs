//! A swarm's vehicles against each other: which pairs collide, and how close any two came.
//!
//! Each vehicle is a flat cylinder around its centre, of its rotor disc's radius ([`Body::radius_m`]) and
//! [`DISC_HEIGHT_M`] tall, upright whatever its attitude. Two vehicles collide when their cylinders overlap — the
//! horizontal distance of their centres is below the sum of their radii and the vertical one below
//! [`DISC_HEIGHT_M`] — and at least one of them is in the air (vehicles standing where they were placed do not
//! collide; a wreck lying on the ground does, with one that lands on it). A pair collides once per contact: it must
//! part before it can collide again.
//!
//! The minimum separation is the smallest distance between the centres of two vehicles both in the air, sampled
//! every [`SEPARATION_EVERY`] checks.
//!
//! Cost: the vehicles are kept sorted by north position (an insertion sort of the last tick's order, nearly linear
//! for vehicles that move a little per tick) and each is compared only with those ahead of it within a window —
//! the largest collision distance for collisions, the smallest separation seen so far for the separation — so a
//! tick costs about one comparison per vehicle and neighbour in the window, not one per pair.

use nalgebra::Vector3;

/// Height of the cylinder a vehicle occupies (m): two vehicles whose centres are closer than this vertically and
/// whose rotor discs overlap horizontally collide.
pub const DISC_HEIGHT_M: f64 = 0.2;

/// The minimum separation is sampled every this many checks (every 10 ms at 1 kHz).
pub const SEPARATION_EVERY: u64 = 10;

/// One vehicle, as the check sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Its centre in the swarm's shared frame (NWU, m): its home's offset plus its true position.
    pub position: Vector3<f64>,
    /// Its rotor disc's radius: the centre to the tip of the farthest propeller (m).
    pub radius_m: f64,
    /// In the air (the land detector does not say on the ground).
    pub airborne: bool,
}

/// The running check of a swarm.
#[derive(Debug, Clone, Default)]
pub struct Separation {
    /// The vehicles' indices, sorted by north position at the last check.
    order: Vec<usize>,
    /// The vehicles in the air, sorted by north position (rebuilt when the separation is sampled).
    airborne: Vec<usize>,
    /// Pairs in contact at the last check, (lower index, higher index), sorted.
    contact: Vec<(usize, usize)>,
    next_contact: Vec<(usize, usize)>,
    /// The smallest separation seen and its pair.
    min: Option<(f64, usize, usize)>,
    collisions: u64,
    checks: u64,
}

impl Separation {
    /// A check with nothing seen yet.
    pub fn new() -> Separation {
        Separation::default()
    }

    /// Checks `bodies` (the same vehicles, in the same order, at every call): appends to `hits` each pair that came
    /// into contact now, and samples the separation when it is due.
    pub fn check(&mut self, bodies: &[Body], hits: &mut Vec<(usize, usize)>) {
        if self.order.len() != bodies.len() {
            self.order = (0..bodies.len()).collect();
        }
        sort_by_north(&mut self.order, bodies);
        let reach = bodies.iter().map(|b| b.radius_m).fold(0.0, f64::max) * 2.0;
        self.next_contact.clear();
        for (k, &i) in self.order.iter().enumerate() {
            let a = &bodies[i];
            for &j in &self.order[k + 1..] {
                let b = &bodies[j];
                if b.position.x - a.position.x >= reach {
                    break;
                }
                if !(a.airborne || b.airborne) {
                    continue;
                }
                let d = b.position - a.position;
                let r = a.radius_m + b.radius_m;
                if d.z.abs() < DISC_HEIGHT_M && d.x * d.x + d.y * d.y < r * r {
                    self.next_contact.push((i.min(j), i.max(j)));
                }
            }
        }
        self.next_contact.sort_unstable();
        for pair in &self.next_contact {
            if self.contact.binary_search(pair).is_err() {
                hits.push(*pair);
                self.collisions += 1;
            }
        }
        std::mem::swap(&mut self.contact, &mut self.next_contact);
        if self.checks.is_multiple_of(SEPARATION_EVERY) {
            self.sample(bodies);
        }
        self.checks += 1;
    }

    /// The separation of the vehicles in the air now, against the smallest seen.
    fn sample(&mut self, bodies: &[Body]) {
        self.airborne.clear();
        self.airborne.extend(self.order.iter().copied().filter(|&i| bodies[i].airborne));
        for (k, &i) in self.airborne.iter().enumerate() {
            let a = bodies[i].position;
            for &j in &self.airborne[k + 1..] {
                let b = bodies[j].position;
                let window = self.min.map_or(f64::INFINITY, |m| m.0);
                if b.x - a.x >= window {
                    break;
                }
                let d = (b - a).norm();
                if d < window {
                    self.min = Some((d, i.min(j), i.max(j)));
                }
            }
        }
    }

    /// The smallest distance between two vehicles in the air so far (m), and the pair; none before two have flown
    /// at once.
    pub fn min_separation(&self) -> Option<(f64, usize, usize)> {
        self.min
    }

    /// Collisions so far (pairs coming into contact).
    pub fn collisions(&self) -> u64 {
        self.collisions
    }
}

/// Sorts `order` by the bodies' north position: an insertion sort, nearly linear for last tick's order.
fn sort_by_north(order: &mut [usize], bodies: &[Body]) {
    for k in 1..order.len() {
        let v = order[k];
        let x = bodies[v].position.x;
        let mut m = k;
        while m > 0 && bodies[order[m - 1]].position.x > x {
            order[m] = order[m - 1];
            m -= 1;
        }
        order[m] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform draws in [0, 1) from a xorshift generator seeded with `seed`.
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn body(x: f64, y: f64, z: f64, airborne: bool) -> Body {
        Body { position: Vector3::new(x, y, z), radius_m: 0.37, airborne }
    }

    #[test]
    fn overlapping_discs_collide_once_per_contact() {
        let mut s = Separation::new();
        let mut hits = Vec::new();
        let apart = [body(0.0, 0.0, 5.0, true), body(1.0, 0.0, 5.0, true), body(50.0, 0.0, 5.0, true)];
        s.check(&apart, &mut hits);
        assert!(hits.is_empty());
        let close = [body(0.0, 0.0, 5.0, true), body(0.7, 0.0, 5.0, true), body(50.0, 0.0, 5.0, true)];
        s.check(&close, &mut hits);
        assert_eq!(hits, vec![(0, 1)]);
        // Still in contact: no new collision.
        s.check(&close, &mut hits);
        assert_eq!(hits.len(), 1);
        s.check(&apart, &mut hits);
        s.check(&close, &mut hits);
        assert_eq!(hits, vec![(0, 1), (0, 1)]);
        assert_eq!(s.collisions(), 2);
    }

    #[test]
    fn discs_at_different_heights_or_both_on_the_ground_do_not_collide() {
        let mut s = Separation::new();
        let mut hits = Vec::new();
        s.check(&[body(0.0, 0.0, 5.0, true), body(0.1, 0.1, 5.3, true)], &mut hits);
        s.check(&[body(0.0, 0.0, 0.0, false), body(0.1, 0.0, 0.0, false)], &mut hits);
        assert!(hits.is_empty());
        // One in the air coming down on one on the ground does.
        s.check(&[body(0.0, 0.0, 0.1, true), body(0.1, 0.0, 0.0, false)], &mut hits);
        assert_eq!(hits, vec![(0, 1)]);
    }

    #[test]
    fn the_minimum_separation_is_that_of_the_closest_pair_in_the_air() {
        let mut s = Separation::new();
        let mut hits = Vec::new();
        assert_eq!(s.min_separation(), None);
        // Sorted out of order on purpose; the grounded pair is closer but does not count.
        let bodies = [
            body(30.0, 0.0, 10.0, true),
            body(0.0, 0.0, 10.0, true),
            body(0.0, 4.0, 13.0, true),
            body(60.0, 0.0, 0.0, false),
            body(60.0, 1.0, 0.0, false),
        ];
        s.check(&bodies, &mut hits);
        let (d, i, j) = s.min_separation().unwrap();
        assert!((d - 5.0).abs() < 1e-12, "{d}");
        assert_eq!((i, j), (1, 2));
        // Against a brute force over many random layouts.
        let mut next = uniform(0x1234_5678);
        for _ in 0..50 {
            let bodies: Vec<Body> =
                (0..40).map(|_| body(next() * 100.0, next() * 100.0, next() * 20.0, true)).collect();
            let mut s = Separation::new();
            s.check(&bodies, &mut hits);
            let mut best = f64::INFINITY;
            for a in 0..bodies.len() {
                for b in a + 1..bodies.len() {
                    best = best.min((bodies[a].position - bodies[b].position).norm());
                }
            }
            assert_eq!(s.min_separation().unwrap().0, best);
        }
    }

    #[test]
    fn the_collision_check_finds_every_overlapping_pair() {
        let mut next = uniform(0x9e37_79b9);
        for _ in 0..20 {
            let bodies: Vec<Body> = (0..200).map(|_| body(next() * 10.0, next() * 10.0, next() * 0.5, true)).collect();
            let mut hits = Vec::new();
            Separation::new().check(&bodies, &mut hits);
            let mut brute = Vec::new();
            for a in 0..bodies.len() {
                for b in a + 1..bodies.len() {
                    let d = bodies[b].position - bodies[a].position;
                    if d.z.abs() < DISC_HEIGHT_M && d.x.hypot(d.y) < 0.74 {
                        brute.push((a, b));
                    }
                }
            }
            hits.sort_unstable();
            assert_eq!(hits, brute);
        }
    }
}
