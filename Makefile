# Both quick-start targets create .venv from pyproject.toml on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
SCENARIO := diagrams/scenarios/kyriakopoulos1993.yaml
OUT := out/kyriakopoulos1993

.PHONY: demo test test-matrix bench campaign docs clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[test]'
	touch $@

# `make demo DEMO_FLAGS=--animate` also writes figures/fig7.gif (slower).
DEMO_FLAGS ?=

demo: $(BIN)/.installed
	MPLBACKEND=Agg $(BIN)/pfs-drake simulate $(SCENARIO) --controller pfs --out $(OUT) --replay $(DEMO_FLAGS)
	MPLBACKEND=Agg $(BIN)/pfs-drake simulate $(SCENARIO) --controller nominal --out $(OUT)-nominal --replay $(DEMO_FLAGS)

test: $(BIN)/.installed
	MPLBACKEND=Agg $(BIN)/python -m pytest

# The reference tests under forced CPU kernels and perturbed inputs (.ci/run).
test-matrix: $(BIN)/.installed
	MPLBACKEND=Agg $(BIN)/python tests/run_reference_matrix.py

# The issue-11 benchmarks (bench_simulate, bench_offline, bench_alarm_classifier)
# measure "before" (analysis/_baseline.py's commit) in the same run: they need
# the git history (git archive).
bench: $(BIN)/.installed
	MPLBACKEND=Agg $(BIN)/python analysis/bench_simulate.py
	MPLBACKEND=Agg $(BIN)/python analysis/bench_offline.py
	MPLBACKEND=Agg $(BIN)/python analysis/bench_campaign.py
	MPLBACKEND=Agg $(BIN)/python analysis/bench_skid.py
	MPLBACKEND=Agg $(BIN)/python analysis/bench_planner.py
	MPLBACKEND=Agg $(BIN)/python analysis/bench_alarm_classifier.py
	MPLBACKEND=Agg $(BIN)/python analysis/bench_allocation.py
	MPLBACKEND=Agg $(BIN)/python analysis/bench_scaling.py --rounds 3 --repeats 1

# The shipped campaign (docs/campaigns.md): 200 scenarios x all
# controllers + the optimal reference, on every core; add RESUME=--resume to
# continue an interrupted run.
campaign: $(BIN)/.installed
	MPLBACKEND=Agg $(BIN)/pfs-drake campaign diagrams/campaigns/crossings.yaml --out out/campaign $(RESUME)
	# The campaign's own tables (no wall times in them) are the docs' result page.
	cp out/campaign/summary.md docs/results/campaign_crossings.md

# The documentation site (mkdocs.yml, docs/) into out/site; --strict fails on
# any warning (broken links or anchors, pages missing from the nav).
$(BIN)/.installed-docs: $(BIN)/.installed
	$(BIN)/python -m pip install -q -e '.[docs]'
	touch $@

docs: $(BIN)/.installed-docs
	$(BIN)/mkdocs build --strict -d out/site

clean:
	rm -rf $(VENV) out
