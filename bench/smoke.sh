#!/usr/bin/env bash
# Every benchmark once at its smallest options, so a broken benchmark is caught (CI runs this).
# Figures at these budgets mean nothing, and a learning benchmark's verdict is expected to fail:
# exit 3 ("ran, missed its target") passes here; any other non-zero exit fails.
set -u
cd "$(dirname "$0")/.."
py=${PYTHON:-.venv/bin/python}
logs=$(mktemp -d)
failed=0
smoke() {
  local name=$1 started=$SECONDS rc
  shift
  "$py" "bench/$name.py" "$@" >"$logs/$name.log" 2>&1
  rc=$?
  if [ "$rc" -eq 0 ] || [ "$rc" -eq 3 ]; then
    echo "bench smoke: $name ok (exit $rc, $((SECONDS - started)) s)"
  else
    echo "bench smoke: $name FAILED (exit $rc); its last lines:" >&2
    tail -n 20 "$logs/$name.log" >&2
    failed=1
  fi
}
smoke buffer_rebuild --transitions 20000
smoke design_opt --reference-iterations 1 --iterations 3
smoke description_parse --sizes 100,200
smoke export_parts --repeats 1
smoke hebi_loop --steps 100
smoke ingest --files 6
smoke recording_overhead --episodes 1
smoke sac_updates --updates 5 --repeats 1 --episode-updates 5,2
smoke sim_speed --steps 50 --rounds 1
smoke trial_loop --trials 2 --updates 5,2 --steps 20
smoke physics_audit --designs 0 --robots walker
smoke learn_pendulum --episodes 3 --updates 5 --variants float32-off
smoke learn_to_walk --seeds 0 --episodes 2 --eval-every 1 --updates 5,2 --jobs 1 --set sim.episode_steps=20
smoke learn_halfcheetah --seeds 0 --trained 1 --updates 5,2 --jobs 1 --set sim.episode_steps=30 \
  --set proposal.pso_particles=20 --set proposal.pso_iterations=3
rm -rf "$logs"
exit "$failed"
