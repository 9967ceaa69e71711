//! What `marine-sitl launch` needs besides the simulator: the autopilot's build and command
//! line (`autopilot`), the process it runs as (`process`), when it is ready to fly
//! (`readiness`, from its own MAVLink) and the run directory's record (`run_record`). The
//! command itself, which puts them together with the simulator, is `cli/launch.rs`.

pub mod autopilot;
pub mod process;
pub mod readiness;
pub mod run_record;
