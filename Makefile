# lta-hil: make demo runs the main job, make test the test suite. Both create .venv if absent.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out/demo

SOAK_OUT ?= out/soak
SOAK_SEEDS ?= 1 2 3
SOAK_HOURS ?= 6
# The lockstep soaks' options: issue 15's, Dryden scale 1 with the split LQ servo (its
# lateral loop the multi-model one, lqi-split-mm) under the layers the envelope keeps (the
# governor at TG_FRAC 0.8 with its planned pay-out and filtered load cells, the wind fed
# forward, the 7 deg ceiling, the stall guard), as its three 6 h soaks passed
# (SOAK_ARGS= for the default design at the fault table's scale 0.5).
SOAK_LAYERS := tools/experiments/results/turbulence
SOAK_ARGS ?= --scale 1 --params tools/design/results/compare/gains/lqi-split-mm.parm \
	--params $(SOAK_LAYERS)/tg_frac08.parm --params $(SOAK_LAYERS)/wind_ff.parm \
	--params $(SOAK_LAYERS)/ceiling_hw7.parm --params $(SOAK_LAYERS)/stall_guard.parm \
	--params $(SOAK_LAYERS)/tg_plan.parm --params $(SOAK_LAYERS)/tg_tens_tc05.parm

.PHONY: demo test soak lint bench clean clean-jit install

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/lta demo --out $(OUT)

# Two passes, nothing left out: the tests that do not keep the wall clock on two workers,
# then, one at a time, away from the load they would suffer, the real-time ones (marker
# realtime) and the ones that boot the emulated vcan VM (marker vcan_vm: the guest's
# processes want both cores, and beside a busy worker one ran past its limit in CI).
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "not realtime and not vcan_vm"
	$(BIN)/python -m pytest -q -m "realtime or vcan_vm"

# The 6 h lockstep soaks, one per seed, two at a time, then the 10 min real-time soak under
# a MAVLink flood, alone (run before claiming a soak result).
soak: $(STAMP)
	mkdir -p $(SOAK_OUT)
	printf '%s\n' $(SOAK_SEEDS) | xargs -P 2 -I{} sh -c \
	  '$(BIN)/lta soak --hours $(SOAK_HOURS) --seed {} --out $(SOAK_OUT)/seed{} $(SOAK_ARGS) \
	   > $(SOAK_OUT)-seed{}.log 2>&1; s=$$?; tail -n 3 $(SOAK_OUT)-seed{}.log; exit $$s'
	$(BIN)/lta soak --realtime --minutes 10 --out $(SOAK_OUT)/realtime

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/lta bench plant
	$(BIN)/lta bench loop
	$(BIN)/lta bench campaign

clean:
	rm -rf $(VENV) out build *.egg-info

clean-jit:
	find . -path ./$(VENV) -prune -o \( -name '*.nbi' -o -name '*.nbc' \) -print | xargs rm -f
