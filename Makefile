# Both quick-start targets create .venv from pyproject.toml on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
SCENARIO := diagrams/scenarios/kyriakopoulos1993.yaml
OUT := out/kyriakopoulos1993

.PHONY: demo test test-matrix bench bench-quick campaign docs clean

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

# The issue-11 benchmarks (bench_simulate, bench_offline, bench_alarm_classifier,
# bench_skid, bench_campaign) measure "before" (analysis/_baseline.py's commit)
# in the same run: they need the git history (git archive). Each writes its
# report to docs/results/bench_*.md (--markdown). BENCH_MINUTES: the duration
# of `make bench` measured on the 2-core development machine under load
# (20 min 20 s at load average 5-9 before bench_scaling, ~10 min, and
# bench_memory, ~7 min, were added;
# bench_simulate ~5.5 min of it).
BENCH_MINUTES := 40

bench: $(BIN)/.installed
	@echo "make bench: 9 benchmarks, about $(BENCH_MINUTES) min on 2 cores (make bench-quick: under 2 min)"
	MPLBACKEND=Agg $(BIN)/python analysis/bench_simulate.py --markdown docs/results/bench_simulate.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_offline.py --markdown docs/results/bench_offline.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_campaign.py --markdown docs/results/bench_campaign.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_skid.py --markdown docs/results/bench_skid.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_planner.py --markdown docs/results/bench_planner.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_alarm_classifier.py --markdown docs/results/bench_alarm_classifier.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_allocation.py --markdown docs/results/bench_allocation.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_scaling.py --rounds 3 --repeats 1 --markdown docs/results/bench_scaling.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_memory.py --markdown docs/results/bench_memory.md

# Every benchmark with fewer repeats and sizes and no "before" tree (--quick):
# a check that they run, with rough numbers; the pages go to out/bench/quick/.
bench-quick: $(BIN)/.installed
	@echo "make bench-quick: 9 benchmarks, about 1.5 min on 2 cores"
	MPLBACKEND=Agg $(BIN)/python analysis/bench_simulate.py --quick --markdown out/bench/quick/bench_simulate.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_offline.py --quick --markdown out/bench/quick/bench_offline.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_campaign.py --quick --markdown out/bench/quick/bench_campaign.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_skid.py --quick --markdown out/bench/quick/bench_skid.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_planner.py --quick --markdown out/bench/quick/bench_planner.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_alarm_classifier.py --quick --markdown out/bench/quick/bench_alarm_classifier.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_allocation.py --quick --markdown out/bench/quick/bench_allocation.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_scaling.py --quick --markdown out/bench/quick/bench_scaling.md
	MPLBACKEND=Agg $(BIN)/python analysis/bench_memory.py --quick --markdown out/bench/quick/bench_memory.md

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
