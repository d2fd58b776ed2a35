# The README's commands. Each target builds .venv on a bare machine when needed.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1

.PHONY: repro drive test lint bench networks reference docker-check clean

$(STAMP): pyproject.toml constraints.txt hcrmp_data/sim/_native.c
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first and pinned: the local CPU build, never a multi-GB CUDA download
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -c constraints.txt -e '.[dev,networks,ray,minari,tensorboard]'
	touch $(STAMP)

repro: $(STAMP)  ## the main job: the smoke reproduction (every stage and method, small budgets) and its report
	$(BIN)/hcrmp-data repro --profile smoke

drive: $(STAMP)  ## the scripted driver over every scenario and density: the metrics table
	$(BIN)/hcrmp-data drive --policy scripted --scenario all --density all --episodes 10

test: $(STAMP)  ## the test suite (what CI runs)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check hcrmp_data tests benchmarks

bench: $(STAMP)
	$(BIN)/hcrmp-data bench env

networks: $(STAMP)  ## rebuild the shipped SUMO networks from their plain XML with netconvert
	$(BIN)/python -m hcrmp_data.sim.networks

reference: $(STAMP)  ## rerun the smoke profile: ship its checkpoints to checkpoints/ and pin it in pipelines/smoke.lock
	$(BIN)/python -m hcrmp_data.pipelines.reference --profile smoke --out checkpoints --lock pipelines/smoke.lock

docker-check:  ## build the image, run its main job and verify the results (minutes: not in `make test`)
	.ci/docker-check

clean:
	rm -rf $(VENV)
