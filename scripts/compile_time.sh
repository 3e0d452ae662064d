#!/usr/bin/env bash
# CPU time of compiling single files, as the build compiles them:
#   scripts/compile_time.sh BUILD_DIR FILE... [-- EXTRA_FLAGS...]
# BUILD_DIR needs compile_commands.json (configure with
# -DCMAKE_EXPORT_COMPILE_COMMANDS=ON). Runs one compile at a time (the
# output goes to a temporary file), without a compiler launcher (ccache),
# and prints user + sys seconds and the peak memory of each. On a shared
# machine compare two versions side by side, not across runs.
set -euo pipefail
build=$1; shift
files=(); extra=()
while [ $# -gt 0 ]; do
  if [ "$1" = "--" ]; then shift; extra=("$@"); break; fi
  files+=("$(realpath "$1")"); shift
done
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for f in "${files[@]}"; do
  cmd=$(python3 - "$build/compile_commands.json" "$f" "$tmp/out.o" <<'PY'
import json, shlex, sys
db, src, out = sys.argv[1:]
for e in json.load(open(db)):
    if e["file"] == src:
        args = shlex.split(e["command"])
        if "ccache" in args[0]:
            args = args[1:]
        args[args.index("-o") + 1] = out
        print(shlex.join(args))
        break
else:
    sys.exit(f"{src}: not in {db}")
PY
)
  (cd "$build" && eval /usr/bin/time -f '"%U %S %M"' -o "$tmp/t" "$cmd" "${extra[@]:-}" >/dev/null 2>&1)
  read -r u s m < "$tmp/t"
  printf '%-50s cpu %7.1f s  peak %5d MB  %s\n' "${f#$PWD/}" "$(echo "$u + $s" | bc)" $((m / 1024)) "${extra[*]:-}"
done
