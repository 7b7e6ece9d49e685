#!/usr/bin/env bash
# The main job on the simulated Daisy, on a fresh project in ./demo-lab: create the project,
# record the stock prototype, check the simulation adapter (conformance + a scripted walk), report.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin
rm -rf demo-lab
$BIN/coadapt-lab init demo-lab --robot daisy --seed 0 --preset quick
$BIN/coadapt-lab design add -p demo-lab --param front_upper=0.325
$BIN/coadapt-lab adapters
$BIN/python -m coadapt_lab.adapters.smoke daisy-sim
$BIN/coadapt-lab status -p demo-lab
echo "Project in ./demo-lab. Next: coadapt-lab design show 1 -p demo-lab"
