# Two commands for a newcomer: `make run` (the application on the demo) and `make test`.
# Both go through `make setup`, which is idempotent: it rebuilds .venv only when pyproject.toml changes.
VENV := .venv
STAMP := $(VENV)/.setup-done

.PHONY: setup run test test-all lint types bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh tools/gltf/package-lock.json
	bash scripts/setup.sh
	touch $(STAMP)

run: setup
	$(VENV)/bin/paak-studio

# The quick loop while working: every test but those marked slow (placements, the app's searches), lint, types.
test: setup
	$(VENV)/bin/pytest -q -m "not slow"
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

# Everything, as CI runs it (.ci/run).
test-all: setup
	$(VENV)/bin/pytest -q
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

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
	$(VENV)/bin/python -m pip install --quiet -e ".[bundle]"
	rm -rf dist/paak-studio $(BUNDLE_TARBALL)
	$(VENV)/bin/pyinstaller --noconfirm --clean --log-level WARN --distpath dist --workpath build/pyinstaller \
		packaging/paak-studio.spec
	cp packaging/paak-studio.desktop packaging/paak-studio.png packaging/install.sh dist/paak-studio/
	tar -C dist -czf $(BUNDLE_TARBALL) paak-studio
	du -sh dist/paak-studio $(BUNDLE_TARBALL)

bundle-test:
	bash packaging/smoke_test.sh
