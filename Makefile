# Two commands for a newcomer: `make run` (the application on the demo) and `make test`.
# Both go through `make setup`, which is idempotent: it rebuilds .venv only when pyproject.toml changes.
VENV := .venv
STAMP := $(VENV)/.setup-done

.PHONY: setup run test lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh tools/gltf/package-lock.json
	bash scripts/setup.sh
	touch $(STAMP)

run: setup
	$(VENV)/bin/paak-studio

test: setup
	$(VENV)/bin/pytest -q
	$(VENV)/bin/ruff check .

lint: setup
	$(VENV)/bin/ruff check .

bench: setup
	for script in benchmarks/bench_*.py; do $(VENV)/bin/python $$script || exit 1; done

clean:
	rm -rf $(VENV) build dist out
