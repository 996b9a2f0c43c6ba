#!/usr/bin/env bash
# Convert every dataset found under a shared-data ROOT into COLMAP models OUT/<dataset>/<model>/.
# Usage: data-scripts/convert_all.sh ROOT OUT      (PYTHON=... to choose the interpreter)
#
#   ROOT/bal/<problem>/problem-*.txt[.xz|.bz2|.gz]  -> OUT/bal/<problem>               (BAL)
#   ROOT/bundler-*/<name>.out [+ images/, list.txt] -> OUT/bundler-*/<name>            (Bundler)
#   ROOT/libmv-*/problem_*.bin                      -> OUT/libmv-*/problem_*           (libmv)
#   ROOT/opensfm-*/reconstruction*.json [+ tracks]  -> OUT/opensfm-*/reconstruction*   (OpenSfM)
#   ROOT/ros-fisheye-chessboard/mono                -> OUT/ros-fisheye-chessboard/mono (8x6 fisheye)
#   ROOT/opencv-stereo-chessboard ('left*.jpg')     -> OUT/opencv-stereo-chessboard/left (9x6 opencv)
#
# Every converter refuses to overwrite an existing output and writes atomically. The script goes
# on past a failing conversion, lists the failures at the end and then exits non-zero.
set -uo pipefail
if [ $# -ne 2 ]; then
  echo "usage: $0 ROOT OUT" >&2
  exit 2
fi
root=${1%/}; out=${2%/}
if [ ! -d "$root" ]; then
  echo "error: ROOT $root is not a folder" >&2
  exit 2
fi
here=$(cd "$(dirname "$0")" && pwd)
py=${PYTHON:-python3}
failed=()
count=0

run() {  # run OUTPUT SCRIPT ARGS...: one conversion
  local target=$1; shift
  count=$((count + 1))
  echo "== $target"
  mkdir -p "$(dirname "$target")"
  if ! "$py" "$here/$1" "${@:2}"; then
    failed+=("$target")
  fi
}

shopt -s nullglob
for f in "$root"/bal/*/problem-*.txt "$root"/bal/*/problem-*.txt.xz \
         "$root"/bal/*/problem-*.txt.bz2 "$root"/bal/*/problem-*.txt.gz; do
  name=$(basename "$(dirname "$f")")
  run "$out/bal/$name" bal_to_colmap.py "$f" "$out/bal/$name"
done
for f in "$root"/bundler-*/*.out; do
  ds=$(basename "$(dirname "$f")"); name=$(basename "$f" .out)
  run "$out/$ds/$name" bundler_to_colmap.py "$f" "$out/$ds/$name"
done
for f in "$root"/libmv-*/problem_*.bin; do
  ds=$(basename "$(dirname "$f")"); name=$(basename "$f" .bin)
  run "$out/$ds/$name" libmv_to_colmap.py "$f" "$out/$ds/$name"
done
for f in "$root"/opensfm-*/reconstruction*.json; do
  ds=$(basename "$(dirname "$f")"); name=$(basename "$f" .json)
  run "$out/$ds/$name" opensfm_to_colmap.py "$f" "$out/$ds/$name"
done
if [ -d "$root/ros-fisheye-chessboard/mono" ]; then
  run "$out/ros-fisheye-chessboard/mono" chessboard_to_colmap.py \
    "$root/ros-fisheye-chessboard/mono" "$out/ros-fisheye-chessboard/mono" \
    --pattern 8x6 --calibration fisheye
fi
if [ -d "$root/opencv-stereo-chessboard" ]; then
  run "$out/opencv-stereo-chessboard/left" chessboard_to_colmap.py \
    "$root/opencv-stereo-chessboard" "$out/opencv-stereo-chessboard/left" \
    --pattern 9x6 --calibration opencv --glob 'left*.jpg'
fi
shopt -u nullglob

echo "converted $((count - ${#failed[@]})) of $count model(s), ${#failed[@]} failed"
for f in "${failed[@]}"; do echo "  failed: $f"; done
[ "$count" -gt 0 ] || { echo "error: no dataset found under $root" >&2; exit 1; }
[ ${#failed[@]} -eq 0 ]
