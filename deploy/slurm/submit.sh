#!/bin/bash
# Submits a campaign as a Slurm job array of SHARDS tasks and its report after it, and prints
# both job ids (the report job's first).
#
#   deploy/slurm/submit.sh CAMPAIGN.toml OUT_DIR SHARDS [CASES_AT_A_TIME]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
campaign=${1:?usage: submit.sh CAMPAIGN.toml OUT_DIR SHARDS [CASES_AT_A_TIME]}
out=${2:?usage: submit.sh CAMPAIGN.toml OUT_DIR SHARDS [CASES_AT_A_TIME]}
shards=${3:?usage: submit.sh CAMPAIGN.toml OUT_DIR SHARDS [CASES_AT_A_TIME]}
jobs=${4:-1}
mkdir -p "$out"
array=$(sbatch --parsable --array=0-$((shards - 1)) --chdir="$PWD" \
  --output="$out/slurm-%A_%a.out" "$here/campaign.sbatch" "$campaign" "$out" "$jobs")
report=$(sbatch --parsable --dependency=afterany:"$array" --chdir="$PWD" \
  --output="$out/slurm-report-%j.out" "$here/report.sbatch" "$out")
echo "$report $array"
