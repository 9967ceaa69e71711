#!/bin/bash
# The campaign's report, once every task of its array has ended, however it ended
# (submit.sh submits it with --dependency=afterany:ARRAY_JOB): the cases that ran are merged.
#
#   sbatch --dependency=afterany:JOBID deploy/slurm/report.sbatch OUT_DIR
#SBATCH --job-name=marine-sitl-report
#SBATCH --output=marine-sitl-report-%j.out
set -euo pipefail
out=${1:?usage: sbatch --dependency=afterany:JOBID report.sbatch OUT_DIR}
exec "${MARINE_SITL:-marine-sitl}" campaign report "$out"
