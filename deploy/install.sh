#!/usr/bin/env bash
# Install radswarm on a drone's companion computer or on the ground computer (Debian 12 /
# Ubuntu 22.04+, aarch64 or x86_64), as docs/deploy.md describes step by step:
#   a venv in /opt/radswarm, the systemd units, the udev rules and the radswarm group, the
#   configs in /etc/radswarm (never overwritten), the fleet PKI in /etc/radswarm/pki, then the
#   units of the role enabled.
#
# usage: sudo deploy/install.sh drone|ground [--wheelhouse DIR] [--pki DIR] [--sensors LIST] [--now]
#   --wheelhouse DIR  install offline from wheels built beforehand (pip wheel -w DIR .)
#   --pki DIR         this host's PKI files (ca.pem, its certificates and keys, the certificates
#                     its router admits; never ca.key), copied to /etc/radswarm/pki
#   --sensors LIST    the sensor instances to enable on a drone (default: "czt clyc")
#   --now             also start the role's target (default: enabled, started at next boot)
set -euo pipefail

role=${1:-}
case "$role" in
  drone | ground) shift ;;
  *) echo "usage: $0 drone|ground [--wheelhouse DIR] [--pki DIR] [--sensors LIST] [--now]" >&2; exit 2 ;;
esac
wheelhouse="" pki="" sensors="czt clyc" now=""
while [ $# -gt 0 ]; do
  case "$1" in
    --wheelhouse) wheelhouse=$2; shift 2 ;;
    --pki) pki=$2; shift 2 ;;
    --sensors) sensors=$2; shift 2 ;;
    --now) now=--now; shift ;;
    *) echo "$0: unknown option $1" >&2; exit 2 ;;
  esac
done
[ "$(id -u)" -eq 0 ] || { echo "$0: run as root" >&2; exit 1; }
src=$(cd "$(dirname "$0")/.." && pwd)
prefix=/opt/radswarm
units=/usr/local/lib/systemd/system

echo "== 1. the venv in $prefix"
python3 -m venv "$prefix"
if [ -n "$wheelhouse" ]; then
  "$prefix/bin/pip" install --quiet --no-index --find-links "$wheelhouse" radswarm
else
  "$prefix/bin/pip" install --quiet "$src"
fi
"$prefix/bin/radswarm" --help > /dev/null
install -D -m 0644 "$src/docs/deploy.md" "$prefix/share/doc/radswarm/deploy.md"

echo "== 2. units in $units, udev rules, the radswarm group"
install -d "$units"
install -m 0644 "$src"/deploy/systemd/*.service "$src"/deploy/systemd/*.target "$units/"
for dropin in "$src"/deploy/systemd/*.d; do
  install -D -m 0644 -t "$units/$(basename "$dropin")" "$dropin"/*.conf
done
install -D -m 0644 "$src/deploy/udev/70-radswarm.rules" /usr/local/lib/udev/rules.d/70-radswarm.rules
install -D -m 0644 "$src/deploy/sysusers.d/radswarm.conf" /usr/local/lib/sysusers.d/radswarm.conf
systemd-sysusers /usr/local/lib/sysusers.d/radswarm.conf
if [ -S /run/udev/control ]; then
  udevadm control --reload
  udevadm trigger --subsystem-match=hidraw --subsystem-match=tty --subsystem-match=usb
fi

echo "== 3. configs in /etc/radswarm (kept if present)"
install -d -m 0755 /etc/radswarm
configs="drone.toml"
[ "$role" = ground ] && configs="ground.toml mission.toml"
for name in $configs; do
  if [ -e "/etc/radswarm/$name" ]; then
    echo "   /etc/radswarm/$name exists: kept"
  else
    install -m 0644 "$src/deploy/etc/$name" "/etc/radswarm/$name"
    echo "   /etc/radswarm/$name installed: edit it (fleet, ids, endpoints)"
  fi
done

echo "== 4. the fleet PKI in /etc/radswarm/pki (root:radswarm; keys 0640, the units join radswarm)"
install -d -m 0750 -o root -g radswarm /etc/radswarm/pki
if [ -n "$pki" ]; then
  [ -e "$pki/ca.key" ] && { echo "$0: $pki/ca.key: the CA key stays on the operator's machine" >&2; exit 2; }
  [ -f "$pki/ca.pem" ] || { echo "$0: $pki/ca.pem not found (radswarm pki init)" >&2; exit 2; }
  for file in "$pki"/*.pem; do install -m 0644 -o root -g radswarm "$file" /etc/radswarm/pki/; done
  for file in "$pki"/*.key; do
    [ -e "$file" ] && install -m 0640 -o root -g radswarm "$file" /etc/radswarm/pki/
  done
  echo "   $(find /etc/radswarm/pki -type f | wc -l) files installed"
elif [ ! -f /etc/radswarm/pki/ca.pem ]; then
  echo "   /etc/radswarm/pki is empty: copy this host's certificates and keys there (docs/deploy.md)"
  echo "   or set [security] insecure = true; until then the services exit 2 naming the file"
fi

echo "== 5. enable the $role units"
booted=""
[ -d /run/systemd/system ] && booted=yes  # not while installing into an image or a chroot
[ -n "$booted" ] && systemctl daemon-reload
[ -n "$booted" ] || now=""
if [ "$role" = drone ]; then
  enable="radswarm-router.service radswarm-fusion.service radswarm-agent.service"
  for kind in $sensors; do enable="$enable radswarm-sensor@$kind.service"; done
  target=radswarm-drone.target
else
  enable="radswarm-ground-router.service radswarm-brain.service radswarm-ground-station.service"
  target=radswarm-ground.target
fi
# shellcheck disable=SC2086  # word splitting of the unit list is intended
systemctl enable $enable
systemctl enable $now "$target"
echo "done: systemctl status $target; journalctl -u 'radswarm-*' -f"
