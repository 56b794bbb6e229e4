#!/usr/bin/env bash
# Installs an unpacked PAAK Studio bundle for the current user (no root needed):
#   ~/.local/opt/paak-studio/                                the bundle (paak-studio, paak, _internal/)
#   ~/.local/bin/{paak-studio,paak}                          links to the two executables
#   ~/.local/share/applications/paak-studio.desktop          the desktop entry (menu, "Open with" for .glb)
#   ~/.local/share/icons/hicolor/256x256/apps/paak-studio.png
# Usage, from the unpacked tarball:  ./install.sh            (or: ./install.sh --uninstall)
# PREFIX (default ~/.local) moves all of it.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
PREFIX=${PREFIX:-$HOME/.local}
OPT=$PREFIX/opt/paak-studio
APPS=$PREFIX/share/applications
ICONS=$PREFIX/share/icons/hicolor/256x256/apps
BIN=$PREFIX/bin

refresh() {
    command -v update-desktop-database >/dev/null && update-desktop-database -q "$APPS" || true
    command -v gtk-update-icon-cache >/dev/null && gtk-update-icon-cache -q -t "$PREFIX/share/icons/hicolor" || true
}

if [[ ${1:-} == --uninstall ]]; then
    rm -rf "$OPT" "$APPS/paak-studio.desktop" "$ICONS/paak-studio.png"
    for exe in paak-studio paak; do [[ -L $BIN/$exe ]] && rm -f "$BIN/$exe"; done
    refresh
    echo "install.sh: PAAK Studio removed"
    exit 0
fi

for needed in paak-studio paak _internal paak-studio.desktop paak-studio.png; do
    [[ -e $HERE/$needed ]] || { echo "install.sh: $HERE/$needed missing: run me from the unpacked bundle" >&2; exit 1; }
done

mkdir -p "$(dirname "$OPT")" "$APPS" "$ICONS" "$BIN"
staging=$(mktemp -d "$(dirname "$OPT")/.paak-studio.XXXXXX")
cp -a "$HERE/." "$staging/"
rm -rf "$OPT"
mv "$staging" "$OPT"
chmod 755 "$OPT"

# The desktop entry with the absolute path of the installed executable (Exec=paak-studio %F needs it on PATH).
sed -e "s|^Exec=paak-studio|Exec=$OPT/paak-studio|" -e "s|^TryExec=paak-studio|TryExec=$OPT/paak-studio|" \
    "$HERE/paak-studio.desktop" > "$APPS/paak-studio.desktop"
install -m 644 "$HERE/paak-studio.png" "$ICONS/paak-studio.png"
ln -sfn "$OPT/paak-studio" "$BIN/paak-studio"
ln -sfn "$OPT/paak" "$BIN/paak"
refresh

echo "install.sh: installed in $OPT"
echo "  the application: $BIN/paak-studio   the command line: $BIN/paak"
case ":$PATH:" in *":$BIN:"*) ;; *) echo "  (add $BIN to your PATH to run them by name)";; esac
