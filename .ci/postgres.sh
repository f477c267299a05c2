#!/usr/bin/env bash
# Start a throw-away PostgreSQL server on 127.0.0.1 for the monitoring store's tests and print
# the URL they read (VBISI_TEST_POSTGRES_URL). Run as root (CI): installs Debian's postgresql
# package when missing, creates a cluster in a temporary folder owned by the postgres user,
# listening on 127.0.0.1 only, with a user and a database "vbisi" (password "vbisi").
# Usage:  export VBISI_TEST_POSTGRES_URL="$(.ci/postgres.sh)"
set -euo pipefail
PORT="${VBISI_PG_PORT:-54329}"
if ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then
    apt-get update >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y postgresql >&2
fi
BIN="$(dirname "$(ls -d /usr/lib/postgresql/*/bin/initdb | sort -V | tail -1)")"
DATA="$(mktemp -d /tmp/vbisi-pg.XXXXXX)"
chown postgres:postgres "$DATA"
PWFILE="$DATA/.pw"
echo "vbisi" >"$PWFILE"
chown postgres:postgres "$PWFILE"
su postgres -s /bin/sh -c "'$BIN/initdb' -D '$DATA/db' -U postgres --auth-local=trust --auth-host=scram-sha-256 --pwfile='$PWFILE'" >&2
su postgres -s /bin/sh -c "'$BIN/pg_ctl' -D '$DATA/db' -l '$DATA/log' -w start -o \"-c listen_addresses=127.0.0.1 -c port=$PORT -c unix_socket_directories='$DATA'\"" >&2
su postgres -s /bin/sh -c "'$BIN/psql' -h '$DATA' -p $PORT -U postgres -v ON_ERROR_STOP=1 -q -c \"CREATE ROLE vbisi LOGIN PASSWORD 'vbisi'\" -c 'CREATE DATABASE vbisi OWNER vbisi'" >&2
echo "postgresql://vbisi:vbisi@127.0.0.1:$PORT/vbisi"
