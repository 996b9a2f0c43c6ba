#!/usr/bin/env bash
# Run radsfm commands on every COLMAP model folder under ROOT and summarise them in OUT
# (OUT/<model path>/<command>/, OUT/summary.csv, summary.md, summary.png, batch.json).
# A thin shell over `radsfm batch` (radsfm.batch); every option of it passes through, e.g.
#   data-scripts/batch.sh ROOT OUT --commands retriangulate,localize --workers 2
#   data-scripts/batch.sh ROOT OUT --engine dask --address tcp://scheduler:8786
#   data-scripts/batch.sh ROOT OUT --config my.yaml --set retriangulate.max_error=2
# The exit code is non-zero when any run failed (they are listed at the end).
set -euo pipefail
if [ $# -lt 2 ] || [ "${1:-}" = "-h" ] || [ "${1:-}" = "--help" ]; then
  echo "usage: $0 ROOT OUT [--commands LIST] [--engine local|dask] [--address tcp://HOST:PORT]" \
    "[--workers N] [--config FILE] [--set KEY=VALUE ...] [--overwrite] [--quiet]" >&2
  echo "(all options: radsfm batch --help)" >&2
  exit 2
fi
if ! command -v radsfm >/dev/null 2>&1; then
  echo "$0: the radsfm command is not on PATH (pip install radsfm)" >&2
  exit 127
fi
exec radsfm batch "$@"
