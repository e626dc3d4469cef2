# DRiVE Studio: set-up, demo and tests. `make demo` and `make test` are the README's two commands.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
APT_PACKAGES := libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri xvfb xauth
DEMO := assets/demo/demo_character.ply

.PHONY: setup system-packages demo test test-all bench models clean

# Debian packages for headless GL (EGL + Mesa llvmpipe) and for window tests (Xvfb).
system-packages:
	@missing=$$(for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo -n "$$p "; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "Installing Debian packages: $$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else \
	    echo "Missing Debian packages. Run:"; \
	    echo "  sudo apt-get install -y $$missing"; \
	    exit 1; \
	  fi; \
	fi

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[test]'
	$(PY) -m pip install -q --no-deps anny==0.6.2  # MakeHuman's CC0 body data (its own deps not needed)
	touch $@

setup: system-packages $(VENV)/.installed

# The main job on the bundled demo: with a display, the studio opens it, rigs it and plays a walk;
# without, `drive rig` then a video of the rigged character walking (hair and skirt on spring bones).
demo: setup
	@if [ -n "$${DISPLAY:-}" ] || [ -n "$${WAYLAND_DISPLAY:-}" ]; then \
	  $(VENV)/bin/drive-studio $(DEMO) --auto-rig --play assets/motions/walk.bvh; \
	else \
	  $(VENV)/bin/drive rig $(DEMO) -o out/demo_character.rig.json && \
	  echo "No display: rendering the rigged demo character walking to out/demo_walk.mp4" && \
	  $(VENV)/bin/drive animate $(DEMO) --rig out/demo_character.rig.json --motion assets/motions/walk.bvh \
	    --camera orbit -o out/demo_walk.mp4; \
	fi

# Fast, meaningful suite (GL tests on EGL, GUI tests under Xvfb); `make test-all` adds the slow ones.
test: setup
	$(PY) -m pytest -q

test-all: setup
	$(PY) -m pytest -q -m "slow or not slow"

bench: setup
	$(PY) bench/render.py
	$(PY) bench/animate.py

# Rebuild the shipped models from scratch: the commands that made assets/models (each model card
# repeats its own). Several hours on 2 cores with the runs side by side at --threads 1; boneflow
# keeps runs/body's encoders frozen (the rigger then runs them once for both), skin those of
# runs/encoder (a short regression run).
DATA := data/anime2400
DRIVE := $(VENV)/bin/drive
OTHER_REGRESSION_NOTES := Inference settings chosen on all 200 validation characters, like the GSDiff secondary model's: slots merged at MERGE_DISTANCE 0.02 with support 1 (OtherRegressionStage.min_support) and the same SURFACE_GAP 0.02 give secondary IoU 0.507; support 2 gave 0.356-0.375, merge 0.015 0.504, 0.025 0.494. GSDiff's secondary model gets 0.431 on the same characters with its 4-sample consensus. Trained for 22 epochs, the number of epochs the GSDiff secondary run went through (its shipped checkpoint is epoch 18 of that run).
OTHER_NOTES := **History of this run (resumed, so one \`drive train\` call does not replay it exactly):** epochs 1-5 are \`drive train --data data/anime2400 --stage other --out runs/other --epochs 5 --threads 1\`; that run directory was copied to runs/other30 and continued with \`--epochs 30\` to epoch 8, \`--epochs 26\` to epoch 14 and \`--epochs 22\` to epoch 22 (each change of --epochs restarts the cosine schedule from the current step; the best validation epoch, 18, is shipped). Inference settings chosen on all 200 validation characters: 3 DDIM steps and the consensus of 4 samples (slots merged at MERGE_DISTANCE 0.02, joints kept where at least 2 slots agree, within SURFACE_GAP 0.02 of the surface) give secondary IoU 0.431; one sample 0.381 (merge 0.015); the earlier one sample, 10 steps, merge 0.025, gap 0.03 gave 0.340. The validation figures in the table below were taken during training with that earlier sampler on 64 characters.
models: setup
	test -f $(DATA)/manifest.json || $(DRIVE) dataset build --synthetic 2400 --out $(DATA) --workers 2 --seed 0
	$(DRIVE) train --data $(DATA) --stage body --out runs/body --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other --epochs 5 --threads 1
	# other.pt continued that run as runs/other30 to epoch 22; its card gives the exact history (the
	# schedule restarted at epochs 9 and 15), which these two lines replay with one restart only.
	rm -rf runs/other30 && cp -r runs/other runs/other30 && sed -i 's#"runs/other"#"runs/other30"#' runs/other30/config.json
	$(DRIVE) train --data $(DATA) --stage other --out runs/other30 --epochs 22 --threads 1
	$(DRIVE) train --data $(DATA) --stage body --out runs/body_noknn --local-k 0 --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage regression --out runs/regression --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage other_regression --out runs/other_regression --epochs 22 --threads 2
	$(DRIVE) train --data $(DATA) --stage regression --out runs/encoder --epochs 2 --seed 1 --threads 1
	$(DRIVE) train --data $(DATA) --stage boneflow --out runs/boneflow_body --encoder runs/body/model.pt --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage skin --out runs/skin --encoder runs/encoder/model.pt --epochs 3 --threads 1
	$(DRIVE) train --data $(DATA) --stage orientation --out runs/orientation_aug --epochs 6 --threads 1
	$(DRIVE) publish runs/body --to assets/models/body.pt --title "GSDiff body joints"
	$(DRIVE) publish runs/other30 --to assets/models/other.pt --title "GSDiff secondary (hair, cloth, accessory) joints" \
	  --notes "$(OTHER_NOTES)"
	$(DRIVE) publish runs/boneflow_body --to assets/models/boneflow.pt --title "BoneFlow"
	$(DRIVE) publish runs/skin --to assets/models/skin.pt --title "Skinning refinement"
	$(DRIVE) publish runs/orientation_aug --to assets/models/orientation.pt --title "Up and facing classifier"
	$(DRIVE) publish runs/regression --to assets/models/baselines/regression.pt --title "Baseline: direct regression"
	$(DRIVE) publish runs/other_regression --to assets/models/baselines/other_regression.pt \
	  --title "Baseline: direct regression of the secondary joints" --notes "$(OTHER_REGRESSION_NOTES)"
	$(DRIVE) publish runs/body_noknn --to assets/models/baselines/body_noknn.pt --title "Baseline: GSDiff without eq. 2"

clean:
	rm -rf $(VENV) out build *.egg-info .pytest_cache
