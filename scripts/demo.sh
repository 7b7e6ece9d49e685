#!/usr/bin/env bash
# The main job on the simulated Daisy, on a fresh project in ./demo-lab: three designs of the
# quick preset (two initial designs, then one proposed by the learned critic), each with its
# parts, trials and recordings; then the report.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin
rm -rf demo-lab
$BIN/coadapt-lab run -p demo-lab --preset quick --designs 3
$BIN/coadapt-lab report -p demo-lab
$BIN/coadapt-lab status -p demo-lab
cat <<'DONE'

Project in ./demo-lab:
  parts        demo-lab/parts/design-NNNN/   (STL per segment, bom.md, assembly.glb)
  recordings   demo-lab/recordings/          (rerun: coadapt-lab view -p demo-lab)
  report       demo-lab/report/report.md     (plots of the designs and the learning)
Next: coadapt-lab next-design -p demo-lab     (propose design 4), or
      coadapt-lab run -p demo-lab --designs 5 (carry on where it stands)
DONE
