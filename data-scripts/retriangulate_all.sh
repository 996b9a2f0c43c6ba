#!/usr/bin/env bash
# Run `radsfm retriangulate` on every COLMAP model folder under ROOT; outputs mirror ROOT under OUT.
# Usage: data-scripts/retriangulate_all.sh ROOT OUT [extra radsfm retriangulate options]
set -uo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 ROOT OUT [radsfm retriangulate options...]" >&2
  exit 2
fi
root=$1; out=$2; shift 2
failed=()
count=0
while IFS= read -r -d '' cams; do
  model=$(dirname "$cams")
  [ -e "$model/images.bin" ] || [ -e "$model/images.txt" ] || continue
  rel=${model#"$root"}; rel=${rel#/}; [ -n "$rel" ] || rel=model
  count=$((count + 1))
  echo "== $model -> $out/$rel"
  mkdir -p "$(dirname "$out/$rel")"
  if ! radsfm retriangulate "$model" "$out/$rel" --quiet --overwrite "$@"; then
    failed+=("$model")
  fi
done < <(find "$root" \( -name cameras.bin -o -name cameras.txt \) -print0 | sort -z)
echo "processed $count model(s), ${#failed[@]} failed"
for f in "${failed[@]}"; do echo "  failed: $f"; done
[ ${#failed[@]} -eq 0 ]
