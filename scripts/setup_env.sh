#!/usr/bin/env bash
# Create or update the project's virtual environment: the one set-up step
# behind `make demo` and `make test`.  Idempotent; safe to run again.
#
#   1. the Debian package libusb-1.0-0 that open3d's wheel links against
#      (installed with apt-get when missing; needs root or sudo);
#   2. a Python 3.11 venv in $VENV (default .venv) with the pinned
#      dependencies of pyproject.toml and the dev extra, the package editable.
set -euo pipefail

VENV="${1:-.venv}"
PYTHON="${PYTHON:-python3}"

have_libusb() {
  ldconfig -p 2>/dev/null | grep -q 'libusb-1\.0\.so\.0' || dpkg -s libusb-1.0-0 >/dev/null 2>&1
}

if ! have_libusb; then
  echo "setup: installing libusb-1.0-0 (open3d needs it)"
  if [ "$(id -u)" -eq 0 ]; then SUDO=""; elif command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else SUDO="none"; fi
  if [ "$SUDO" = "none" ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "setup: error: open3d needs the system library libusb-1.0 (Debian/Ubuntu: 'apt-get install libusb-1.0-0')." >&2
    echo "setup: install it as root, then run this again." >&2
    exit 1
  fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

version=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
case "$version" in
  3.11|3.12) ;;
  *) echo "setup: warning: tested with Python 3.11, found $version" >&2 ;;
esac

if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV"
  "$PYTHON" -m venv "$VENV"
fi
echo "setup: installing pinned dependencies into $VENV (first time: about a minute)"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
# (the grep drops pip-configuration noise and setuptools' editable-install banner)
"$VENV/bin/python" -m pip install -q --disable-pip-version-check -e ".[dev]" 2>&1 \
  | grep -v -E -e '^WARNING: Location' -e 'BuildBackendWarning' \
      -e 'Please be careful' -e 'name as your package' -e 'with strategy' -e '^\s*(!!|\*+)?\s*$' || true
"$VENV/bin/python" -c "import catgrasp_jax, jax, jaxopt, optax, mujoco, open3d, ray" 2>/dev/null || {
  echo "setup: error: the environment in $VENV does not import; see the pip output above" >&2
  exit 1
}
echo "setup: ok ($("$VENV/bin/python" -c 'import jax; print("jax", jax.__version__)'))"
