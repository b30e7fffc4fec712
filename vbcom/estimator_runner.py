"""`EstimatorRunner`: VBComRunner driving EstimatorOnlyPPO (train.py --estimators-only; vbcom.estimator_variants).

Starts from a trained policy (`freeze_from`: the same robot and policy type; actor, critic, their normalisers,
the policy's own return estimator and the env's curriculum state are loaded; the variants' estimators stay
fresh, or with train.estimators.variant_init=source start as copies of the policy's own estimator and its
normaliser, to fine-tune it) or resumes its own run (`load`). Each checkpoint it writes is the run's full
state (model_N.pt, resumable: the variants' networks and optimisers included) plus one policy checkpoint per
variant, `<run dir>/variants/<slug>.pt`, overwritten at every save: the frozen policy with the variant's
estimator, its config's train.estimators set to the variant's target and period, its `iter` the policy's
training iterations, its meta naming the source and the estimator's iterations, and the source's calibrated
joint-speed guard (the vision policy did not change, so neither did its joint speeds).
"""
from __future__ import annotations

from pathlib import Path

from vbcom.checkpoint import check_kind, load_checkpoint, make_meta, save_checkpoint
from vbcom.estimator_variants import VARIANT_META, EstimatorVariant, variant_config, variant_payload
from vbcom.runner import VBComRunner
from vbcom.shipping import slim_infos
from vbcom.source_weights import blob_id

SOURCE_META = "estimators_of"  # the frozen policy: path, iterations, blob, guard


class EstimatorRunner(VBComRunner):
    """See module docstring; `variants` is the list of EstimatorVariant to train."""

    def __init__(self, env, resolved: dict, variants: list[EstimatorVariant], **kwargs) -> None:
        if not variants:
            raise ValueError("EstimatorRunner needs at least one estimator variant")
        self.variants = list(variants)
        super().__init__(env, resolved, **kwargs)

    def _rsl_rl_cfg(self, device: str) -> dict:
        cfg = super()._rsl_rl_cfg(device)
        cfg["algorithm"].update(class_name="vbcom.estimator_variants:EstimatorOnlyPPO",
                                variants=[[v.target, v.period] for v in self.variants])
        return cfg

    def freeze_from(self, path: str | Path) -> dict:
        """Load the trained policy whose rollouts the variants learn from (iteration 0 of this run)."""
        ckpt = load_checkpoint(path, map_location=self.device)
        check_kind(ckpt, self.meta["robot"], self.meta["policy_type"], path)
        self.init_from(path)
        self.meta.pop("init_from", None)  # not a fine-tune: the policy is the source itself
        variant_init = self.resolved["train"]["estimators"]["variant_init"]
        if variant_init == "source":  # every variant starts as the policy's own estimator (weights, normaliser)
            state = self.alg.return_estimator.state_dict()
            for estimator in self.alg.variant_estimators:
                estimator.load_state_dict(state)
        self.meta[SOURCE_META] = {"path": str(path), "iterations": int(ckpt["iter"]), "blob": blob_id(path),
                                  "variant_init": variant_init,
                                  **({"guard": ckpt["meta"]["guard"]} if ckpt["meta"].get("guard") else {})}
        return self.meta[SOURCE_META]

    def _restore_meta(self, meta: dict, path: str | Path) -> None:
        super()._restore_meta(meta, path)
        if meta.get(SOURCE_META) is None:
            raise ValueError(f"{path} is not a checkpoint of a train.py --estimators-only run (its meta names no "
                             f"frozen policy); start one with --init-from a trained policy")
        self.meta[SOURCE_META] = meta[SOURCE_META]

    def _write_checkpoint(self, path: Path, iterations_done: int, infos: dict | None) -> None:
        saved = self.alg.save()
        save_checkpoint(path, saved, self.resolved, self.meta, iterations_done, infos)
        source = self.meta[SOURCE_META]
        for index, variant in enumerate(self.alg.variants):
            meta = make_meta(self.meta["robot"], self.meta["policy_type"], self.obs_dims)
            meta[VARIANT_META] = {"label": variant.label, "return_target": variant.target, "switch_period": variant.period,
                                  "estimator_iterations": int(iterations_done), "source": source["path"],
                                  "source_blob": source["blob"]}
            if source.get("guard"):
                meta["guard"] = source["guard"]
            save_checkpoint(self.variant_path(path.parent, variant), variant_payload(saved, index),
                            variant_config(self.resolved, variant), meta, source["iterations"],
                            slim_infos({"infos": infos}))

    @staticmethod
    def variant_path(run_dir: str | Path, variant: EstimatorVariant) -> Path:
        return Path(run_dir) / "variants" / f"{variant.slug}.pt"
