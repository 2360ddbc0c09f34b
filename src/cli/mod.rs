//! The subcommands of the `octoftc` binary, one module each.

#[cfg(feature = "campaign")]
pub mod experiment;
pub mod fly;
#[cfg(all(unix, feature = "sim"))]
pub mod plant;
#[cfg(feature = "campaign")]
pub mod simulate;
#[cfg(feature = "sim")]
pub mod sitl;
pub mod stack;
#[cfg(feature = "campaign")]
pub mod stopping;

#[cfg(feature = "sim")]
use octoftc::config::Config;
use octoftc::ftc::StrategyKind;
#[cfg(feature = "sim")]
use octoftc_sim::World;
#[cfg(feature = "sim")]
use std::path::PathBuf;

#[cfg(feature = "campaign")]
pub fn parse_scenario(s: &str) -> Result<octoftc_mission::Scenario, String> {
    octoftc_mission::Scenario::from_name(s).map_err(|e| e.to_string())
}

pub fn parse_strategy(s: &str) -> Result<StrategyKind, String> {
    s.parse()
}

#[cfg(feature = "campaign")]
pub fn parse_fdi(s: &str) -> Result<octoftc::fdi::FdiMode, String> {
    s.parse()
}

#[cfg(feature = "sim")]
pub fn parse_world(s: &str) -> Result<World, String> {
    s.parse()
}

/// A usage error: message on stderr, exit code 2 (as clap does for bad arguments).
pub struct Usage(pub String);

#[cfg(feature = "campaign")]
pub fn load_config(path: &Option<PathBuf>) -> Result<Config, Usage> {
    load_config_in_world(path, World::Paper)
}

/// The paper's setup in `world`, with the file (if any) applied on top of it.
#[cfg(feature = "sim")]
pub fn load_config_in_world(path: &Option<PathBuf>, world: World) -> Result<Config, Usage> {
    match path {
        Some(p) => Config::load_in_world(p, world).map_err(|e| Usage(e.to_string())),
        None => Ok(Config::for_world(world)),
    }
}
