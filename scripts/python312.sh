# Sourced by the setup scripts: `python312` prints the path of a Python 3.12 interpreter
# (python3.12 on PATH, else the newest pyenv 3.12), or nothing and fails.
python312() {
  # A pyenv shim answers `command -v` without having the version: ask the interpreter itself.
  if python3.12 -c 'import sys' >/dev/null 2>&1; then
    python3.12 -c 'import sys; print(sys.executable)'; return 0
  fi
  if command -v pyenv >/dev/null 2>&1; then
    local v
    v=$(pyenv versions --bare 2>/dev/null | grep -E '^3\.12(\.|$)' | sort -V | tail -1 || true)
    if [ -n "$v" ] && [ -x "$(pyenv prefix "$v")/bin/python3.12" ]; then
      echo "$(pyenv prefix "$v")/bin/python3.12"; return 0
    fi
  fi
  return 1
}
