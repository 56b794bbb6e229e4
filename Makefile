# Two commands for a newcomer: `make run` (the application on the demo) and `make test`.
# Both go through `make setup`, which is idempotent: it rebuilds .venv only when pyproject.toml changes.
VENV := .venv
STAMP := $(VENV)/.setup-done

.PHONY: setup run test test-all test-x11 lint types bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml requirements-lock.txt scripts/setup.sh tools/gltf/package-lock.json
	bash scripts/setup.sh
	touch $(STAMP)

run: setup
	$(VENV)/bin/paak-studio

# The quick loop while working: every test but those marked slow (placements, the app's searches), lint, types.
# On every core (pytest-xdist), a file's tests in one worker: its module fixtures (a built room, a posed clip) are
# made once, and the application's tests share one Qt process; the ten slowest are listed at the end.
test: setup
	$(VENV)/bin/pytest -q -m "not slow" -n auto --dist loadfile --durations=10
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

# Everything, as CI runs it (.ci/run): then the application's tests once more on a real X server (Xvfb, Qt's
# xcb platform), as a designer runs it; `make setup` installs Xvfb when run as root.
test-all: setup
	$(VENV)/bin/pytest -q --hypothesis-profile=thorough
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(MAKE) test-x11

test-x11: setup
	@command -v xvfb-run >/dev/null || { echo "test-x11: needs Xvfb (sudo apt-get install -y xvfb)"; exit 1; }
	XDG_RUNTIME_DIR=$${XDG_RUNTIME_DIR:-$$(mktemp -d)} xvfb-run -a -s "-screen 0 1600x1000x24" \
		env QT_QPA_PLATFORM=xcb $(VENV)/bin/pytest -q tests/test_app.py

lint: setup
	$(VENV)/bin/ruff check .

types: setup
	$(VENV)/bin/mypy

bench: setup
	for script in benchmarks/bench_*.py; do $(VENV)/bin/python $$script || exit 1; done

clean:
	rm -rf $(VENV) build dist out

# The PyInstaller bundle (issue 7, docs/packaging.md): dist/paak-studio/ with the executables paak-studio and paak,
# packed as dist/paak-studio-VERSION-linux-x86_64.tar.gz; `make bundle-test` smoke-tests it in a clean environment.
BUNDLE_VERSION := $(shell sed -n 's/^version = "\(.*\)"/\1/p' pyproject.toml)
BUNDLE_TARBALL := dist/paak-studio-$(BUNDLE_VERSION)-linux-x86_64.tar.gz

.PHONY: bundle bundle-test

bundle: setup
	$(VENV)/bin/python -m pip install --quiet -c requirements-lock.txt -e ".[bundle]"
	rm -rf dist/paak-studio $(BUNDLE_TARBALL)
	$(VENV)/bin/pyinstaller --noconfirm --clean --log-level WARN --distpath dist --workpath build/pyinstaller \
		packaging/paak-studio.spec
	cp packaging/paak-studio.desktop packaging/paak-studio.png packaging/install.sh dist/paak-studio/
	tar -C dist -czf $(BUNDLE_TARBALL) paak-studio
	du -sh dist/paak-studio $(BUNDLE_TARBALL)

bundle-test:
	bash packaging/smoke_test.sh
