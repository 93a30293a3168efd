#!/usr/bin/env bash
# A throw-away PostgreSQL server on 127.0.0.1, for testing Optuna's shared storage (and an
# MLflow backend) the way a cluster uses them.
#
#   .ci/services/postgres.sh start DIR   installs Debian's postgresql if missing (as root),
#                                        creates a cluster in DIR/data, starts it and
#                                        creates the database `reap`; prints
#                                        POSTGRES_URL=postgresql://reap@127.0.0.1:PORT/reap
#   .ci/services/postgres.sh stop DIR    stops that server
#
# Exit status 3 from start: postgresql is not installed and cannot be; callers skip.
# Trust authentication on 127.0.0.1 only: a test server, never a deployment.
set -euo pipefail

action="${1:?usage: postgres.sh start|stop DIR}"
dir="$(mkdir -p "${2:?usage: postgres.sh start|stop DIR}" && cd "$2" && pwd)"
port="${REAP_POSTGRES_PORT:-15432}"

log() { echo "postgres.sh: $*" >&2; }

bindir() {
  local found
  found="$(ls -d /usr/lib/postgresql/*/bin 2> /dev/null | sort -V | tail -n 1)"
  [[ -n "$found" && -x "$found/initdb" ]] && echo "$found"
}

ensure_packages() {
  bindir > /dev/null && return 0
  if [[ "$(id -u)" != 0 ]] || ! command -v apt-get > /dev/null; then
    log "postgresql is not installed, and this user cannot apt-get install it"
    exit 3
  fi
  log "installing postgresql (Debian package)"
  export DEBIAN_FRONTEND=noninteractive
  if ! { apt-get update -q > "$dir/apt.log" 2>&1 && apt-get install -y -q postgresql >> "$dir/apt.log" 2>&1; }; then
    log "apt-get could not install postgresql; see $dir/apt.log"
    exit 3
  fi
}

# PostgreSQL refuses to run as root: as root, the server runs as the package's user.
as_owner() {
  if [[ "$(id -u)" == 0 ]]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

case "$action" in
  start)
    ensure_packages
    bin="$(bindir)"
    # As root the server's user must reach its files, and DIR may sit in a private
    # temporary folder: the cluster then lives in a folder of its own, named in DIR/pgdata.
    if [[ "$(id -u)" == 0 ]]; then
      pgdata="$(mktemp -d "${TMPDIR_POSTGRES:-/tmp}/reap-postgres.XXXXXX")"
      chown postgres:postgres "$pgdata"
    else
      pgdata="$dir/pg"
      mkdir -p "$pgdata"
    fi
    echo "$pgdata" > "$dir/pgdata"
    as_owner mkdir -p "$pgdata/data" "$pgdata/socket"
    as_owner "$bin/initdb" -D "$pgdata/data" -U reap --auth=trust -E UTF8 > "$dir/initdb.log" 2>&1
    as_owner "$bin/pg_ctl" -D "$pgdata/data" -l "$pgdata/server.log" -w -t 60 \
      -o "-p $port -k $pgdata/socket -c listen_addresses=127.0.0.1" start > /dev/null
    as_owner "$bin/createdb" -h 127.0.0.1 -p "$port" -U reap reap
    echo "POSTGRES_URL=postgresql://reap@127.0.0.1:$port/reap"
    ;;
  stop)
    bin="$(bindir || true)"
    pgdata="$(cat "$dir/pgdata" 2> /dev/null || true)"
    if [[ -n "$bin" && -n "$pgdata" && -f "$pgdata/data/postmaster.pid" ]]; then
      as_owner "$bin/pg_ctl" -D "$pgdata/data" -m fast -w stop > /dev/null || true
    fi
    [[ -n "$pgdata" && "$pgdata" == */reap-postgres.* ]] && rm -rf "$pgdata"
    ;;
  *)
    echo "usage: postgres.sh start|stop DIR" >&2
    exit 2
    ;;
esac
