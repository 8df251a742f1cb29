"""Evaluate a checkpoint: python src/eval.py ckpt_path=<run>/checkpoints/last.ckpt [data=av2 data.root=<dir>]"""
from omegaconf import DictConfig

from mtp.cli import entry


@entry("eval")
def main(cfg: DictConfig) -> None:
    from mtp.evaluation import evaluate

    out = evaluate(cfg)
    for k, v in out["metrics"].items():
        print(f"{k:20s} {v:.4f}")


if __name__ == "__main__":
    main()
