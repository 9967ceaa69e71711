//! The swarm of the scale benchmark (`marine-sitl bench --swarm`): Otters on a grid 25 m apart
//! at half thrust, in a JONSWAP sea of Hs 2 m, Tp 8 s, of a chosen number of components, under
//! a 10 m/s wind with gusts, in a 0.3 m/s current — the sea of `worlds/swarm_1000.toml`, built
//! in memory so that the count of vehicles and of components can be varied.

use crate::world::file::{CraftSpec, LinkChoice, WorldSpec};
use crate::world::{World, WorldError};
use std::path::PathBuf;

/// `n` Otters in a sea of `components` wave components, stepped every `dt_us`.
pub fn swarm(n: usize, components: usize, dt_us: u64) -> Result<World, WorldError> {
    let side = (n as f64).sqrt().ceil() as usize;
    let file = crate::catalogue::path("params/vehicles/otter.toml");
    let crafts = (0..n)
        .map(|i| CraftSpec {
            name: format!("otter-{i:04}"),
            file: file.clone(),
            start: Some(crate::start::Start {
                north: (i / side) as f64 * 25.0,
                east: (i % side) as f64 * 25.0,
                down: 0.0,
                yaw_deg: Some(0.0),
            }),
            link: LinkChoice::None,
            set: vec!["port=0.5".into(), "starboard=0.5".into()],
            dvl: false,
            params: Vec::new(),
            acoustic_topside: None,
        })
        .collect();
    let spec = WorldSpec {
        name: format!("swarm of {n}"),
        path: PathBuf::from("swarm"),
        scenario: None,
        seafloor_depth_m: None,
        crafts,
    };
    let usage = |e: crate::scenario::ScenarioError| WorldError::Usage(e.to_string());
    let sea = crate::sea::SeaSpec {
        waves: Some(
            crate::scenario::parse_waves_flag(&format!("hs=2,tp=8,dir=270,n={components},seed=7"))
                .map_err(usage)?,
        ),
        wind: Some(crate::scenario::parse_wind_flag("10,270,1.5").map_err(usage)?),
        current: Some(crate::sea::CurrentSpec {
            speed_m_s: 0.3,
            toward_deg: 45.0,
            profile: crate::sea::CurrentProfile::Uniform,
            variation: None,
        }),
        seed: 7,
    };
    World::from_spec(&spec, &sea, Some(dt_us))
}
