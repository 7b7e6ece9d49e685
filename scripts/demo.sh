#!/usr/bin/env bash
# The main job on the simulated Daisy, on a fresh project in ./demo-lab.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin
rm -rf demo-lab
$BIN/coadapt-lab init demo-lab --robot daisy --seed 0 --preset quick
$BIN/coadapt-lab status -p demo-lab
