//! A swarm's vehicles (`sitl --vehicles N|FILE`): how many, and what each flies, where it stands and which seed
//! it draws from.
//!
//! `--vehicles N` flies N copies of what the command line says, placed on a square grid [`DEFAULT_SPACING_M`]
//! apart (vehicle k at row k / c, column k mod c, c = ⌈√N⌉, rows north and columns east of the home). A file
//! gives groups of vehicles their own settings:
//!
//! ```toml
//! vehicles = 20            # how many
//! seed = 7                 # the swarm's seed [default: --seed, else the world's, else 0]
//! spacing_m = 3.0          # the grid [default 3 m]
//!
//! [[vehicle]]              # a group: every vehicle, or `index = 3`, or `range = [0, 9]` (inclusive)
//! range = [0, 9]
//! airframe = "../sitl/x500.toml"
//! controller = "pid"
//! world = "realistic"      # ideal, realistic, or a world file
//! mission = "../mission/survey.plan"
//! offset_m = [30.0, 0.0]   # north, east of the swarm's home: the group's first vehicle; the rest on the grid
//! # home = [47.3979, 8.5461, 488.0]  # or the group's first vehicle's home itself
//! # seed = 11              # the group's seed (each vehicle's own is drawn from it and its index)
//! ```
//!
//! Later groups override earlier ones key by key. Paths are relative to the file. Every vehicle's seed is its own:
//! drawn from the swarm's (or its group's) seed and its index ([`vehicle_seed`]), never shared. A mission is flown
//! from each vehicle's own home: its items are moved by the vehicle's offset from the swarm's home
//! ([`crate::mission::moved`]), so a swarm flying one plan flies it side by side, and a vehicle at the swarm's home
//! flies it as given, as a lone vehicle does.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::Deserialize;

use crate::config::{AirframeFile, ConfigError};
use crate::control::ControllerKind;
use crate::geo::GeoHome;
use crate::mission::{Fence, MissionFile, Rally, moved};
use crate::world::WorldSpec;

/// Grid spacing of vehicles the daemon places (m).
pub const DEFAULT_SPACING_M: f64 = 3.0;

/// The most vehicles one run flies in PX4's layout. Beyond [`MAX_SYSTEMS`] their system ids repeat (MAVLink's are
/// one byte), so a ground station on the shared remote port 14550 can no longer tell them apart: for load tests.
pub const MAX_VEHICLES: usize = 1000;

/// The most vehicles with a system id each (1–254; 255 is the ground station's by convention).
pub const MAX_SYSTEMS: usize = 254;

/// `--vehicles`: a count, or a file.
#[derive(Debug, Clone, PartialEq)]
pub enum VehiclesArg {
    /// N copies of the command line's vehicle.
    Count(usize),
    /// A swarm file.
    File(PathBuf),
}

impl FromStr for VehiclesArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.parse::<usize>() {
            Ok(n) if (1..=MAX_VEHICLES).contains(&n) => Ok(VehiclesArg::Count(n)),
            Ok(n) => Err(format!("{n} vehicles: expected 1 to {MAX_VEHICLES}, or a swarm file (TOML)")),
            Err(_) if s.trim().is_empty() => Err("expected a number of vehicles or a swarm file".into()),
            Err(_) => Ok(VehiclesArg::File(PathBuf::from(s))),
        }
    }
}

/// A swarm file, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SwarmFile {
    vehicles: usize,
    seed: Option<u64>,
    spacing_m: Option<f64>,
    #[serde(default)]
    vehicle: Vec<Group>,
}

/// A `[[vehicle]]` group, as written.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Group {
    index: Option<usize>,
    range: Option<[usize; 2]>,
    airframe: Option<PathBuf>,
    controller: Option<String>,
    world: Option<PathBuf>,
    seed: Option<u64>,
    offset_m: Option<[f64; 2]>,
    home: Option<[f64; 3]>,
    mission: Option<PathBuf>,
}

/// What every vehicle flies unless a swarm file says otherwise: the command line's.
#[derive(Debug, Clone)]
pub struct Defaults {
    /// The airframe.
    pub airframe: AirframeFile,
    /// The controller.
    pub controller: ControllerKind,
    /// The world (its seed is the swarm's, unless `seed` is given).
    pub world: WorldSpec,
    /// The swarm's home: the origin of its shared frame.
    pub home: GeoHome,
    /// The mission (`--mission`).
    pub mission: Option<MissionFile>,
    /// `--seed`, if given.
    pub seed: Option<u64>,
}

/// One vehicle of a swarm, planned.
#[derive(Debug, Clone)]
pub struct Planned {
    /// Its index (0-based).
    pub index: usize,
    /// Its airframe.
    pub airframe: AirframeFile,
    /// Its controller.
    pub controller: ControllerKind,
    /// Its world, with its own seed.
    pub world: WorldSpec,
    /// Its home.
    pub home: GeoHome,
    /// Its home north and east of the swarm's (m).
    pub offset_ne_m: [f64; 2],
    /// Its mission, moved to its home.
    pub mission: Option<MissionFile>,
}

/// The seed of vehicle `index` of a swarm seeded with `seed`: SplitMix64's output for the pair, so that every
/// vehicle draws its own noise and turbulence, and neighbouring indices or seeds give unrelated streams.
pub fn vehicle_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed.wrapping_add((index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Where the `k`-th of `n` vehicles stands on a square grid `spacing` apart: metres north and east of its first.
pub fn grid_offset(k: usize, n: usize, spacing: f64) -> [f64; 2] {
    let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
    [(k / cols) as f64 * spacing, (k % cols) as f64 * spacing]
}

/// The vehicles `arg` asks for, each with what it flies.
///
/// # Errors
///
/// A swarm file that cannot be read or parsed, or whose key is out of range (naming the file and the key); a
/// group's airframe, world or mission file that does not load.
pub fn plan(arg: &VehiclesArg, defaults: &Defaults) -> Result<Vec<Planned>, ConfigError> {
    let (file, path) = match arg {
        VehiclesArg::Count(n) => {
            (SwarmFile { vehicles: *n, seed: None, spacing_m: None, vehicle: Vec::new() }, Path::new(""))
        }
        VehiclesArg::File(p) => (crate::config::load_toml::<SwarmFile>(p)?, p.as_path()),
    };
    let invalid = |key: String, expected: String| ConfigError::Invalid { file: path.to_path_buf(), key, expected };
    let n = file.vehicles;
    if !(1..=MAX_VEHICLES).contains(&n) {
        return Err(invalid("vehicles".into(), format!("1 to {MAX_VEHICLES} (found {n})")));
    }
    let spacing = file.spacing_m.unwrap_or(DEFAULT_SPACING_M);
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(invalid("spacing_m".into(), format!("a distance > 0 m (found {spacing})")));
    }
    let swarm_seed = file.seed.or(defaults.seed).or(defaults.world.seed).unwrap_or(0);
    let base = path.parent().unwrap_or(Path::new(""));
    let resolve =
        |p: &Path| if p.is_absolute() || base.as_os_str().is_empty() { p.to_path_buf() } else { base.join(p) };

    // Each vehicle's settings: the defaults, then each group that covers it, key by key.
    #[derive(Clone)]
    struct Slot {
        airframe: Option<PathBuf>,
        controller: Option<(String, String)>,
        world: Option<PathBuf>,
        mission: Option<PathBuf>,
        /// The seed it draws from, the group's first index and its place in the group, if a group set one.
        seed: Option<(u64, usize)>,
        /// The origin it is placed from (north, east) and its place in the group, with the group's size.
        origin: Option<([f64; 2], usize, usize)>,
    }
    let mut slots =
        vec![Slot { airframe: None, controller: None, world: None, mission: None, seed: None, origin: None }; n];
    for (g, group) in file.vehicle.iter().enumerate() {
        let key = |k: &str| format!("vehicle[{g}].{k}");
        let (lo, hi) = match (group.index, group.range) {
            (Some(_), Some(_)) => return Err(invalid(key("range"), "either `index` or `range`, not both".into())),
            (Some(i), None) => (i, i),
            (None, Some([a, b])) => (a, b),
            (None, None) => (0, n - 1),
        };
        if lo > hi || hi >= n {
            let k = if group.index.is_some() { "index" } else { "range" };
            return Err(invalid(key(k), format!("vehicles within 0..={} (found {lo}..={hi})", n - 1)));
        }
        if group.offset_m.is_some() && group.home.is_some() {
            return Err(invalid(key("home"), "either `offset_m` or `home`, not both".into()));
        }
        let origin = match (group.offset_m, group.home) {
            (Some([north, east]), None) => {
                if !(north.is_finite() && east.is_finite()) {
                    return Err(invalid(key("offset_m"), "[north, east] in m, finite".into()));
                }
                Some([north, east])
            }
            (None, Some([lat, lon, _alt])) => {
                if !((-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)) {
                    return Err(invalid(key("home"), "[lat, lon, alt] with |lat| <= 90, |lon| <= 180".into()));
                }
                let local = defaults.home.to_local(lat, lon);
                Some([local.x, -local.y])
            }
            _ => None,
        };
        if let Some(c) = &group.controller
            && c.parse::<ControllerKind>().is_err()
        {
            let names: Vec<&str> = crate::control::CONTROLLERS.iter().map(|c| c.name).collect();
            return Err(invalid(key("controller"), format!("one of {} (found `{c}`)", names.join(", "))));
        }
        for (k, slot) in slots[lo..=hi].iter_mut().enumerate() {
            if let Some(p) = &group.airframe {
                slot.airframe = Some(resolve(p));
            }
            if let Some(c) = &group.controller {
                slot.controller = Some((c.clone(), key("controller")));
            }
            if let Some(p) = &group.world {
                // A world's name (ideal, realistic) is not a path.
                let named = p.to_str().and_then(crate::world::Base::from_name).is_some();
                slot.world = Some(if named { p.clone() } else { resolve(p) });
            }
            if let Some(p) = &group.mission {
                slot.mission = Some(resolve(p));
            }
            if let Some(s) = group.seed {
                slot.seed = Some((s, k));
            }
            if let Some(o) = origin {
                slot.origin = Some((o, k, hi - lo + 1));
            }
        }
    }

    // Files are loaded once however many vehicles fly them.
    let mut airframes: Vec<(PathBuf, AirframeFile)> = Vec::new();
    let mut worlds: Vec<(PathBuf, WorldSpec)> = Vec::new();
    let mut missions: Vec<(PathBuf, MissionFile)> = Vec::new();
    let mut planned = Vec::with_capacity(n);
    for (index, slot) in slots.into_iter().enumerate() {
        let airframe = match &slot.airframe {
            Some(p) => cached(&mut airframes, p, crate::config::load_airframe)?,
            None => defaults.airframe.clone(),
        };
        let controller = match &slot.controller {
            Some((c, _)) => c.parse().expect("checked above"),
            None => defaults.controller,
        };
        let mut world = match &slot.world {
            Some(p) => cached(&mut worlds, p, crate::config::world_arg)?,
            None => defaults.world.clone(),
        };
        // A lone vehicle keeps the seed it was given; a swarm's vehicles each draw their own.
        world.seed = Some(match slot.seed {
            Some((s, k)) => vehicle_seed(s, k),
            None if n == 1 => swarm_seed,
            None => vehicle_seed(swarm_seed, index),
        });
        let offset_ne_m = match slot.origin {
            Some(([north, east], k, size)) => {
                let [dn, de] = grid_offset(k, size, spacing);
                [north + dn, east + de]
            }
            None => grid_offset(index, n, spacing),
        };
        let home = offset_home(&defaults.home, offset_ne_m);
        let mission_file = match &slot.mission {
            Some(p) => Some(cached(&mut missions, p, |p| {
                crate::mission::load(p).map_err(|e| ConfigError::Invalid {
                    file: p.to_path_buf(),
                    key: "mission".into(),
                    expected: e.to_string(),
                })
            })?),
            None => defaults.mission.clone(),
        };
        let mission = match mission_file {
            Some(m) => {
                // Moved by the vehicle's offset from the swarm's home: vehicle 0 flies the plan as a lone vehicle does.
                let from = defaults.home;
                // The fence and rally points move with the mission; moved, they are what they were, checked again.
                let bad = |what: &str, e: crate::mission::MissionError| {
                    invalid(format!("vehicle {index}: {what}"), format!("a {what} valid at the vehicle's home: {e}"))
                };
                let fence = Fence::from_items(moved(m.fence.items(), &from, &home)).map_err(|e| bad("geofence", e))?;
                let rally = Rally::from_items(moved(m.rally.items(), &from, &home)).map_err(|e| bad("rally", e))?;
                let items = moved(&m.mission.items, &from, &home);
                Some(MissionFile { mission: crate::mission::Mission { items }, fence, rally, home: Some(home), ..m })
            }
            None => None,
        };
        planned.push(Planned { index, airframe, controller, world, home, offset_ne_m, mission });
    }
    Ok(planned)
}

/// `home` moved `offset_ne_m` (north, east; m), at the same altitude.
pub fn offset_home(home: &GeoHome, [north, east]: [f64; 2]) -> GeoHome {
    if north == 0.0 && east == 0.0 {
        return *home;
    }
    let (lat_deg, lon_deg) = home.to_geo(&nalgebra::Vector3::new(north, -east, 0.0));
    GeoHome { lat_deg, lon_deg, alt_m: home.alt_m }
}

/// The value loaded from `path`, once: from `cache`, or by `load` (and then cached).
fn cached<T: Clone>(
    cache: &mut Vec<(PathBuf, T)>,
    path: &Path,
    load: impl FnOnce(&Path) -> Result<T, ConfigError>,
) -> Result<T, ConfigError> {
    if let Some((_, v)) = cache.iter().find(|(p, _)| p == path) {
        return Ok(v.clone());
    }
    let v = load(path)?;
    cache.push((path.to_path_buf(), v.clone()));
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn defaults() -> Defaults {
        let airframe =
            crate::config::load_airframe(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../sitl/x500.toml")))
                .unwrap();
        Defaults {
            airframe,
            controller: ControllerKind::StSmc,
            world: WorldSpec::realistic(),
            home: GeoHome::default(),
            mission: None,
            seed: None,
        }
    }

    fn file(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("swarm.toml");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn every_vehicle_draws_its_own_seed_and_stands_on_the_grid() {
        let p = plan(&VehiclesArg::Count(10), &defaults()).unwrap();
        assert_eq!(p.len(), 10);
        let mut seeds: Vec<u64> = p.iter().map(|v| v.world.seed.unwrap()).collect();
        seeds.sort_unstable();
        seeds.dedup();
        assert_eq!(seeds.len(), 10, "seeds are never shared");
        // Four columns for ten vehicles, 3 m apart.
        assert_eq!(p[0].offset_ne_m, [0.0, 0.0]);
        assert_eq!(p[3].offset_ne_m, [0.0, 9.0]);
        assert_eq!(p[5].offset_ne_m, [3.0, 3.0]);
        // The home moves with the offset: 3 m north is 3 m north.
        let local = GeoHome::default().to_local(p[5].home.lat_deg, p[5].home.lon_deg);
        assert!((local.x - 3.0).abs() < 1e-6 && (local.y + 3.0).abs() < 1e-6, "{local:?}");
        // A lone vehicle keeps the seed it was given.
        let one = plan(&VehiclesArg::Count(1), &Defaults { seed: Some(5), ..defaults() }).unwrap();
        assert_eq!(one[0].world.seed, Some(5));
        assert_eq!(one[0].home, GeoHome::default());
    }

    #[test]
    fn groups_override_key_by_key_and_paths_are_the_files() {
        let (_dir, path) = file(
            "vehicles = 6\nseed = 3\n[[vehicle]]\ncontroller = \"pid\"\n[[vehicle]]\nrange = [2, 3]\n\
             controller = \"ast-smc\"\noffset_m = [100.0, 50.0]\n[[vehicle]]\nindex = 5\nworld = \"ideal\"\nseed = 9\n",
        );
        let p = plan(&VehiclesArg::File(path), &defaults()).unwrap();
        let kinds: Vec<&str> = p.iter().map(|v| v.controller.name()).collect();
        assert_eq!(kinds, ["pid", "pid", "ast-smc", "ast-smc", "pid", "pid"]);
        assert_eq!(p[2].offset_ne_m, [100.0, 50.0]);
        assert_eq!(p[3].offset_ne_m, [100.0, 53.0]);
        assert!(p[5].world.is_ideal() && !p[4].world.is_ideal());
        assert_eq!(p[5].world.seed, Some(vehicle_seed(9, 0)));
        assert_eq!(p[4].world.seed, Some(vehicle_seed(3, 4)));
    }

    #[test]
    fn a_bad_swarm_file_names_the_file_the_key_and_what_was_expected() {
        let cases = [
            ("vehicles = 4\n[[vehicle]]\nrange = [2, 4]\n", "vehicle[0].range", "0..=3"),
            ("vehicles = 4\n[[vehicle]]\ncontroller = \"lqr\"\n", "vehicle[0].controller", "st-smc"),
            ("vehicles = 0\n", "vehicles", "1 to 1000"),
            ("vehicles = 2\nspacing_m = -1\n", "spacing_m", "> 0"),
            ("vehicles = 2\n[[vehicle]]\ncolour = \"red\"\n", "vehicle[0]", "colour"),
            ("vehicles = 2\n[[vehicle]]\nindex = 0\nrange = [0, 1]\n", "vehicle[0].range", "not both"),
        ];
        for (text, key, expected) in cases {
            let (_dir, path) = file(text);
            let e = plan(&VehiclesArg::File(path.clone()), &defaults()).unwrap_err().to_string();
            assert!(e.contains(&path.display().to_string()), "{e}");
            assert!(e.contains(key), "{text}: {e}");
            assert!(e.contains(expected), "{text}: {e}");
        }
        assert!("0".parse::<VehiclesArg>().is_err());
        assert!("1001".parse::<VehiclesArg>().is_err());
        assert_eq!("12".parse::<VehiclesArg>(), Ok(VehiclesArg::Count(12)));
    }

    #[test]
    fn a_mission_is_flown_from_each_vehicles_home() {
        let plan_path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../mission/survey.plan"));
        let m = crate::mission::load(plan_path).unwrap();
        let d = Defaults { home: m.home.unwrap(), mission: Some(m.clone()), ..defaults() };
        let p = plan(&VehiclesArg::Count(4), &d).unwrap();
        for v in &p {
            let moved = v.mission.as_ref().unwrap();
            for (a, b) in m.mission.items.iter().zip(&moved.mission.items) {
                if a.x.is_finite() && a.frame != crate::mission::frame::MISSION {
                    let la = d.home.to_local(a.x, a.y);
                    let lb = v.home.to_local(b.x, b.y);
                    assert!((la - lb).norm() < 1e-3, "item keeps its place relative to home: {la:?} {lb:?}");
                }
            }
        }
    }
}
