#!/usr/bin/env bash
# Plain multi-host recipe: the same sweep command on every machine, one PostgreSQL storage.
#
# 1. On the database machine (once):
#      sudo -u postgres createuser --pwprompt sweeper
#      sudo -u postgres createdb --owner sweeper sweeps
#    and let the workers connect (listen_addresses, pg_hba.conf `host sweeps sweeper 10.0.0.0/8 scram-sha-256`).
# 2. On every worker machine: clone this repository, `make install`, and keep the password out of
#    command lines and shell history, in ~/.pgpass (chmod 600):
#      echo 'db.example.org:5432:sweeps:sweeper:SECRET' >> ~/.pgpass && chmod 600 ~/.pgpass
# 3. Run this script on each worker machine (as many as you like, started whenever you like):
#      TASK=hopper bash examples/multi_host.sh
# 4. When all are done, from any machine, one shareable file with the studies and every agent:
#      .venv/bin/sweeper export hopper.db --task hopper
#    and the report:  .venv/bin/sweeper report --out reports
set -euo pipefail
cd "$(dirname "$0")/.."
: "${TASK:?set TASK, e.g. TASK=hopper}"
export SWEEPER_STORAGE=${SWEEPER_STORAGE:-postgresql://sweeper@db.example.org:5432/sweeps}
# --workers auto: one training process per GPU, or per CPU core without GPUs. The paper's budget
# is days of a machine: price it first (`sweeper plan --task "$TASK" --preset paper --workers auto`);
# --yes because a script run under nohup or ssh cannot answer the question.
exec .venv/bin/sweeper pipeline --task "$TASK" --preset paper --workers auto --yes
