# Set-up, tests, and the pipeline over artifact files. Every target creates the venv it needs.
PYTHON ?= python3
VENV   := .venv
DLO    := $(VENV)/bin/dlo
OUT    ?= out/run
CABLES ?= 31
SEED   ?= 7

.DELETE_ON_ERROR:
.PHONY: setup setup-sam2 test run bench fixtures clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[dev]'
	touch $@

setup: $(VENV)/.installed

# The optional SAM2 backend (dlo/perception/sam2_backend.py): torch 2.13.0 CPU and sam2, built
# against it without build isolation (its build would otherwise fetch another torch) and
# without its CUDA extension.
$(VENV)/.sam2: $(VENV)/.installed
	$(VENV)/bin/pip install --quiet -e '.[sam2]'
	SAM2_BUILD_CUDA=0 $(VENV)/bin/pip install --quiet --no-deps --no-build-isolation 'sam2==1.1.0'
	touch $@

setup-sam2: $(VENV)/.sam2

# The tests cover the SAM2 backend too (a randomly initialised model, no download).
test: setup setup-sam2
	$(VENV)/bin/python -m pytest -q

# The main job on the simulated cell: a bin of cables, settled, seen by the top camera, segmented,
# and a grasp chosen; and the handover area: a held cable seen by the inclined camera and the
# ViTac finger, reconstructed, corrected, the Panda's co-grasp planned and executed (ViTac
# re-grasps, the UR lets go). Each stage is scored against the simulator's truth.
run: $(OUT)/grasp.png $(OUT)/handover/handover.json
	@$(DLO) eval segment --seg $(OUT)/seg --truth $(OUT)/top.truth --out $(OUT)/seg.eval.json | tail -1
	@$(DLO) eval select-grasp --grasp $(OUT)/grasp --truth $(OUT)/top.truth --out $(OUT)/grasp.eval.json
	@$(DLO) eval held-shape --shape $(OUT)/held.raw --truth $(OUT)/inclined.truth --out $(OUT)/held.raw.eval.json
	@$(DLO) eval held-shape --shape $(OUT)/held --truth $(OUT)/inclined.truth --out $(OUT)/held.eval.json
	@echo "run: world $(OUT)/world.json, frame $(OUT)/top.json (truth overlay $(OUT)/top.png), segmentation $(OUT)/seg.json (overlay $(OUT)/seg.png), grasp $(OUT)/grasp.json (overlay $(OUT)/grasp.png)"
	@echo "run: held cable $(OUT)/held/world.json, inclined frame $(OUT)/inclined.json, tactile $(OUT)/tactile.json (overlay $(OUT)/tactile.png), shape $(OUT)/held.raw.json (overlay $(OUT)/held.raw.png), corrected $(OUT)/held.json (overlay $(OUT)/held.png), co-grasp plan $(OUT)/plan.json (overlay $(OUT)/plan.png), handover $(OUT)/handover/handover.json (the Panda's ViTac $(OUT)/handover.png, truth $(OUT)/handover.truth.json)"

$(OUT)/world.json: | setup
	$(DLO) sim new-bin --cables $(CABLES) --seed $(SEED) --out $(OUT)

$(OUT)/top.json $(OUT)/top.truth.json $(OUT)/top.png &: $(OUT)/world.json
	$(DLO) capture --world $< --camera top --out $(OUT)/top --truth $(OUT)/top.truth --overlay $(OUT)/top.png

$(OUT)/seg.json $(OUT)/seg.png &: $(OUT)/top.json
	$(DLO) segment --frame $< --out $(OUT)/seg --overlay $(OUT)/seg.png

$(OUT)/grasp.json $(OUT)/grasp.png &: $(OUT)/seg.json $(OUT)/top.json
	$(DLO) select-grasp --seg $(OUT)/seg --frame $(OUT)/top --out $(OUT)/grasp --overlay $(OUT)/grasp.png

$(OUT)/held/world.json: | setup
	$(DLO) sim new-held --seed $(SEED) --out $(OUT)/held

$(OUT)/inclined.json $(OUT)/inclined.truth.json &: $(OUT)/held/world.json
	$(DLO) capture --world $< --camera inclined --out $(OUT)/inclined --truth $(OUT)/inclined.truth

$(OUT)/tactile.json $(OUT)/tactile.png &: $(OUT)/held/world.json
	$(DLO) capture-tactile --world $< --out $(OUT)/tactile --truth $(OUT)/tactile.truth --overlay $(OUT)/tactile.png

$(OUT)/held.raw.json $(OUT)/held.raw.png &: $(OUT)/inclined.json $(OUT)/tactile.json
	$(DLO) reconstruct --frame $(OUT)/inclined.json --tactile $(OUT)/tactile.json --out $(OUT)/held.raw --overlay $(OUT)/held.raw.png

$(OUT)/held.json $(OUT)/held.png &: $(OUT)/held.raw.json $(OUT)/tactile.json
	$(DLO) correct --shape $(OUT)/held.raw --tactile $(OUT)/tactile --out $(OUT)/held --overlay $(OUT)/held.png

$(OUT)/plan.json $(OUT)/plan.png &: $(OUT)/held/world.json $(OUT)/held.json
	$(DLO) plan-handover --world $(OUT)/held/world.json --shape $(OUT)/held --out $(OUT)/plan --overlay $(OUT)/plan.png

$(OUT)/handover/handover.json $(OUT)/handover/world.json $(OUT)/handover.png &: $(OUT)/held/world.json $(OUT)/plan.json
	$(DLO) handover --world $(OUT)/held/world.json --plan $(OUT)/plan --out $(OUT)/handover --truth $(OUT)/handover.truth --overlay $(OUT)/handover.png

bench: setup
	$(DLO) bench sim --cables 6,12,31

# Committed scenes (fixtures/README.md): small (6 cables), medium (12), paper (31).
fixtures: setup
	$(MAKE) --no-print-directory OUT=fixtures/scenes/small  CABLES=6  SEED=1 fixtures/scenes/small/top.png
	$(MAKE) --no-print-directory OUT=fixtures/scenes/medium CABLES=12 SEED=2 fixtures/scenes/medium/top.png
	$(MAKE) --no-print-directory OUT=fixtures/scenes/paper  CABLES=31 SEED=7 fixtures/scenes/paper/top.png

clean:
	rm -rf out
