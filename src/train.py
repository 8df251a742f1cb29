"""Train a multimodal trajectory predictor: python src/train.py loss=mtp_angle modes=3 [experiment=cpu_small]"""
from omegaconf import DictConfig

from mtp.cli import entry


@entry("train")
def main(cfg: DictConfig) -> float | None:
    from mtp.run.train import train

    result = train(cfg)
    return objective(cfg, result)   # for Hydra sweepers that optimise a value (hparams_search=...)


def objective(cfg: DictConfig, result: dict) -> float | None:
    """``optimized_metric`` of a finished run (the last validation's value), default ``val/ade``."""
    key = cfg.get("optimized_metric") or "val/ade"
    metrics = result.get("metrics") or {}
    if key not in metrics:
        if cfg.get("optimized_metric") and "rank" not in result and cfg.get("baseline") is None:
            raise ValueError(f"optimized_metric={key}: the run logged no such metric (it has "
                             f"{', '.join(sorted(k for k in metrics if k.startswith('val/'))[:8]) or 'no val/ metrics'} ...)")
        return None
    return float(metrics[key])


if __name__ == "__main__":
    main()
