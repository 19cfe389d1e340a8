#!/usr/bin/env bash
# Refresh constraints.txt, the lock of every package README's two commands and .ci/run install:
# pip-compile over pyproject.toml's [test] and [docs] extras (which hold [io], [train], [render],
# [sweep] and [results]) and constraints.in. Run on the CI machine's kind (Linux x86_64,
# CPython 3.11): the lock holds that platform's resolution.
set -euo pipefail
cd "$(dirname "$0")/.."
tools=$(mktemp -d)
trap 'rm -rf "$tools"' EXIT
python3 -m venv "$tools/venv"
"$tools/venv/bin/pip" install -q pip-tools==7.7.0
CUSTOM_COMPILE_COMMAND="bash scripts/lock.sh" "$tools/venv/bin/pip-compile" -q --allow-unsafe \
    --strip-extras --no-emit-index-url --no-emit-find-links --extra test --extra docs \
    -o constraints.txt pyproject.toml constraints.in
# [test] names the project's own extras (rolling-env[io,...]), which pip-compile writes out as a
# pin of this folder's absolute path: the project is installed from the clone, never pinned.
sed -i '/^rolling-env @ /,/^[^ ]/{/^rolling-env @ /d;/^    # via rolling-env (pyproject.toml)$/d}' constraints.txt
echo "wrote constraints.txt ($(grep -c '==' constraints.txt) pins)"
