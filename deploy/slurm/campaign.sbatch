#!/bin/bash
# One shard of a marine-sitl campaign per task of a Slurm job array: `campaign run` takes its
# share from SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT, so the tasks together run every
# case once. A task that dies costs only its running cases: run the array again and each task
# skips what its share already has in OUT. submit.sh submits it with the report job after it.
#
#   sbatch --array=0-7 deploy/slurm/campaign.sbatch CAMPAIGN.toml OUT_DIR [CASES_AT_A_TIME]
#
# OUT_DIR must be on a filesystem every node sees. marine-sitl must be on the PATH of the
# nodes (or set MARINE_SITL), and with an autopilot, ARDUPILOT_DIR or PX4_BUILD_DIR too.
#SBATCH --job-name=marine-sitl-campaign
#SBATCH --cpus-per-task=2
#SBATCH --output=marine-sitl-campaign-%A_%a.out
set -euo pipefail
campaign=${1:?usage: sbatch --array=0-N campaign.sbatch CAMPAIGN.toml OUT_DIR [CASES_AT_A_TIME]}
out=${2:?usage: sbatch --array=0-N campaign.sbatch CAMPAIGN.toml OUT_DIR [CASES_AT_A_TIME]}
jobs=${3:-1}
exec "${MARINE_SITL:-marine-sitl}" campaign run "$campaign" --out "$out" -j "$jobs" --quiet
