#!/usr/bin/env bash
# Writes a 5-point copy of a 68-point (iBUG) 300-W-style folder: eye centres (mean of points
# 36-41 and 42-47), nose tip (30), mouth corners (48, 54), in the order of
# `LandmarkScheme::five_point`. Images (and, unless --no-sidecars, sidecar JSON files) are
# linked, not copied. A facesynth folder's sidecars need its manifest, which is not carried
# over: give --no-sidecars for those (the faces then take their boxes from the box rule).
#
#   bash scripts/five-point.sh [--no-sidecars] SRC_DIR DST_DIR
#
# Used by scripts/partition-cross-source.sh for the 5-point version of the descent-domain
# table (docs/landmark-accuracy.md section 10).
set -euo pipefail
sidecars=json
if [[ ${1:-} == --no-sidecars ]]; then sidecars=; shift; fi
src=${1:?usage: five-point.sh SRC_DIR DST_DIR}
dst=${2:?usage: five-point.sh SRC_DIR DST_DIR}
[[ -d $src ]] || { echo "five-point.sh: $src is not a folder" >&2; exit 2; }
mkdir -p "$dst"
src=$(cd "$src" && pwd)
n=0
for pts in "$src"/*.pts; do
  [[ -e $pts ]] || { echo "five-point.sh: no .pts files in $src" >&2; exit 2; }
  stem=$(basename "$pts" .pts)
  out="$dst/$stem.pts"
  # Coordinates are averaged as written (the 1-based convention carries over unchanged).
  awk -v file="$pts" '
    /^[ \t]*[-0-9.eE+]+[ \t]+[-0-9.eE+]+[ \t]*$/ && inside { x[k] = $1; y[k] = $2; k++ ; next }
    /{/ { inside = 1; k = 0; next }
    /}/ { inside = 0 }
    END {
      if (k != 68) { printf "five-point.sh: %s has %d points, not 68\n", file, k > "/dev/stderr"; exit 3 }
      lx = 0; ly = 0; rx = 0; ry = 0
      for (i = 36; i < 42; i++) { lx += x[i]; ly += y[i] }
      for (i = 42; i < 48; i++) { rx += x[i]; ry += y[i] }
      print "version: 1"; print "n_points: 5"; print "{"
      printf "%.3f %.3f\n%.3f %.3f\n", lx / 6, ly / 6, rx / 6, ry / 6
      printf "%s %s\n%s %s\n%s %s\n", x[30], y[30], x[48], y[48], x[54], y[54]
      print "}"
    }' "$pts" > "$out.tmp" || { rm -f "$out.tmp"; exit 3; }
  mv "$out.tmp" "$out"
  for ext in jpg jpeg png $sidecars; do
    [[ -e $src/$stem.$ext ]] && ln -sf "$src/$stem.$ext" "$dst/$stem.$ext"
  done
  n=$((n + 1))
done
echo "five-point.sh: wrote $n 5-point faces to $dst"
