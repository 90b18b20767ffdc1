#!/bin/bash
# Gather every CommonRoad XML blob of a repository's history for
# analysis/import_sweep.py (issue 26).
#
#   analysis/import_sweep_gather.sh GIT_DIR NAME OUT
#
# Walks every commit reachable from any ref of GIT_DIR (git rev-list --all,
# git ls-tree -r per commit: a blob missing from the snapshot is still
# counted by its path), and for each distinct *.xml blob writes
# OUT/files/NAME/<blob[:10]>_<basename> (git cat-file -p) unless it is a
# Git LFS pointer or missing; OUT/manifest_NAME.tsv gets one row per blob:
# NAME, blob, path, a commit holding it, and file, lfs or missing.
set -euo pipefail
git_dir=$1 name=$2 out=$3
mkdir -p "$out/files/$name"
manifest="$out/manifest_$name.tsv"
: > "$manifest"
git -C "$git_dir" rev-list --all | while read -r c; do
  git -C "$git_dir" ls-tree -r "$c" |
    awk -F'\t' -v c="$c" 'tolower($2) ~ /\.xml$/ {split($1, a, " "); if (a[2] == "blob") print a[3] "\t" $2 "\t" c}'
done | sort -u -k1,1 | while IFS=$'\t' read -r blob path commit; do
  if ! git -C "$git_dir" cat-file -e "$blob" 2>/dev/null; then
    printf '%s\t%s\t%s\t%s\tmissing\n' "$name" "$blob" "$path" "$commit" >> "$manifest"
    continue
  fi
  if git -C "$git_dir" cat-file -p "$blob" | head -c 200 | grep -q '^version https://git-lfs'; then
    printf '%s\t%s\t%s\t%s\tlfs\n' "$name" "$blob" "$path" "$commit" >> "$manifest"
    continue
  fi
  git -C "$git_dir" cat-file -p "$blob" > "$out/files/$name/${blob:0:10}_$(basename "$path")"
  printf '%s\t%s\t%s\t%s\tfile\n' "$name" "$blob" "$path" "$commit" >> "$manifest"
done
