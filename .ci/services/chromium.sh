#!/usr/bin/env bash
# Debian's Chromium, for the tests that look at the Snakemake report and the MLflow UI in a
# real browser (Playwright drives it; its own browser downloads come from hosts CI cannot
# reach, so it is pointed at this one).
#
#   .ci/services/chromium.sh start DIR   installs Debian's chromium if missing (as root) and
#                                        prints CHROMIUM=/path/to/chromium
#   .ci/services/chromium.sh stop DIR    nothing to stop (a browser lives as long as its test)
#
# Exit status 3 from start: chromium is not installed and cannot be; callers skip.
set -euo pipefail

action="${1:?usage: chromium.sh start|stop DIR}"
log() { echo "chromium.sh: $*" >&2; }

find_chromium() {
  local name
  for name in chromium chromium-browser; do
    command -v "$name" 2> /dev/null && return 0
  done
  return 1
}

case "$action" in
  start)
    if ! find_chromium > /dev/null; then
      if [[ "$(id -u)" != 0 ]] || ! command -v apt-get > /dev/null; then
        log "chromium is not installed, and this user cannot apt-get install it"
        exit 3
      fi
      log "installing Debian's chromium"
      if ! { apt-get update -qq > /dev/null \
        && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium > /dev/null; }; then
        log "apt-get could not install chromium"
        exit 3
      fi
    fi
    echo "CHROMIUM=$(find_chromium)"
    ;;
  stop) ;;
  *)
    log "unknown action $action"
    exit 2
    ;;
esac
