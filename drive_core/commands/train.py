"""`drive train`: train one rigger stage (see drive_core.training.loop)."""

from __future__ import annotations

import argparse
import json


def cmd_train(args) -> int:
    from drive_core.training.loop import TrainConfig, train

    model = {}
    for key in ("width", "layers", "local_k", "self_condition", "set_loss"):
        value = getattr(args, key)
        if value is not None and value is not False:  # left out: the stage's default (0 is a value)
            model[key] = value
    config = TrainConfig(stage=args.stage, data=args.data, out=args.out, epochs=args.epochs,
                         batch_size=args.batch_size, lr=args.lr, seed=args.seed, threads=args.threads,
                         limit_train=args.limit_train, limit_val=args.limit_val, max_steps=args.max_steps,
                         mirror=not args.no_mirror, encoder=args.encoder or "", init=args.init or "", ema=args.ema, model=model)
    best = train(config)
    print(json.dumps({"run": args.out, "best": best}, indent=1))
    return 0


def cmd_publish(args) -> int:
    from drive_core.training.model_card import publish

    dest = publish(args.run, args.to, args.title or f"DRiVE {args.run}", args.notes)
    print(f"wrote {dest} and {dest.with_suffix('.md')}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a rigger stage on a dataset built by `drive dataset build`")
    p.add_argument("--data", required=True, metavar="DIR[,DIR*K...]",
                   help="dataset directory (with manifest.json), or several separated by commas; DIR*K shows "
                        "that folder's training rows K times an epoch")
    p.add_argument("--stage", required=True,
                   help="body | other | boneflow | skin | parts | orientation | regression | other_regression (the baselines)")
    p.add_argument("--out", required=True, metavar="RUN", help="run directory (resumed if it exists)")
    p.add_argument("--epochs", type=int, default=12)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch threads in all (split across torchrun ranks)")
    p.add_argument("--encoder", metavar="MODEL.pt",
                   help="checkpoint whose frozen encoders the stage reuses: the body's for boneflow/skin, the "
                        "other stage's for parts (required), any for body, other and the regression stages "
                        "(optional: head only)")
    p.add_argument("--init", metavar="MODEL.pt", help="start from this checkpoint of the same stage (fine-tuning)")
    p.add_argument("--ema", type=float, default=0.0, metavar="DECAY",
                   help="validate and keep an exponential moving average of the weights, e.g. 0.995 (default: off)")
    p.add_argument("--limit-train", type=int, default=0, metavar="N", help="train on the first N samples only")
    p.add_argument("--limit-val", type=int, default=64, metavar="N", help="validation samples scored per epoch")
    p.add_argument("--max-steps", type=int, default=0, help="stop after N optimiser steps")
    p.add_argument("--no-mirror", action="store_true", help="turn off the left/right mirror augmentation")
    p.add_argument("--width", type=int, help="transformer width (default 128)")
    p.add_argument("--layers", type=int, help="transformer blocks (default 4)")
    p.add_argument("--local-k", type=int, help="eq. 2 neighbours; 0 trains the no-kNN ablation")
    p.add_argument("--self-condition", action="store_true",
                   help="GSDiff stages: feed each sampling step's x_0 estimate to the next (self-conditioning)")
    p.add_argument("--set-loss", action="store_true",
                   help="GSDiff other stage: score the x_0 estimate against the targets paired with it")
    p.set_defaults(func=cmd_train)

    pub = sub.add_parser("publish", help="copy a run's best checkpoint into the models folder with a model card")
    pub.add_argument("run", metavar="RUN", help="a `drive train` run directory")
    pub.add_argument("--to", required=True, metavar="MODEL.pt", help="destination, e.g. assets/models/body.pt")
    pub.add_argument("--title", help="model card title")
    pub.add_argument("--notes", default="", help="a paragraph for the card (e.g. how a resumed run was continued)")
    pub.set_defaults(func=cmd_publish)
