#!/usr/bin/env bash
# Usage: scripts/apt-need.sh WHAT COMMAND=PACKAGE [COMMAND=PACKAGE ...] [-- EXTRA_PACKAGE ...]
# Installs the Debian packages whose command is missing (as root: one apt-get update, one
# apt-get install, timed); otherwise prints one line saying what to install and fails.
set -euo pipefail
what="$1"; shift
missing=() extra=() after=0
for arg in "$@"; do
  if [ "$arg" = "--" ]; then after=1; continue; fi
  if [ "$after" = 1 ]; then extra+=("$arg"); continue; fi
  cmd="${arg%%=*}" pkg="${arg#*=}"
  command -v "$cmd" >/dev/null 2>&1 || missing+=("$pkg")
done
[ "${#missing[@]}" -eq 0 ] && exit 0
pkgs=("${missing[@]}" "${extra[@]}")
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "$what needs Debian packages: sudo apt-get install -y --no-install-recommends ${pkgs[*]}" >&2
  exit 1
fi
start=$(date +%s)
echo "$what: installing ${pkgs[*]} (Debian, once) ..."
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq >/dev/null
apt-get install -y -qq --no-install-recommends "${pkgs[@]}" >/dev/null
echo "$what: installed in $(( $(date +%s) - start )) s"
