#!/usr/bin/env bash
# Mechanical rename of the parameter-list identifiers: every `<NAME>_S…S` list of ParamSpec (and the bare
# class attribute / module constant of the same word) becomes `<NAME>_PARAMS` / `PARAMS`, across every
# tracked file (code, tests, docs, config), so that the project's identifiers no longer carry the upper-case
# word of the retired engineering digest (see tools/despec.py for the references themselves).
#
# Usage (from anywhere inside the repository, on a clean, merged tree):
#     tools/rename_specs.sh            # rename in place (then review `git diff`, run the tests, commit)
#     tools/rename_specs.sh --check    # list what would be renamed and the collisions; change nothing
#
# What it does, in order, refusing (exit 1, nothing written) on any collision:
#   1. pre-renames that resolve the collisions known when it was written (a file-local name that already
#      holds the target, or a bare list name that is not a parameter list); each is skipped when its file
#      or name is gone;
#   2. checks that no target `<NAME>_PARAMS` exists anywhere in the tracked files before renaming;
#   3. `git grep -l` + `sed` word-bounded replacement; `ParamSpec` (the class) is not touched;
#   4. reports what a word-bounded grep still finds (expected: nothing).
# The word is spelled apart below so that this script does not match the grep it exists to silence.
set -euo pipefail

W="SP""EC"                       # the upper-case word
OLD_SUFFIX="_${W}S"
CHECK=0
[[ "${1:-}" == "--check" ]] && CHECK=1

cd "$(git rev-parse --show-toplevel)"
SELF="tools/rename_specs.sh"
EXCLUDE=(":!${SELF}")

# ---- 1. pre-renames: "file|old|new" (word-bounded, in that file only) ----------------------------------
PRE=(
  "tests/test_cli_bag.py|AHRS_PARAMS|AHRS_NODE_PARAMS"       # a dict of node parameters: AHRS_<W>S -> AHRS_PARAMS would collide
  "tests/test_campaign.py|${W}S|CAMPAIGN_DIR"                # the campaign folder, not a parameter list
)

# ---- names to rename -------------------------------------------------------------------------------------
mapfile -t NAMES < <(git grep -ohE "\b[A-Za-z0-9_]*[A-Za-z0-9]${OLD_SUFFIX}\b" -- . "${EXCLUDE[@]}" | sort -u)
echo "[rename] ${#NAMES[@]} identifiers *${OLD_SUFFIX} -> *_PARAMS, plus the bare ${W}S -> PARAMS"

fail=0
for spec in "${PRE[@]}"; do
  IFS='|' read -r f old new <<<"$spec"
  [[ -f "$f" ]] || continue
  if git grep -qw -- "$new" -- . "${EXCLUDE[@]}"; then
    echo "[rename] COLLISION: pre-rename target $new already exists:"; git grep -nw -- "$new" -- . "${EXCLUDE[@]}" | head -5; fail=1
  fi
done

# ---- 2. collisions: a target name that already exists (outside the pre-renamed files' own names) -------
for n in "${NAMES[@]}"; do
  tgt="${n%"${OLD_SUFFIX}"}_PARAMS"
  hits=$(git grep -nw -- "$tgt" -- . "${EXCLUDE[@]}" || true)
  if [[ -n "$hits" ]]; then
    resolved=0
    for spec in "${PRE[@]}"; do
      IFS='|' read -r f old new <<<"$spec"
      if [[ "$old" == "$tgt" ]] && [[ -z "$(grep -v "^${f}:" <<<"$hits" || true)" ]]; then resolved=1; fi
    done
    if [[ $resolved == 0 ]]; then
      echo "[rename] COLLISION: $n -> $tgt, which already exists:"; echo "$hits" | head -5; fail=1
    fi
  fi
done
if git grep -qw -- "PARAMS" -- . "${EXCLUDE[@]}"; then
  echo "[rename] COLLISION: bare ${W}S -> PARAMS, which already exists:"; git grep -nw -- "PARAMS" -- . "${EXCLUDE[@]}" | head -5; fail=1
fi
if [[ $fail == 1 ]]; then
  echo "[rename] refused: resolve the collisions above (add a pre-rename), nothing was changed"; exit 1
fi

mapfile -t FILES < <(git grep -lE "(\b[A-Za-z0-9_]*[A-Za-z0-9]${OLD_SUFFIX}\b|\b${W}S\b)" -- . "${EXCLUDE[@]}")
echo "[rename] ${#FILES[@]} files to edit"
if [[ $CHECK == 1 ]]; then
  printf '  %s\n' "${NAMES[@]}"; printf '  file %s\n' "${FILES[@]}"; exit 0
fi

# ---- 3. rename ----------------------------------------------------------------------------------------
for spec in "${PRE[@]}"; do
  IFS='|' read -r f old new <<<"$spec"
  [[ -f "$f" ]] && sed -i -E "s/\b${old}\b/${new}/g" "$f"
done
mapfile -t FILES < <(git grep -lE "(\b[A-Za-z0-9_]*[A-Za-z0-9]${OLD_SUFFIX}\b|\b${W}S\b)" -- . "${EXCLUDE[@]}")
if [[ ${#FILES[@]} -gt 0 ]]; then
  sed -i -E -e "s/\b([A-Za-z0-9_]*[A-Za-z0-9])${OLD_SUFFIX}\b/\1_PARAMS/g" -e "s/\b${W}S\b/PARAMS/g" "${FILES[@]}"
fi

# ---- 4. what a word-bounded grep still finds ----------------------------------------------------------
left=$(git grep -nwE "${W}S?" -- . "${EXCLUDE[@]}" || true)
if [[ -n "$left" ]]; then
  echo "[rename] still found (word ${W} / ${W}S):"; echo "$left"; exit 1
fi
echo "[rename] done: review 'git diff --stat', run the tests, commit"
