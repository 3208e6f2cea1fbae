#!/bin/sh
# Entrypoint of the image (installed as cosim-entrypoint). Runs the command it is given, with
# three additions for the compose services (docker-compose.yml, docs/compose.md):
#
#   setup                  the one-shot first service of a compose run: choose the run id
#                          (COSIM_RUN_ID, else <scenario>-<UTC time>-<random>), write it to
#                          /run/cosim/run-id (a volume every service mounts), make /app/out (the
#                          ./out mount) writable for COSIM_UID:COSIM_GID or say why it is not
#   cosim node|run ...     the run id is appended (--run-id; for `cosim run` also --out
#                          /app/out/<run id>) unless the command gives one
#   flightstack sitl ...   stops at once, with what to do, when no PX4 build is mounted; else
#                          PX4 works in /app/out/<run id>/px4 (its flight log stays there) and
#                          the flight writes /app/out/<run id> (--workdir, offboard --out)
#   flightstack hil ...    the same check; then the run folder is /app/out/<run id> (--out)
#                          and the sensor setting COSIM_HIL_SENSORS (--sensors)
set -eu

RUN_ID_FILE=${COSIM_RUN_ID_FILE:-/run/cosim/run-id}
OUT=${COSIM_RESULTS_DIR:-/app/out}

err() { echo "cosim-entrypoint: $*" >&2; }

run_id() {
    if [ -n "${COSIM_RUN_ID:-}" ]; then
        echo "$COSIM_RUN_ID"
    elif [ -r "$RUN_ID_FILE" ]; then
        cat "$RUN_ID_FILE"
    fi
}

has_option() {  # has_option NAME ARG...
    name=$1; shift
    for a in "$@"; do
        case "$a" in "$name" | "$name"=*) return 0 ;; esac
    done
    return 1
}

setup() {
    id=${COSIM_RUN_ID:-${COSIM_SCENARIO:-quad_cube}-$(date -u +%Y%m%d-%H%M%S)-$(od -An -N2 -tx1 /dev/urandom | tr -d ' \n')}
    case "$id" in
        *[!A-Za-z0-9_.-]* | "") err "COSIM_RUN_ID must be letters, digits, '_', '-', '.', got '$id'"; exit 2 ;;
    esac
    printf '%s\n' "$id" >"$RUN_ID_FILE.tmp" && mv "$RUN_ID_FILE.tmp" "$RUN_ID_FILE"
    chmod 0644 "$RUN_ID_FILE"
    uid=${COSIM_UID:-1000} gid=${COSIM_GID:-1000}
    if [ -d "$OUT" ]; then
        # Docker creates a missing ./out as root: hand it to the user the services run as
        if [ "$(stat -c %u "$OUT")" = 0 ] && [ "$uid" != 0 ] && [ -z "$(ls -A "$OUT")" ]; then
            chown "$uid:$gid" "$OUT"
        fi
        if [ "$(id -u)" = "$uid" ]; then as_user=""; else
            as_user="setpriv --reuid=$uid --regid=$gid --clear-groups"; fi
        if ! $as_user test -w "$OUT"; then
            err "./out (owner uid $(stat -c %u "$OUT")) is not writable by uid $uid gid $gid, the" \
                "user the services run as: set COSIM_UID/COSIM_GID to your ids (id -u, id -g)"
            exit 2
        fi
    fi
    echo "run id $id: results in ./out/$id (services run as uid $uid gid $gid)"
}

check_px4() {
    bin=${PX4_SITL_BIN:-/px4/bin/px4}
    if [ ! -x "$bin" ] || [ ! -f "$(dirname "$(dirname "$bin")")/etc/init.d-posix/rcS" ]; then
        err "no PX4 SITL build mounted ($bin not found): set PX4_SITL_DIR to your PX4" \
            "build folder (the one holding bin/px4 and etc/, e.g. PX4-Autopilot/build/px4_sitl_default)," \
            "or use a prebuilt PX4 SITL image (docs/compose.md)"
        exit 2
    fi
}

if [ "${1:-}" = setup ]; then
    setup
    exit 0
fi

# compose's hil profile: the sensor setting (default | perfect)
if [ -n "${COSIM_HIL_SENSORS:-}" ] && [ "${1:-}" = flightstack ] && [ "${2:-}" = hil ]; then
    case "$COSIM_HIL_SENSORS" in
        default | perfect) ;;
        *) err "COSIM_HIL_SENSORS must be default or perfect, got '$COSIM_HIL_SENSORS'"; exit 2 ;;
    esac
    if ! has_option --sensors "$@"; then
        shift 2
        set -- flightstack hil --sensors "$COSIM_HIL_SENSORS" "$@"
    fi
fi

if [ "${1:-}" = cosim ] && { [ "${2:-}" = node ] || [ "${2:-}" = run ]; }; then
    id=$(run_id)
    if [ -n "$id" ] && ! has_option --run-id "$@"; then
        set -- "$@" --run-id "$id"
        if [ "$2" = run ] && ! has_option --out "$@"; then
            set -- "$@" --out "$OUT/$id"
        fi
    fi
fi

if [ "${1:-}" = flightstack ] && [ "${2:-}" = sitl ]; then
    check_px4
    id=$(run_id)
    if [ -n "$id" ] && ! has_option --workdir "$@"; then
        # PX4's working folder (parameters, flight log) and the flight's outputs, per run
        shift 2
        set -- flightstack sitl --workdir "$OUT/$id/px4" "$@"
        if ! has_option --out "$@"; then
            set -- "$@" --out "$OUT/$id"
        fi
    fi
fi

if [ "${1:-}" = flightstack ] && [ "${2:-}" = hil ]; then
    check_px4
    id=$(run_id)
    if [ -n "$id" ] && ! has_option --out "$@"; then
        # the whole run folder (co-simulation, flight, PX4's logs); hil's options go before "--"
        shift 2
        set -- flightstack hil --out "$OUT/$id" "$@"
    fi
fi

exec "$@"
