#!/usr/bin/env bash
# egodrive study workers as a Slurm job array: each array task is one `egodrive-hpo worker`
# with 2 trial slots on 1 GPU; all share one PostgreSQL store (docs/cluster.md).
#
#   # once: create the study (initial design) in the store
#   EGODRIVE_STORAGE=postgres://hpo@db.cluster:5432/studies \
#     egodrive-hpo study --create-only --config hpo-host/studies/paper.toml
#   # then: 4 workers x 2 slots = the paper's 8 parallel trainings on 4 GPUs
#   sbatch examples/slurm/worker.sbatch
#
# Credentials: put the password in ~/.egodrive-pgpass (chmod 600), never on the command
# line or in this file; the URL below carries no password and workers log it redacted.
#SBATCH --job-name=egodrive-hpo
#SBATCH --array=0-3
#SBATCH --gres=gpu:1
#SBATCH --cpus-per-task=8
#SBATCH --mem=32G
#SBATCH --time=2-00:00:00
#SBATCH --output=logs/worker-%A_%a.log
# Requeue on node failure; a worker that dies loses only its running trials, which come back
# after the lease (--lease-s) and are retried up to --max-attempts times.
#SBATCH --requeue
set -euo pipefail

: "${EGODRIVE_STORAGE:=postgres://hpo@db.cluster:5432/studies}"
export EGODRIVE_STORAGE
PGPASSWORD="$(cat "${HOME}/.egodrive-pgpass")"
export PGPASSWORD
STUDY="${STUDY:-paper}"

# The worker id includes the array index (host-pid-index) unless --worker-id is given.
# Each trial's run folder is created under the working directory: use shared or scratch space.
cd "${SLURM_SUBMIT_DIR}"
exec egodrive-hpo worker \
  --study "${STUDY}" \
  --slots 2 \
  --lease-s 300 \
  --max-attempts 3 \
  --quiet
