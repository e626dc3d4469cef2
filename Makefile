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
# repeats its own). Several hours on 2 cores with the runs side by side at --threads 1. The GSDiff
# body and secondary heads keep the regression baselines' published encoders frozen, so those are
# trained and published first; boneflow keeps the encoders of runs/body (a GSDiff body run with
# its own encoders) frozen, skin those of runs/encoder (a short regression run).
DATA := data/anime2400
DRIVE := $(VENV)/bin/drive
OTHER_REGRESSION_FIRST_NOTES := Inference settings chosen on all 200 validation characters: slots merged at MERGE_DISTANCE 0.02 with support 1 (OtherRegressionStage.min_support) and the same SURFACE_GAP 0.02 give secondary IoU 0.507; support 2 gave 0.356-0.375, merge 0.015 0.504, 0.025 0.494. Trained for 22 epochs.
OTHER_REGRESSION_NOTES := The control for the GSDiff secondary head's extra epochs: the baseline as first published (runs/other_regression, 22 epochs with its own encoders; make models publishes it to this path first, and this file replaces it) had its head trained 10 more epochs at lr 3e-4 with --ema 0.995 on its own frozen encoders (--encoder and --init name that first file), about 42 min wall, shared; best epoch 5. Inference settings chosen on all 200 validation characters: slots merged at MERGE_DISTANCE 0.02 with support 1 (OtherRegressionStage.min_support) and SURFACE_GAP 0.02 give secondary IoU 0.522 (0.507 before the extra epochs; merge 0.015 0.520, 0.025 0.507; support 2 0.386). The encoders are bit-equal to the first file's, which the GSDiff secondary head keeps frozen.
BODY_NOTES := The encoders are the regression baseline's (assets/models/baselines/regression.pt, trained 6 epochs with it), frozen: only the diffusion head is trained, so GSDiff and the baseline differ in their heads alone. Inference settings chosen on all 200 validation characters: the mean of 8 sampled skeletons (joint_stages.BODY_SAMPLES) at 4 DDIM steps gives body IoU 0.9856 / CD-J2J 0.82% (regression baseline 0.9828 / 0.79%); one sample at 2 steps 0.9816, at 10 steps 0.9670. The validation figures in the table were taken during training with that sampler on 64 characters.
OTHER_NOTES := History: this run starts (--init) from runs/other_fe_sc_ft2, which started from runs/other_fe_sc_ft, which started from runs/other_fe_sc (the three commands before it in make models: 18 epochs at lr 1e-3, 70 min; 5 at lr 3e-4, 17 min; 10 at lr 3e-4, 45 min, best epoch 7), all on the secondary regression baseline's frozen encoders, so GSDiff and the baseline differ in their heads alone; this last run adds the weight average (--ema 0.995), 8 epochs, 56 min (best epoch 7), all wall times with other runs sharing the 2 cores. Inference settings chosen on all 200 validation characters: 4 DDIM steps and the expected-IoU consensus of 48 samples (drive_core/rigging/consensus.py: slots clustered within 0.025, clusters within SURFACE_GAP 0.02 of the surface, the top clusters by share of samples that maximise the expected IoU) give secondary IoU 0.528 (32 samples at 4 steps 0.524, at 3 steps 0.516; the fixed-support consensus used before, a joint where 12 of 32 samples' slots merge at 3 steps: 0.508, and 18 of 48 at 4 steps: 0.515; runs/other_fe_sc_ft2 with it: 0.506, the previous other.pt 0.484 with 16 samples). The secondary regression baseline scores 0.507 as first trained (22 epochs) and 0.522 after the same kind of extra training on its frozen encoders (baselines/other_regression.md).
NOKNN_NOTES := The shipped body model without the eq. 2 local condition (--local-k 0), trained the same way: the regression baseline's encoders frozen, 10 epochs, sampled as the body model is (mean of 8 samples at 4 steps).
models: setup
	test -f $(DATA)/manifest.json || $(DRIVE) dataset build --synthetic 2400 --out $(DATA) --workers 2 --seed 0 --rest-poses tpose
	$(DRIVE) train --data $(DATA) --stage regression --out runs/regression --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage other_regression --out runs/other_regression --epochs 22 --threads 2
	$(DRIVE) publish runs/regression --to assets/models/baselines/regression.pt --title "Baseline: direct regression"
	$(DRIVE) publish runs/other_regression --to assets/models/baselines/other_regression.pt \
	  --title "Baseline: direct regression of the secondary joints" --notes "$(OTHER_REGRESSION_FIRST_NOTES)"
	$(DRIVE) train --data $(DATA) --stage body --out runs/body_fe --encoder assets/models/baselines/regression.pt --epochs 10 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --epochs 18 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc_ft --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --init runs/other_fe_sc/model.pt --lr 0.0003 --epochs 5 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc_ft2 --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --init runs/other_fe_sc_ft/model.pt --lr 0.0003 --epochs 10 --threads 1
	$(DRIVE) train --data $(DATA) --stage other --out runs/other_fe_sc_ft3 --encoder assets/models/baselines/other_regression.pt \
	  --self-condition --init runs/other_fe_sc_ft2/model.pt --lr 0.0003 --epochs 8 --ema 0.995 --threads 1
	$(DRIVE) train --data $(DATA) --stage other_regression --out runs/other_regression_ft --epochs 10 --lr 0.0003 --threads 1 \
	  --encoder assets/models/baselines/other_regression.pt --init assets/models/baselines/other_regression.pt --ema 0.995
	$(DRIVE) publish runs/other_regression_ft --to assets/models/baselines/other_regression.pt \
	  --title "Baseline: direct regression of the secondary joints" --notes "$(OTHER_REGRESSION_NOTES)"
	$(DRIVE) train --data $(DATA) --stage body --out runs/body --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage body --out runs/body_noknn_fe --encoder assets/models/baselines/regression.pt \
	  --local-k 0 --epochs 10 --threads 1
	$(DRIVE) train --data $(DATA) --stage regression --out runs/encoder --epochs 2 --seed 1 --threads 1
	$(DRIVE) train --data $(DATA) --stage boneflow --out runs/boneflow_body --encoder runs/body/model.pt --epochs 6 --threads 1
	$(DRIVE) train --data $(DATA) --stage skin --out runs/skin --encoder runs/encoder/model.pt --epochs 3 --threads 1
	$(DRIVE) train --data $(DATA) --stage orientation --out runs/orientation_aug --epochs 6 --threads 1
	$(DRIVE) publish runs/body_fe --to assets/models/body.pt --title "GSDiff body joints" --notes "$(BODY_NOTES)"
	$(DRIVE) publish runs/other_fe_sc_ft3 --to assets/models/other.pt --title "GSDiff secondary (hair, cloth, accessory) joints" \
	  --notes "$(OTHER_NOTES)"
	$(DRIVE) publish runs/boneflow_body --to assets/models/boneflow.pt --title "BoneFlow"
	$(DRIVE) publish runs/skin --to assets/models/skin.pt --title "Skinning refinement"
	$(DRIVE) publish runs/orientation_aug --to assets/models/orientation.pt --title "Up and facing classifier"
	$(DRIVE) publish runs/body_noknn_fe --to assets/models/baselines/body_noknn.pt --title "Baseline: GSDiff without eq. 2" \
	  --notes "$(NOKNN_NOTES)"

clean:
	rm -rf $(VENV) out build *.egg-info .pytest_cache
