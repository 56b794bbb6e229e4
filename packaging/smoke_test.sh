#!/usr/bin/env bash
# Smoke test of the built bundle (make bundle-test), run in a clean environment: no venv on PATH, a fresh HOME,
# no DISPLAY (so the launchers choose EGL_PLATFORM=surfaceless and QT_QPA_PLATFORM=offscreen).
#   1. paak-studio --version
#   2. paak demo --out DIR: placement.json and populated.glb exist, and the GLB validates (Khronos, 0 errors)
#   3. paak-studio DEMO_SCENE DEMO_CLIP --screenshot OUT.png --place: a non-trivial PNG
# Every check runs; the script lists what failed and exits 1 if anything did.
# BUNDLE (default dist/paak-studio) selects another build; SMOKE_TIMEOUT (default 900 s) bounds each command.
set -uo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUNDLE=$(cd "${BUNDLE:-$ROOT/dist/paak-studio}" && pwd) || { echo "smoke: no bundle; run make bundle" >&2; exit 1; }
TIMEOUT=${SMOKE_TIMEOUT:-900}
WORK=$(mktemp -d /tmp/paak-smoke.XXXXXX)
DEMO_SCENE=$BUNDLE/_internal/paak/resources/demo/living_room.glb
DEMO_CLIP=$BUNDLE/_internal/paak/resources/clips/sit_down.npz
failed=()

clean() {  # run "$@" with nothing of this shell's environment but a minimal PATH and an empty HOME
    env -i PATH=/usr/bin:/bin HOME="$(mktemp -d "$WORK/home.XXXXXX")" timeout "$TIMEOUT" "$@"
}

check() {  # check NAME COMMAND...: run, time and log it
    local name=$1 start status
    shift
    start=$EPOCHREALTIME
    "$@" >"$WORK/$name.log" 2>&1
    status=$?
    printf 'smoke: %-12s exit %3d  %6.1f s  (log: %s)\n' "$name" "$status" "$(awk -v a="$start" -v b="$EPOCHREALTIME" 'BEGIN{print b-a}')" \
        "$WORK/$name.log"
    if ((status != 0)); then
        failed+=("$name (exit $status)")
        tail -n 15 "$WORK/$name.log" | sed 's/^/    | /'
    fi
    return $status
}

for path in "$BUNDLE/paak-studio" "$BUNDLE/paak" "$DEMO_SCENE" "$DEMO_CLIP"; do
    [[ -e $path ]] || failed+=("missing $path")
done

# 1. the application's version
if check version clean "$BUNDLE/paak-studio" --version; then
    echo "    $(head -n 1 "$WORK/version.log")"
fi
check cli-version clean "$BUNDLE/paak" --version && echo "    $(head -n 1 "$WORK/cli-version.log")"

# 2. the headless demo and its GLB
if check demo clean "$BUNDLE/paak" demo --out "$WORK/demo"; then
    for file in placement.json populated.glb; do
        [[ -s $WORK/demo/$file ]] || failed+=("demo: $file missing or empty")
    done
    if [[ -s $WORK/demo/populated.glb ]]; then
        if [[ -d $ROOT/tools/gltf/node_modules ]] && command -v node >/dev/null; then
            (cd "$ROOT/tools/gltf" && node validate.mjs "$WORK/demo/populated.glb") >"$WORK/validate.json" 2>&1
            errors=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["issues"]["numErrors"])' \
                     "$WORK/validate.json" 2>/dev/null || echo "?")
            echo "smoke: validator   $errors error(s) in populated.glb"
            [[ $errors == 0 ]] || failed+=("glTF validator: $errors error(s), see $WORK/validate.json")
        else
            failed+=("glTF validator not installed (npm ci in tools/gltf)")
        fi
    fi
fi

# 3. the application draws the demo after a placement
if check screenshot clean "$BUNDLE/paak-studio" "$DEMO_SCENE" "$DEMO_CLIP" --screenshot "$WORK/shot.png" --place; then
    if [[ -s $WORK/shot.png ]]; then
        # non-trivial: a real PNG, at least 200x200, over 20 kB (a blank window compresses to a few kB)
        info=$(python3 - "$WORK/shot.png" <<'PY'
import struct, sys
data = open(sys.argv[1], "rb").read()
assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
width, height = struct.unpack(">II", data[16:24])
print(width, height, len(data))
PY
)
        read -r width height bytes <<<"${info:-0 0 0}"
        echo "smoke: screenshot  ${width}x${height}, $bytes bytes"
        ((width >= 200 && height >= 200 && bytes > 20000)) || failed+=("screenshot trivial: ${width}x${height} $bytes B")
    else
        failed+=("screenshot: $WORK/shot.png not written")
    fi
fi

if ((${#failed[@]})); then
    echo "smoke: FAILED:"
    printf '  - %s\n' "${failed[@]}"
    exit 1
fi
echo "smoke: all passed ($WORK)"
