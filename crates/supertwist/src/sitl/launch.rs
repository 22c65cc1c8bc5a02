//! Setting up a swarm run (`sitl --vehicles N|FILE`): the vehicles planned ([`super::swarm`]), their records,
//! data directories and signing, and their sockets bound in the layout asked for, with the lines that tell a user
//! how to connect.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use super::swarm::{self, Defaults, MAX_SYSTEMS, Planned, VehiclesArg};
use super::{Links, SitlConfig, Speed, VehicleSpec};
use crate::autopilot::VehicleConfig;
use crate::config::ConfigError;
use crate::link::{
    API_BIND_PORT, API_REMOTE_PORT, BoundLink, GCS_BIND_PORT, GCS_REMOTE_PORT, LinkError, LinkRole, LinkSpec,
};
use crate::signing::{SigningKey, SigningSetup};
use crate::sim::Rates;

/// Vehicles from which PX4's API ports overlap: vehicle i's API link sends to 14540 + i, which from i = 40 on is
/// the API port vehicle i − 40 binds (14580 + (i − 40)).
pub const API_OVERLAP: usize = (API_BIND_PORT - API_REMOTE_PORT) as usize;

/// Vehicles from which a swarm, by default, is stepped on every core. Below it one thread keeps real time on the
/// 2-core machine and costs less: the pool's threads spin while they wait for the next tick (500 vehicles at
/// `--speed 1`: one thread 1.01 CPU s per simulated s with the writer, at 1.00× real time in most runs and 0.97× in
/// the VM's slow spells; two threads 1.49, at 1.00×). From 300 the second core is that margin.
pub const AUTO_THREADS_FROM: usize = 300;

/// How a swarm's links are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// PX4's multi-instance ports: vehicle i binds 18570 + i (GCS, to 14550) and 14580 + i (API, to 14540 + i).
    #[default]
    Px4,
    /// Every vehicle on one set of links (PX4's two defaults, or the `--mavlink` URLs), told apart by system id.
    Shared,
}

impl FromStr for Layout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "px4" => Ok(Layout::Px4),
            "shared" => Ok(Layout::Shared),
            _ => Err(format!("`{s}`: expected px4 (each vehicle its own ports) or shared (one set of ports)")),
        }
    }
}

impl fmt::Display for Layout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Layout::Px4 => "px4",
            Layout::Shared => "shared",
        })
    }
}

/// What the command line says about a swarm run.
#[derive(Debug, Clone)]
pub struct SwarmArgs {
    /// `--vehicles`.
    pub vehicles: VehiclesArg,
    /// `--layout`.
    pub layout: Layout,
    /// `--no-api`: the GCS link only.
    pub no_api: bool,
    /// `--instance`: the first vehicle's instance (system id 1 + instance, ports offset by it).
    pub instance: u16,
    /// `--mavlink` URLs (the shared layout's links instead of PX4's two).
    pub mavlink: Vec<LinkSpec>,
    /// In PX4's layout, each vehicle's own links in place of PX4's ports, one set per vehicle (empty: PX4's ports).
    /// The Python package's in-process SITL binds free ports this way.
    pub per_vehicle: Vec<Vec<LinkSpec>>,
    /// `--log-dir`: each vehicle's records in `vehicle-NNN/` under it.
    pub log_dir: Option<PathBuf>,
    /// `--data-dir`: each vehicle's data in `vehicle-NNN/` under it.
    pub data_dir: Option<PathBuf>,
    /// `--signing-key`, loaded: every vehicle's.
    pub signing_key: Option<SigningKey>,
    /// `--auto-start` (vehicles with a mission).
    pub auto_start: bool,
    /// `--exit-on-land`.
    pub exit_on_land: bool,
    /// `--speed`.
    pub speed: Speed,
    /// `--sim-threads`: threads stepping the vehicles (0: one below [`AUTO_THREADS_FROM`] vehicles, every core
    /// from there).
    pub sim_threads: usize,
    /// The control and physics rates.
    pub rates: Rates,
    /// What every vehicle flies unless the swarm file says otherwise.
    pub defaults: Defaults,
}

/// A swarm run, set up: its configuration, its bound sockets, and how to connect.
#[derive(Debug)]
pub struct Launch {
    /// The vehicles and the pace.
    pub config: SitlConfig,
    /// The sockets.
    pub links: Links,
    /// What to print: the vehicles, the layout and the commands that attach a client.
    pub help: String,
}

/// Why a swarm run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The swarm file or a file it names.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A socket.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A vehicle's mission that it would refuse.
    #[error("vehicle {index}: {why}")]
    Mission {
        /// The vehicle.
        index: usize,
        /// Why.
        why: String,
    },
    /// A vehicle's data directory.
    #[error("{}: {why}", path.display())]
    Data {
        /// The directory.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// Options that do not go together.
    #[error("{0}")]
    Options(String),
}

/// The folder of vehicle `index` (0-based) under a swarm's log or data directory: `vehicle-001` for the first.
pub fn vehicle_folder(root: &Path, index: usize) -> PathBuf {
    root.join(format!("vehicle-{:03}", index + 1))
}

/// The system id of vehicle `index` of a swarm whose first vehicle is `instance`: 1 + instance + index, repeating
/// after [`MAX_SYSTEMS`] (a swarm that large is for load tests; see [`swarm::MAX_VEHICLES`]).
pub fn system_id(instance: u16, index: usize) -> u8 {
    (1 + (usize::from(instance) + index) % MAX_SYSTEMS) as u8
}

/// Plans the swarm, opens each vehicle's data directory and binds the sockets.
///
/// # Errors
///
/// A swarm file or a file it names that cannot be used; options that do not go together (too many vehicles for
/// the layout, `--mavlink` with PX4's layout of several vehicles, PX4's API ports past [`API_OVERLAP`] vehicles);
/// a mission a vehicle would refuse; a data directory that cannot be used; a port that cannot be bound.
pub fn launch(args: SwarmArgs) -> Result<Launch, LaunchError> {
    let planned = swarm::plan(&args.vehicles, &args.defaults)?;
    let n = planned.len();
    let first = usize::from(args.instance);
    match args.layout {
        Layout::Shared if n > MAX_SYSTEMS => {
            return Err(LaunchError::Options(format!(
                "{n} vehicles on shared links: at most {MAX_SYSTEMS}, one system id each"
            )));
        }
        Layout::Px4 if n > 1 && !args.mavlink.is_empty() => {
            return Err(LaunchError::Options(
                "--mavlink gives one set of links: with several vehicles use --layout shared".into(),
            ));
        }
        Layout::Px4 if !args.no_api && n > API_OVERLAP && args.per_vehicle.is_empty() => {
            return Err(LaunchError::Options(format!(
                "{n} vehicles in PX4's layout: from vehicle {API_OVERLAP} on, a vehicle's API link would send to \
                 another's API port (14540 + i = 14580 + i - {API_OVERLAP}, as in PX4); use --no-api (the GCS link \
                 only) or --layout shared"
            )));
        }
        _ => {}
    }
    if !args.per_vehicle.is_empty() && (args.layout != Layout::Px4 || args.per_vehicle.len() != n) {
        return Err(LaunchError::Options(format!(
            "links for {} vehicles given, in PX4's layout of {n} vehicles: expected one set per vehicle",
            args.per_vehicle.len()
        )));
    }
    if args.layout == Layout::Px4 && args.per_vehicle.is_empty() && first + n > 65_535 - usize::from(GCS_BIND_PORT) {
        return Err(LaunchError::Options(format!("{n} vehicles from instance {first}: no ports left")));
    }
    let mut vehicles = Vec::with_capacity(n);
    for p in planned {
        vehicles.push(vehicle_spec(&args, p, n)?);
    }
    let keep = |specs: Vec<LinkSpec>| -> Vec<LinkSpec> {
        specs.into_iter().filter(|s| !(args.no_api && s.role == LinkRole::Api)).collect()
    };
    let (links, help) = match args.layout {
        Layout::Px4 => {
            let mut sets = Vec::with_capacity(n);
            for i in 0..n {
                let instance = u16::try_from(first + i).unwrap_or(u16::MAX);
                let specs = if let Some(own) = args.per_vehicle.get(i) {
                    own.clone()
                } else if n == 1 && !args.mavlink.is_empty() {
                    args.mavlink.clone()
                } else {
                    LinkSpec::defaults(instance)
                };
                sets.push(BoundLink::bind_all(keep(specs))?);
            }
            let help = px4_help(&vehicles, &sets, args.no_api);
            (Links::PerVehicle(sets), help)
        }
        Layout::Shared => {
            let specs = if args.mavlink.is_empty() { LinkSpec::defaults(args.instance) } else { args.mavlink.clone() };
            let set = BoundLink::bind_all(keep(specs))?;
            let help = shared_help(&vehicles, &set);
            (Links::Shared(set), help)
        }
    };
    let help = if n > 1 {
        format!(
            "(the world above is the command line's: each of the {n} vehicles draws its own seed from the swarm's, and a \
             swarm file's groups may fly their own airframe, controller and world)\n{help}"
        )
    } else {
        help
    };
    let swarm_dir = if n > 1 { args.log_dir.clone() } else { None };
    let sim_threads = match args.sim_threads {
        0 if n >= AUTO_THREADS_FROM => std::thread::available_parallelism().map_or(1, usize::from),
        0 => 1,
        t => t,
    };
    Ok(Launch { config: SitlConfig { speed: args.speed, vehicles, swarm_dir, sim_threads }, links, help })
}

/// One planned vehicle as the daemon flies it: its system id, records, data and signing.
fn vehicle_spec(args: &SwarmArgs, p: Planned, n: usize) -> Result<VehicleSpec, LaunchError> {
    let index = p.index;
    let vehicle = VehicleConfig { airframe: p.airframe, controller: p.controller, rates: args.rates, world: p.world };
    if let Some(m) = &p.mission
        && let Err(e) =
            crate::run::vehicle_for_mission(m, &vehicle.airframe, vehicle.controller, p.home, &vehicle.world)
    {
        return Err(LaunchError::Mission { index, why: e.to_string() });
    }
    let folder = |root: &Path| if n == 1 { root.to_path_buf() } else { vehicle_folder(root, index) };
    let data = match &args.data_dir {
        Some(root) => {
            let path = folder(root);
            let d = crate::persist::open_for_daemon(&path, &vehicle, p.home)
                .map_err(|e| LaunchError::Data { path: path.clone(), why: e.to_string() })?;
            Some(d)
        }
        None => None,
    };
    let stored = data.as_ref().and_then(|d| d.signing);
    let signing = SigningSetup {
        key: args.signing_key.or(stored.map(|(k, _)| SigningKey(k))),
        timestamp: stored.map_or(0, |(_, t)| t),
        store: None,
    };
    let has_mission = p.mission.is_some();
    Ok(VehicleSpec {
        system_id: system_id(args.instance, index),
        home: p.home,
        offset_ne_m: p.offset_ne_m,
        log_dir: args.log_dir.as_deref().map(folder),
        fence: p.mission.as_ref().map(|m| m.fence.clone()).unwrap_or_default(),
        rally: p.mission.as_ref().map(|m| m.rally.clone()).unwrap_or_default(),
        mission: p.mission.map(|m| m.mission),
        auto_start: args.auto_start && has_mission,
        exit_on_land: args.exit_on_land,
        data,
        signing,
        vehicle,
    })
}

/// The connect lines of PX4's layout: the port pattern, the first vehicles' ports, and the clients' commands.
fn px4_help(vehicles: &[VehicleSpec], sets: &[Vec<BoundLink>], no_api: bool) -> String {
    if let ([v], [set]) = (vehicles, sets) {
        return crate::link::connect_help(v.system_id, set);
    }
    let n = vehicles.len();
    let ids = |i: usize| vehicles.get(i).map_or(0, |v| v.system_id);
    let mut s = format!(
        "supertwist SITL: {n} vehicles in PX4's multi-instance layout, system ids {}..{}. Vehicle i (from 0):\n",
        ids(0),
        ids(n - 1)
    );
    // The first vehicle's link of `role`: where it is bound, and where it sends.
    let link = |role: LinkRole| {
        let set = sets.first()?;
        set.iter().find(|l| l.spec().role == role).map(|l| (l.local_addr(), l.spec().target))
    };
    if let Some((a, to)) = link(LinkRole::Gcs) {
        let to = to.map_or_else(|| "-".to_string(), |t| t.to_string());
        s += &format!("  GCS link: UDP {}:{}+i -> {to} (every vehicle)\n", a.ip(), a.port());
    }
    let api_to = link(LinkRole::Api).and_then(|(_, to)| to).map_or(API_REMOTE_PORT, |t| t.port());
    if let Some((a, _)) = link(LinkRole::Api) {
        s += &format!("  API link: UDP {}:{}+i -> 127.0.0.1:{api_to}+i\n", a.ip(), a.port());
    }
    s += "Connect with:\n";
    s += &format!("  QGroundControl  listens on UDP {GCS_REMOTE_PORT}: every vehicle appears\n");
    s +=
        &format!("  MAVProxy        mavproxy.py --master udpin:127.0.0.1:{GCS_REMOTE_PORT} (vehicle k: `vehicle k`)\n");
    s += &format!(
        "  pymavlink       mavutil.mavlink_connection('udpin:127.0.0.1:{GCS_REMOTE_PORT}'): the whole fleet, \
         commands by target_system\n"
    );
    if !no_api {
        s += &format!("  MAVSDK          one mavsdk_server per vehicle: udpin://0.0.0.0:{api_to}+i\n");
    }
    s
}

/// The connect lines of the shared layout.
fn shared_help(vehicles: &[VehicleSpec], set: &[BoundLink]) -> String {
    let n = vehicles.len();
    let ids = |i: usize| vehicles.get(i).map_or(0, |v| v.system_id);
    let mut s = format!(
        "supertwist SITL: {n} vehicles on shared links, system ids {}..{}: one connection sees them all; a command \
         goes to the vehicle its target_system names. Connect with:\n",
        ids(0),
        ids(n.saturating_sub(1))
    );
    for link in set {
        let local = link.local_addr();
        match link.spec().target {
            Some(t) => {
                s += &format!("  {} link (UDP {local} -> {t}):\n", link.spec().name);
                if t.port() == GCS_REMOTE_PORT {
                    s += "    QGroundControl  listens on UDP 14550 and connects automatically\n";
                }
                s += &format!("    MAVProxy        mavproxy.py --master udpin:{t}\n");
                s += &format!("    pymavlink       mavutil.mavlink_connection('udpin:{t}')\n");
                s += &format!("    MAVSDK          udpin://0.0.0.0:{} (sees the first vehicle it hears)\n", t.port());
            }
            None => {
                s += &format!("  {} link (UDP {local}, answers whoever sends):\n", link.spec().name);
                s += &format!("    pymavlink       mavutil.mavlink_connection('udpout:{local}')\n");
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn system_ids_follow_the_instances_and_repeat_past_254() {
        assert_eq!(system_id(0, 0), 1);
        assert_eq!(system_id(0, 19), 20);
        assert_eq!(system_id(3, 0), 4);
        assert_eq!(system_id(0, 253), 254);
        assert_eq!(system_id(0, 254), 1);
        assert_eq!(vehicle_folder(Path::new("logs"), 0), Path::new("logs/vehicle-001"));
    }

    #[test]
    fn the_connect_lines_name_the_ports_the_instance_moved() {
        let airframe =
            crate::config::load_airframe(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../sitl/x500.toml")))
                .unwrap();
        let defaults = Defaults {
            airframe,
            controller: crate::control::ControllerKind::StSmc,
            world: crate::world::WorldSpec::ideal(),
            home: crate::geo::GeoHome::default(),
            mission: None,
            seed: None,
        };
        let args = SwarmArgs {
            vehicles: VehiclesArg::Count(2),
            layout: Layout::Px4,
            no_api: false,
            instance: 241,
            mavlink: Vec::new(),
            per_vehicle: Vec::new(),
            log_dir: None,
            data_dir: None,
            signing_key: None,
            auto_start: false,
            exit_on_land: false,
            speed: Speed::Max,
            sim_threads: 0,
            rates: Rates { physics_hz: 1000, control_hz: 1000 },
            defaults,
        };
        let l = launch(args).unwrap();
        assert!(l.help.contains("system ids 242..243"), "{}", l.help);
        assert!(l.help.contains(":18811+i -> 127.0.0.1:14550"), "{}", l.help);
        assert!(l.help.contains(":14821+i -> 127.0.0.1:14781+i"), "{}", l.help);
        assert!(l.help.contains("udpin://0.0.0.0:14781+i"), "{}", l.help);
        assert_eq!(l.config.sim_threads, 1, "one thread below AUTO_THREADS_FROM vehicles");
    }

    #[test]
    fn layouts_parse() {
        assert_eq!("px4".parse::<Layout>(), Ok(Layout::Px4));
        assert_eq!("shared".parse::<Layout>(), Ok(Layout::Shared));
        assert!("mesh".parse::<Layout>().unwrap_err().contains("px4"));
    }
}
