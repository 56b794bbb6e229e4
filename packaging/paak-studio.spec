# PyInstaller spec of the PAAK Studio bundle (issue 7): one folder, dist/paak-studio/, with two executables,
# `paak-studio` (app.main:main) and `paak` (paak.cli:main), sharing one _internal/ folder.
#
#   .venv/bin/pyinstaller --noconfirm --clean --distpath dist --workpath build/pyinstaller packaging/paak-studio.spec
#
# (`make bundle` does this.) PAAK_BUNDLE_TRIM=0 builds without the trimming below, to measure what it saves.
#
# Layout: the code finds its data through importlib.resources in the package paak.resources (paak/resources/),
# which PyInstaller lays out as _internal/paak/resources/; the validation rooms and clips stay out (tests only).
# pylint: disable=undefined-variable  (Analysis, PYZ, EXE, COLLECT, SPECPATH are given by PyInstaller)

import fnmatch
import importlib.util
import os
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files

ROOT = Path(SPECPATH).resolve().parent
PACKAGING = ROOT / "packaging"
TRIM = os.environ.get("PAAK_BUNDLE_TRIM", "1") != "0"

OPEN3D = Path(importlib.util.find_spec("open3d").origin).parent  # located, not imported
# --- what the bundle carries besides the traced Python modules -----------------------------------------------------
RESOURCES = ROOT / "paak" / "resources"
datas = [(str(RESOURCES / part), f"paak/resources/{part}") for part in ("keyframes", "postures", "demo", "clips", "body")]
datas += [
    (str(RESOURCES / "labels.json"), "paak/resources"),
    (str(OPEN3D / "resources"), "open3d/resources"),  # Filament materials, fonts, IBL: the renderer needs them
]
datas += collect_data_files("mannequin")  # mannequin/assets/*.npz (read through importlib.resources)

# open3d/__init__ finds these next to itself (no PyInstaller hook for Open3D ships with hooks-contrib).
binaries = [(str(OPEN3D / name), "open3d") for name in ("libc++.so.1", "libc++abi.so.1", "libtbb.so.12")]

hiddenimports = [
    "open3d.cpu.pybind",
    "open3d.visualization.rendering",
    "app.render_process",  # started in a child process by name
    "multiprocessing.connection",
]

# --- trimming -----------------------------------------------------------------------------------------------------
excludes = ["tkinter", "_tkinter", "tensorboard", "IPython", "jedi", "pytest", "_pytest", "pytest_qt", "ruff",
            "setuptools", "pip",
            "ray",  # paak batch is for clusters and pip installs (the [batch] extra); the bundle's says it needs Ray
            "torch", "sympy",  # only paak train uses torch (the [train] extra, issue 27); the bundle's says it needs it
            "pxr"]  # USD export (the [usd] extra, 157 MB installed, and no PyInstaller hook for its plug-in files):
            # the bundle's File > Export USDZ and --usdz say they need usd-core (docs/usd.md)
runtime_hooks = []
if TRIM:
    excludes += [
        # open3d imports draw_plotly (plotly, dash) and open3d.ml unconditionally; packaging/rthook_stubs.py
        # answers those imports with empty stand-ins. Nothing else in the app uses them.
        "plotly", "_plotly_utils", "dash", "flask", "werkzeug", "ipywidgets", "nbformat", "comm", "widgetsnbextension",
        "jupyterlab_widgets", "jupyter_core", "traitlets", "pandas", "matplotlib", "open3d.ml", "open3d._ml3d",
        "open3d.visualization.tensorboard_plugin", "open3d.web_visualizer", "notebook", "pyarrow",
        # Qt modules PAAK Studio does not use (PySide6-Essentials has no WebEngine/3D/Multimedia, listed for safety)
        "PySide6.QtWebEngineCore", "PySide6.QtWebEngineWidgets", "PySide6.QtWebEngineQuick", "PySide6.Qt3DCore",
        "PySide6.Qt3DRender", "PySide6.Qt3DExtras", "PySide6.QtMultimedia", "PySide6.QtMultimediaWidgets",
        "PySide6.QtQuick", "PySide6.QtQuickWidgets", "PySide6.QtQuickControls2", "PySide6.QtQml", "PySide6.QtQuick3D",
        "PySide6.QtCharts", "PySide6.QtDataVisualization", "PySide6.QtDesigner", "PySide6.QtHelp", "PySide6.QtUiTools",
        "PySide6.QtSql", "PySide6.QtTest", "PySide6.QtPdf", "PySide6.QtPdfWidgets", "PySide6.QtBluetooth",
        "PySide6.QtNfc", "PySide6.QtPositioning", "PySide6.QtLocation", "PySide6.QtSerialPort", "PySide6.QtSensors",
        "PySide6.QtWebSockets", "PySide6.QtHttpServer", "PySide6.QtRemoteObjects", "PySide6.QtScxml",
        "PySide6.QtStateMachine", "PySide6.QtTextToSpeech", "PySide6.QtSpatialAudio", "PySide6.QtGraphs",
        "PySide6.QtConcurrent",
        # pyqtgraph optional back-ends
        "pyqtgraph.opengl", "pyqtgraph.jupyter", "pyqtgraph.examples", "OpenGL", "cupy", "numba", "h5py",
    ]
    runtime_hooks.append(str(PACKAGING / "rthook_stubs.py"))

# Files dropped from the collected TOCs (matched against the destination path inside _internal/).
DROP = [
    "*.a", "*.pyi", "*.h", "*.hpp", "*.cuh", "*.cmake",
    "open3d/cpu/open3d_torch_ops.so", "open3d/examples/*", "open3d/labextension/*", "open3d/nbextension/*",
    "open3d/_ml3d/*", "open3d/ml/*",
    "PySide6/Qt/translations/*", "PySide6/Qt/qml/*", "PySide6/Qt/metatypes/*", "PySide6/Qt/libexec/*",
    "PySide6/Qt/plugins/qmltooling/*", "PySide6/Qt/plugins/designer/*", "PySide6/Qt/plugins/sqldrivers/*",
    "PySide6/Qt/plugins/platforms/libqeglfs.so", "PySide6/Qt/plugins/platforms/libqlinuxfb.so",
    "PySide6/Qt/plugins/platforms/libqvnc.so", "PySide6/Qt/plugins/platforms/libqvkkhrdisplay.so",
    "PySide6/Qt/plugins/platforms/libqminimalegl.so", "PySide6/Qt/plugins/egldeviceintegrations/*",
    "PySide6/Qt/lib/libQt6EglFs*", "PySide6/Qt/lib/libQt6Quick*", "PySide6/Qt/lib/libQt6Qml*",
    "PySide6/Qt/lib/libQt6Designer*", "PySide6/Qt/lib/libQt6Lottie*", "PySide6/Qt/lib/libQt6Labs*",
    "PySide6/Qt/lib/libQt6WaylandCompositor*", "PySide6/Qt/lib/libQt6Test*", "PySide6/Qt/lib/libQt6Sql*",
    "PySide6/Qt/lib/libQt6Help*", "PySide6/Qt/lib/libQt6UiTools*",
] if TRIM else []


def trimmed(toc):
    """The TOC without the entries whose destination matches DROP."""
    kept = [entry for entry in toc if not any(fnmatch.fnmatch(entry[0], pattern) for pattern in DROP)]
    print(f"paak-studio.spec: dropped {len(toc) - len(kept)} of {len(toc)} entries")
    return kept


# --- one analysis for both entry points: one module set, one _internal/ -------------------------------------------
a = Analysis(
    [str(PACKAGING / "launch_studio.py"), str(PACKAGING / "launch_paak.py")],
    pathex=[str(ROOT)],  # app/ and paak/ from the work tree (the venv has them as an editable install)
    binaries=binaries,
    datas=datas,
    hiddenimports=hiddenimports,
    hookspath=[],
    runtime_hooks=runtime_hooks,
    excludes=excludes,
    noarchive=False,
)
a.binaries = trimmed(a.binaries)
a.datas = trimmed(a.datas)
pyz = PYZ(a.pure)

# a.scripts = PyInstaller's runtime hooks, then the two entry scripts: each executable takes the hooks and its own.
hooks = [entry for entry in a.scripts if entry[0] not in ("launch_studio", "launch_paak")]
studio_script = [entry for entry in a.scripts if entry[0] == "launch_studio"]
cli_script = [entry for entry in a.scripts if entry[0] == "launch_paak"]
assert studio_script and cli_script, [entry[0] for entry in a.scripts]

common = dict(debug=False, bootloader_ignore_signals=False, strip=False, upx=False, console=True,
              exclude_binaries=True)
studio = EXE(pyz, hooks + studio_script, [], name="paak-studio", **common)
cli = EXE(pyz, hooks + cli_script, [], name="paak", **common)

coll = COLLECT(studio, cli, a.binaries, a.datas, strip=False, upx=False, name="paak-studio")
