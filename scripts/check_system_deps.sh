#!/usr/bin/env bash
# open3d links against libusb-1.0 at import time; without it `import open3d`
# fails with "libusb-1.0.so.0: cannot open shared object file".
set -euo pipefail
if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  exit 0
fi
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
  echo "[setup] installing libusb-1.0-0 (needed by open3d)" >&2
  apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
  exit 0
fi
echo "error: open3d needs the system library libusb-1.0, which is not installed." >&2
echo "Run:  sudo apt-get install -y libusb-1.0-0   and then repeat this command." >&2
exit 1
